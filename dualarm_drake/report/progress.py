"""Progress lines on stderr for the long commands: what runs, how far it
is, and an estimate of the time left from the rate of the work done so
far; at most one line every few seconds, and at least one every
HEARTBEAT_S seconds while the work goes on (a background thread repeats
the last line, its time and estimate brought up to date), so that no
command goes quiet for more than 10 s. ``--quiet`` (set_quiet, from the
command line) silences them and every other line that is neither a
result, a warning nor an error (note)."""

from __future__ import annotations

import atexit
import os
import sys
import threading
import time
import weakref

#: The command line's --quiet: no progress lines at all.
_QUIET = [False]
#: The longest a command's stderr may stay quiet while it works [s]: the
#: promise the heartbeat keeps.
QUIET_MAX_S = 10.0
#: The heartbeat [s]: the longest time between two lines of a Progress
#: that has printed once and is not closed. Half QUIET_MAX_S, the margin
#: for a busy host that wakes the thread late; the environment variable
#: DUALARM_SIM_HEARTBEAT overrides it (the tests' short setting).
HEARTBEAT_S = 5.0
#: The share of the work under way (update's ``current``) the lines
#: between two updates may credit, at most: an estimate never reaches 0
#: before the work has said it is done.
CREDIT_CAP = 0.9


def set_quiet(quiet: bool) -> None:
    _QUIET[0] = bool(quiet)


def quiet() -> bool:
    return _QUIET[0]


def note(message: str) -> None:
    """A line of chatter on stderr (``wrote out/x/``): none with --quiet.
    Results go to stdout, warnings and errors are printed whatever
    --quiet says."""
    if not quiet():
        print(message, file=sys.stderr, flush=True)


def heartbeat_s() -> float:
    """HEARTBEAT_S, or DUALARM_SIM_HEARTBEAT's seconds when set (> 0)."""
    text = os.environ.get("DUALARM_SIM_HEARTBEAT")
    try:
        value = float(text) if text else HEARTBEAT_S
    except ValueError:
        value = HEARTBEAT_S
    return value if value > 0 else HEARTBEAT_S


