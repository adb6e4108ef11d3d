"""Every command the README shows runs as written.

Each ``dualarm-sim ...`` line of the README's ```bash blocks is parsed by
the real command line as written (a renamed option or a missing required
one fails here), then run, in the README's order (``animate out/turn``
reads the run before it), shortened only in what costs time: the
simulated duration, the sample and grid counts and the repeats. Its
``out/...`` folders land in the test's own folder (the commands run
from the repository's top, as the README's reader does). Each must exit 0: every shipped example holds its grasp, certifies every
step and has no growing mode; no traceback.
"""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
#: What each shortened command runs instead of the README's figure.
SHORT = {"--duration": "0.05", "--samples": "2", "--repeats": "1",
         "--tradeoff-duration": "0.05", "--port": "0"}
#: Commands whose options have no --duration: their shortening is their own.
NO_DURATION = {"diagram", "scenarios", "animate", "lcm-hub", "stability"}


def readme_commands():
    """The README's dualarm-sim commands, in order, as argv lists (line
    continuations joined, comments dropped)."""
    commands, block = [], None
    for line in README.read_text().splitlines():
        if line.startswith("```"):
            block = [] if block is None and line.strip() in ("```bash", "```sh") else None
            continue
        if block is None:
            continue
        block.append(line)
        text = "\n".join(block)
        if not text.endswith("\\"):
            block.clear()
            command = text.replace("\\\n", " ")
            words = shlex.split(command, comments=True)
            if words and words[0] == "dualarm-sim":
                commands.append(words[1:])
    return commands


def shortened(argv, out: Path):
    """argv with its out/ paths under ``out`` and its costly counts small."""
    argv = [re.sub(r"^out/", f"{out}/", a) for a in argv]
    short = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in SHORT and i + 1 < len(argv):
            short += [a, SHORT[a]]
            i += 2
            continue
        if a in ("--x", "--y", "--sweep") and i + 1 < len(argv):
            key, grid = argv[i + 1].split("=", 1)
            lo, hi, _ = grid.split(":")
            short += [a, f"{key}={lo}:{hi}:2"]
            i += 2
            continue
        short.append(a)
        i += 1
    if argv[0] not in NO_DURATION and "--duration" not in short:
        short += ["--duration", SHORT["--duration"]]
    if argv[0] == "bench":   # its runs are fractions of --duration, each a whole log period
        short[short.index("--duration") + 1] = "0.4"
        short += ["--no-sweep", "--no-memory"]
        if "--out" not in short:
            short += ["--out", f"{out}/bench"]
    return short


COMMANDS = readme_commands()


def test_the_readme_shows_the_commands():
    names = {c[0] for c in COMMANDS}
    assert {"run", "compare", "sweep", "bench", "stability", "envelope", "animate",
            "diagram", "scenarios"} <= names, names


def test_every_readme_command_parses_as_written():
    from dualarm_drake.cli import _parser
    parser = _parser()
    for argv in COMMANDS:
        parser.parse_args(argv)   # SystemExit(2) on an unknown or missing option


@pytest.mark.slow
def test_every_readme_command_runs(tmp_path):
    failures = []
    for argv in COMMANDS:
        short = shortened(argv, tmp_path / "out")
        proc = subprocess.run([sys.executable, "-m", "dualarm_drake", *short],
                              capture_output=True, text=True, timeout=600, cwd=README.parent)
        if proc.returncode != 0 or "Traceback" in proc.stderr:
            failures.append((" ".join(argv), proc.returncode, proc.stderr[-800:]))
    assert not failures, failures
