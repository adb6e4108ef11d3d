#!/usr/bin/env python3
"""Writes the closed-loop diagram's Graphviz source (and PNG/SVG if `dot` is
installed) for a scenario: `python scripts/render_diagram.py [--out DIR]`."""

import sys

from dualarm_drake.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--out" not in args:
        args += ["--out", "out/diagram"]
    sys.exit(main(["diagram", *args]))
