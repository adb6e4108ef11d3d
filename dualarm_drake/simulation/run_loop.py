"""The run loop: the closed loop advanced in chunks, with the load
distributor's C++ warm start trusted speculatively and checked after each
chunk, so that no Python runs in a step the warm start certifies.

The diagram on its own is correct under any Simulator: every step the
WarmOrSolve selector (a Python callback) reads the warm start's
certificate and the PortSwitch applies either its distribution or the
Python solver's (load_distributor.LoadDistribution). That callback is most
of the Python left in a step. SpeculativeRun runs a second context of the
same diagram with the switch pinned to the warm start
(LoadDistribution.pin_warm_start), and checks after each chunk whether
the warm start missed a step (its ``warm_start_misses`` statistic, state in
the Context) or, with a control period of several plant steps, does not
certify the distribution held at the chunk's end.
A chunk with a miss is run again from its start in the unpinned context,
as the diagram runs it, and the run goes on from there:

    fast context (pinned):     t_c --chunk--> t_e   no miss (nor a held
                                    |               one at t_e): keep
                                    +-- else: restore t_c, x(t_c)
    checked context (as built): t_c --chunk--> t_e   (WarmOrSolve every step)
                                                 |
    fast context:                                +--> x(t_e), on from t_e

The result is the diagram's own run, bit for bit (tests/test_run_loop.py):
a pinned step the warm start certified applies what WarmOrSolve would
have chosen, and a chunk with any other step is not kept. The checks are
on state only (the misses; then time, discrete and abstract state, the
noise generators included, copied between the contexts), so everything
a run needs stays in its Contexts.

The logs. Each context's VectorLogSink logs what it ran; at each rollback
their samples so far are moved out, in logging order, and ``finish``
writes the merged log into the checked context: at each sample time the
checked context's last sample if it has one (a pinned chunk that was run
again, and its first sample, logged again when the checked simulator
starts at t_c; the run's last sample, logged again when it takes over
the run at its end), else the pinned one (a certified step: the same
values).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import InitializeParams, Simulator

#: Simulator.Initialize after a context's state was set from the other
#: one: its events are recomputed from the new time, and no
#: initialization event runs twice.
_RESUME = InitializeParams(suppress_initialization_events=True)


def chunk_ends(duration: float, period: float):
    """The ends of a run's chunks: the multiples of ``period``, rounded to
    1e-12 s (a chunk ends on a sample time, not an ulp past it), up to
    ``duration``, the last one."""
    k = 0
    while True:
        k += 1
        t = min(round(k * period, 12), duration)
        yield t
        if t >= duration - 1e-12:
            return


class SpeculativeRun:
    """Advances ``simulator`` (the diagram of ``handles``, its context set,
    not yet initialized) as described in the module docstring.

    Args:
        handles: diagram.DiagramHandles of the diagram.
        simulator: a Simulator of handles.diagram; its context is the
            checked one, and the one ``finish`` returns. The pinned
            context's Simulator is Drake's default (no monitor, no
            realtime rate): settings of this one do not carry over.
        speculate: False runs the checked context alone (the diagram as
            built, WarmOrSolve every step). Without a warm start in the
            distributor there is nothing to speculate on, and the checked
            context runs alone too (also with continuous state, which
            the snapshots do not copy).
    """

    def __init__(self, handles, simulator: Simulator, *, speculate: bool = True):
        self._handles = handles
        self._checked = simulator
        self._distributor = handles.systems.get("distributor")
        self.speculative = bool(speculate and self._distributor is not None
                                and self._distributor.warm_start is not None
                                and not simulator.get_context().num_continuous_states())
        #: Chunks run again in the checked context.
        self.rollbacks = 0
        self._segments = []  # (times, data, checked) moved out of the logs, in logging order
        self._fast = None
        if self.speculative:
            fast_context = simulator.get_context().Clone()
            self._distributor.pin_warm_start(fast_context)
            self._fast = Simulator(handles.diagram, fast_context)
            self._misses = self._distributor.warm_start_misses(fast_context)
            # A control period of several plant steps holds each distribution
            # over them, applied before the statistics count it at the next
            # control instant: a chunk's end reads the one it applied last.
            # With one plant step the distribution at a chunk's end is the
            # next step's, counted in the next chunk.
            self._held = self._distributor.period > handles.plant.time_step() + 1e-12
        self._live = self._fast if self.speculative else self._checked

    @property
    def context(self):
        """The context that holds the run's current state."""
        return self._live.get_context()

    @property
    def checked_context(self):
        """The unpinned context: the run's state before the first chunk,
        after a chunk run again, and after finish."""
        return self._checked.get_context()

    def initialize(self):
        self._live.Initialize()

    def advance_to(self, t: float):
        """Advances the run to time t (one chunk). A chunk is kept when no
        miss was counted in it and, with a control period of several plant
        steps, the distribution held at its end is certified; else it is
        run again in the checked context (also when the pinned run raised:
        the checked run raises what the diagram raises)."""
        if not self.speculative:
            self._checked.AdvanceTo(t)
            return
        fast = self._fast.get_mutable_context()
        start = _snapshot(fast)
        misses = self._misses  # the statistic at the chunk's start
        try:
            self._fast.AdvanceTo(t)
            self._misses = self._distributor.warm_start_misses(fast)
            kept = self._misses == misses and (
                not self._held or self._distributor.warm_start_certified(fast))
        except Exception:  # the pinned run failed: the checked run says how
            kept = False
        if kept:
            return
        self.rollbacks += 1
        self._move_log(fast, checked=False)
        checked = self._checked.get_mutable_context()
        _restore(start, checked)
        self._live = self._checked
        self._checked.Initialize(_RESUME)
        self._checked.AdvanceTo(t)
        self._move_log(checked, checked=True)
        _restore(_snapshot(checked), fast)
        self._misses = self._distributor.warm_start_misses(fast)
        self._live = self._fast
        self._fast.Initialize(_RESUME)

    def finish(self):
        """The checked context with the run's final state and its whole log
        (module docstring). The run goes on there, as the diagram runs it,
        if advance_to is called again. Safe to call more than once, also
        after a failure (the context that failed holds the state)."""
        checked = self._checked.get_mutable_context()
        if not self.speculative:
            return checked
        self.speculative = False
        until = np.inf
        if self._live is self._checked:
            # A chunk run again failed: what the pinned run logged past the
            # checked run's last sample was never checked, and is dropped.
            log = self._handles.logger.FindLog(checked)
            until = log.sample_times()[-1] if log.num_samples() else checked.get_time()
        else:
            _restore(_snapshot(self._fast.get_context()), checked)
            self._move_log(self._fast.get_context(), checked=False)
            # The last sample was logged pinned: the checked simulator starts
            # here and logs it as the diagram does (the Python solve where the
            # warm start does not certify that step).
            try:
                self._checked.Initialize(_RESUME)
            except (RuntimeError, ArithmeticError):
                pass  # the step cannot be evaluated: the pinned sample stays
            self._live = self._checked
        self._move_log(checked, checked=True)
        if self._segments:
            times, data = _merge(self._segments, until=until)
            self._segments = []
            log = self._handles.logger.FindMutableLog(checked)
            for k in range(len(times)):
                log.AddData(times[k], data[:, k])
        return checked

    def _move_log(self, context, *, checked: bool):
        """The context's logged samples, moved to the segments."""
        log = self._handles.logger.FindMutableLog(context)
        if log.num_samples():
            self._segments.append((log.sample_times().copy(), log.data().copy(), checked))
            log.Clear()


def _snapshot(context):
    """(time, discrete state, abstract state or None) of a context: the
    whole state of this diagram (the plant is discrete; the abstract state
    is the RandomSources' generators), for _restore."""
    abstract = context.get_abstract_state().Clone() if context.num_abstract_states() else None
    return context.get_time(), context.get_discrete_state().Clone(), abstract


def _restore(snapshot, context):
    t, discrete, abstract = snapshot
    context.SetTime(t)
    context.get_mutable_discrete_state().SetFrom(discrete)
    if abstract is not None:
        context.get_mutable_abstract_state().SetFrom(abstract)


def _merge(segments, until=np.inf):
    """(times, data) of logged segments (times, data, checked), in logging
    order: at each sample time up to ``until`` the last checked sample if
    there is one, else the last pinned one; times ascending."""
    times = np.concatenate([t for t, _, _ in segments])
    data = np.hstack([d for _, d, _ in segments])
    checked = np.concatenate([np.full(len(t), c) for t, _, c in segments])
    order = np.lexsort((np.arange(len(times)), checked, times))
    times, data = times[order], data[:, order]
    last = np.r_[times[1:] != times[:-1], True] & (times <= until)
    return times[last], data[:, last]
