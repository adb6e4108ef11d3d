"""Progress lines on stderr for the long commands: what runs, how far it
is, and an estimate of the time left, at most one line every few seconds;
none with ``--quiet`` (set_quiet, from the command line)."""

from __future__ import annotations

import sys
import time

#: The command line's --quiet: no progress lines at all.
_QUIET = [False]


def set_quiet(quiet: bool) -> None:
    _QUIET[0] = bool(quiet)


def quiet() -> bool:
    return _QUIET[0]


class Progress:
    """``[label] what: 3/8 (38 %), 12 s, about 20 s left`` lines.

    Args:
        label: the command ("bench", "compare", ...).
        total: the amount of work (items, or weights summing to it).
        every: the least time between two lines [s] (0: every update).
        unit: what is counted, named before the count ("[animate] frame
            3/8 ..."), or "".
    """

    def __init__(self, label: str, total: float, every: float = 2.0, unit: str = ""):
        self.label, self.total, self.every = label, float(total), float(every)
        self.unit = unit
        self.done = 0.0
        self.start = time.perf_counter()
        self._last = self.start   # (forced lines aside, the first comes after `every`)

    def update(self, done: float, what: str = "", *, force: bool = False) -> None:
        """The work done so far (``done`` of total) and what runs now."""
        self.done = float(done)
        now = time.perf_counter()
        if quiet() or (not force and now - self._last < self.every):
            return
        self._last = now
        print(self.line(self.done, now - self.start, what), file=sys.stderr, flush=True)

    def line(self, done: float, elapsed: float, what: str = "") -> str:
        """The progress line of ``done`` after ``elapsed`` seconds."""
        share = done / self.total if self.total > 0 else 1.0
        left = elapsed / share - elapsed if share > 0 else None
        eta = "" if left is None else f", about {left:.0f} s left"
        lead = f"{what}: " if what else ""
        unit = f"{self.unit} " if self.unit else ""
        return (f"[{self.label}] {lead}{unit}{done:g}/{self.total:g} ({100 * share:.0f} %), "
                f"{elapsed:.0f} s{eta}")

    def advance(self, amount: float = 1.0, what: str = "", *, force: bool = True) -> None:
        self.update(self.done + amount, what, force=force)
