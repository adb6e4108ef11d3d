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
    """

    def __init__(self, label: str, total: float, every: float = 2.0):
        self.label, self.total, self.every = label, float(total), float(every)
        self.done = 0.0
        self.start = time.perf_counter()
        self._last = -float("inf")

    def update(self, done: float, what: str = "", *, force: bool = False) -> None:
        """The work done so far (``done`` of total) and what runs now."""
        self.done = float(done)
        now = time.perf_counter()
        if quiet() or (not force and now - self._last < self.every):
            return
        self._last = now
        elapsed = now - self.start
        share = self.done / self.total if self.total > 0 else 1.0
        left = elapsed / share - elapsed if share > 0 else None
        eta = "" if left is None else f", about {left:.0f} s left"
        lead = f"{what}: " if what else ""
        print(f"[{self.label}] {lead}{self.done:g}/{self.total:g} ({100 * share:.0f} %), "
              f"{elapsed:.0f} s{eta}", file=sys.stderr, flush=True)

    def advance(self, amount: float = 1.0, what: str = "", *, force: bool = True) -> None:
        self.update(self.done + amount, what, force=force)