class Progress:
    """``[label] what: 3/8 (38 %), 12 s, about 20 s left`` lines.

    The estimate is the work left at the rate of the work done: elapsed
    (total - done) / done, where done also credits the work under way
    (update's ``current``) at that rate, up to CREDIT_CAP of it; none
    before any work is done. A Progress prints at least every
    heartbeat_s() seconds from its making until close() (or until it is
    collected, or the process ends): also before the first item is done.

    Args:
        label: the command ("bench", "compare", ...).
        total: the amount of work (items, or weights summing to it).
        every: the least time between two lines [s] (0: every update).
        unit: what is counted, named before the count ("[animate] frame
            3/8 ..."), or "".
        counts: print "done/total" before the percentage (False: the
            percentage alone, for weights that are not counts).
        clock: the wall clock (time.perf_counter; a test's fake).
        silent: no lines at all from this one (a library caller's quiet;
            the command line's --quiet silences every Progress).
    """

    def __init__(self, label: str, total: float, every: float = 2.0, unit: str = "",
                 counts: bool = True, clock=time.perf_counter, silent: bool = False):
        self.label, self.total, self.every = label, float(total), float(every)
        self.unit, self.counts, self.clock, self.silent = unit, counts, clock, silent
        self.done, self.current, self.what = 0.0, 0.0, ""
        self.start = clock()
        self._last = self.start      # (forced lines aside, the first comes after `every`)
        self._updated = self.start   # when `done` was last set
        self._lock = threading.Lock()
        self._stop = None            # the heartbeat's event, once it runs
        if not (quiet() or silent):
            self._start_heartbeat()

    def update(self, done: float, what: str = "", *, force: bool = False,
               total=None, current: float = 0.0) -> None:
        """The work done so far (``done`` of total) and what runs now.

        Args:
            total: a new total (work found or dropped on the way).
            current: the weight of the work under way now, in total's
                units (the heartbeat's lines credit it at the measured
                rate, short of all of it).
        """
        now = self.clock()
        with self._lock:
            self.done, self.current = float(done), max(float(current), 0.0)
            if total is not None:
                self.total = float(total)
            if what:
                self.what = what
            self._updated = now
            if quiet() or self.silent or (not force and now - self._last < self.every):
                return
            self._print(now)

    def advance(self, amount: float = 1.0, what: str = "", *, force: bool = True) -> None:
        self.update(self.done + amount, what, force=force)

    def line(self, done: float, elapsed: float, what: str = "", credit: float = 0.0) -> str:
        """The progress line of ``done`` after ``elapsed`` seconds, with
        ``credit`` of the work under way counted as done for the estimate."""
        share = done / self.total if self.total > 0 else 1.0
        ahead = min(done + credit, self.total) if self.total > 0 else done
        eta = ""
        if ahead > 0 and elapsed > 0:
            eta = f", about {elapsed * max(self.total - ahead, 0.0) / ahead:.0f} s left"
        unit = f"{self.unit} " if self.unit else ""
        count = f"{unit}{done:g}/{self.total:g} " if self.counts else unit
        lead = (f"{what}: " if count else f"{what} ") if what else ""
        return f"[{self.label}] {lead}{count}({100 * share:.0f} %), {elapsed:.0f} s{eta}"

    def status(self, now=None) -> str:
        """The line this Progress prints at ``now`` (its clock's time by
        default): the last update's work, the time since the start, and
        the estimate with the work under way credited."""
        now = self.clock() if now is None else now
        return self.line(self.done, now - self.start, self.what, self._credit(now))

    def close(self) -> None:
        """No more lines from the heartbeat (the work is over)."""
        if self._stop is not None:
            self._stop.set()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the heartbeat

    def _credit(self, now: float) -> float:
        """The work under way counted at the rate measured at the last update."""
        spent = self._updated - self.start
        if self.current <= 0 or self.done <= 0 or spent <= 0:
            return 0.0
        return min((now - self._updated) * self.done / spent, CREDIT_CAP * self.current)

    def _print(self, now: float) -> None:
        self._last = now
        _LAST_LINE[0] = time.perf_counter()
        print(self.status(now), file=sys.stderr, flush=True)

    def _beat(self) -> None:
        now = self.clock()
        with self._lock:
            # (quiet while another meter speaks: a run's lines inside a
            # compare's item)
            if (not quiet() and now - self._last >= self._heartbeat
                    and time.perf_counter() - _LAST_LINE[0] >= self._heartbeat):
                self._print(now)

    def _start_heartbeat(self) -> None:
        if self._stop is not None:
            return
        self._heartbeat = heartbeat_s()
        self._stop = threading.Event()
        _RUNNING.add(self._stop)
        thread = threading.Thread(target=_heartbeat, name=f"progress-{self.label}", daemon=True,
                                  args=(weakref.ref(self), self._stop,
                                        min(self._heartbeat / 5.0, 1.0)))
        thread.start()


def _heartbeat(ref, stop: threading.Event, tick: float) -> None:
    """Ticks every ``tick`` s until ``stop`` is set or the Progress is
    collected (it holds only a weak reference: a command's meter that goes
    out of scope stops its heartbeat)."""
    try:
        while not stop.wait(tick):
            meter = ref()
            if meter is None:
                return
            meter._beat()
            del meter
    finally:
        _RUNNING.discard(stop)


#: When any Progress last printed (time.perf_counter).
_LAST_LINE = [-float("inf")]
#: The heartbeats' stop events: all set at exit, before the interpreter
#: tears down the stderr a daemon thread could still be writing to.
_RUNNING = set()


@atexit.register
def _stop_all() -> None:
    for stop in list(_RUNNING):
        stop.set()
    for thread in threading.enumerate():
        if thread.name.startswith("progress-"):
            thread.join(timeout=1.0)
