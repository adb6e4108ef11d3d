#!/usr/bin/env python3
"""Writes the closed-loop diagram's Graphviz source (and PNG/SVG if `dot` is
installed) for a scenario, as `dualarm-sim diagram` does:

    python scripts/render_diagram.py [SCENARIO] [--out DIR] [--depth N]   # DIR default out/diagram
    python scripts/render_diagram.py --docs

--docs redraws the README's two figures from paper_ramp (Graphviz's `dot`
needed: `apt-get install graphviz`): docs/diagram.svg, the closed loop at
depth 1 (the station and the controller joined by port name), and
docs/controller_diagram.svg, the controller alone at depth 1 (its named
systems).
"""

import shutil
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"


def docs_figures() -> int:
    if not shutil.which("dot"):
        print("render_diagram.py --docs: Graphviz's 'dot' is needed (apt-get install graphviz)",
              file=sys.stderr)
        return 2
    from dualarm_drake.scenario.config import load_scenario
    from dualarm_drake.simulation.diagram import build_diagram
    handles = build_diagram(load_scenario("paper_ramp"))
    for system, name in ((handles.diagram, "diagram.svg"),
                         (handles.controller, "controller_diagram.svg")):
        svg = subprocess.run(["dot", "-Tsvg"], input=system.GetGraphvizString(max_depth=1),
                             capture_output=True, text=True, check=True).stdout
        (DOCS / name).write_text(svg)
        print(DOCS / name)
    return 0


if __name__ == "__main__":
    args = sys.argv[1:]
    if args == ["--docs"]:
        sys.exit(docs_figures())
    from dualarm_drake.cli import main
    if "--out" not in args:
        args += ["--out", "out/diagram"]
    sys.exit(main(["diagram", *args]))
