"""Bounded types of the command line's counts and times (argparse ``type=``),
and the parser whose errors are one line.

Each command's counts (``--samples``, ``--workers``, ``--repeats``) and
times (``--at``, ``--tradeoff-duration``, ``--fps``, ``--speed``, ...) are
bounded where they are parsed, before anything is loaded, built or
written: a value outside its range is refused as
``dualarm-sim: error: --samples 0: must be an integer in [1, 100000]``,
exit 2, like a scenario field (validation.ScenarioError). The scenario's
own times (``--duration``) are the scenario's fields, checked by
validate_scenario.
"""

from __future__ import annotations

import argparse
import math
import re

from dualarm_drake.scenario.validation import MAX_TIME, elided

#: The most samples a sweep may draw (each a run; sweep.json holds them all).
MAX_SAMPLES = 100_000
#: The most worker processes a command may start (each a Drake process of
#: a few hundred MB).
MAX_WORKERS = 64
#: The most timed repeats of each bench case.
MAX_REPEATS = 100
#: The largest torque [N m] the stability command's impulse may give (a
#: scenario's disturbance.torque bound).
MAX_TORQUE = 1.0e6


def _refuse(text, allowed):
    raise argparse.ArgumentTypeError(f"{elided(str(text))}: must be {allowed}")


def count(lo: int, hi: int, why: str = ""):
    """An argparse type: a whole number in [lo, hi] (``why``: what the
    values mean, in the error)."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:   # (also a number of more digits than Python converts)
            value = None
        if value is None or not lo <= value <= hi:
            _refuse(text, f"an integer in [{lo}, {hi}]" + (f" ({why})" if why else ""))
        return value
    parse.__name__ = "count"
    return parse


def number(lo: float, hi: float, unit: str = "", *, above: bool = True,
           nonzero: bool = False, allowed: str = None):
    """An argparse type: a finite number in (lo, hi] (``above``; [lo, hi]
    otherwise) with ``unit``; ``nonzero`` refuses 0 (then lo = -hi).
    ``allowed`` words the range in the error (default: the interval)."""
    low = "(" if above else "["
    allowed = allowed or (f"a non-zero number with |value| <= {hi:g} {unit}" if nonzero else
                          f"a number in {low}{lo:g}, {hi:g}] {unit}").rstrip()

    def parse(text):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        inside = (math.isfinite(value) and (value > lo if above else value >= lo)
                  and value <= hi)
        if not inside or (nonzero and value == 0):
            _refuse(text if math.isnan(value) else value, allowed)   # (as parsed: 0.0)
        return value
    parse.__name__ = "number"
    return parse


#: The types the commands' add_arguments use.
SAMPLES = count(1, MAX_SAMPLES)
WORKERS = count(1, MAX_WORKERS)
REPEATS = count(1, MAX_REPEATS)
#: diagram --depth: levels of subsystems drawn (the diagram nests a few).
DEPTH = count(1, 100, "1: the station and the controller, 2: the systems inside them")
#: A simulated time [s] a command runs to (stability --at, compare
#: --tradeoff-duration): at most the longest run a scenario may take.
SECONDS = number(0.0, MAX_TIME, allowed=f"a finite time > 0 and <= {MAX_TIME:g} s")
#: animate: frames per second (a GIF's frame delay is in 10 ms: 100 fps
#: at most) and simulated seconds per wall-clock second.
FPS = number(1.0, 100.0, "frames/s", above=False)
SPEED = number(1e-3, 1e3, "", above=False)
TORQUE = number(-MAX_TORQUE, MAX_TORQUE, "N m", nonzero=True)


class OneLineParser(argparse.ArgumentParser):
    """argparse's parser, its errors one line on stderr and exit 2: a
    bounded type's as the option, the value and its range ("--samples 0:
    must be an integer in [1, 100000]"), the others with where to read
    the usage."""

    def error(self, message):
        m = re.fullmatch(r"argument ([^:/ ]+)(?:/\S+)?: (.+?: must be .*)", message)
        line = f"{m.group(1)} {m.group(2)}" if m else f"{message} (see {self.prog} --help)"
        self.exit(2, f"dualarm-sim: error: {line}\n")
