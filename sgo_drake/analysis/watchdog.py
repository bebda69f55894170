"""A run watchdog: stop a simulation that diverges, stalls or runs past its budget.

Two guards work together, because a stuck run can be stuck in two places:

- the simulator's monitor (``Simulator.set_monitor``), called after every integrator step,
  checks the state for non-finite values, the step count, steps below a floor, the
  wall-clock budget, and the pace: a run whose rate so far projects it past twice the
  budget is stopped once ``stall_s`` have passed;
- a timer thread catches what the monitor cannot see: an error-controlled integrator that
  keeps shrinking one step (a non-finite or extremely stiff derivative) never completes a
  step, so the monitor is never called. When no step has completed for ``stall_s`` of wall
  time, or the wall budget has passed, the thread raises :class:`WatchdogStop` in the
  simulating thread (``PyThreadState_SetAsyncExc``). The exception surfaces at the next
  Python bytecode, which the Python LeafSystems' derivative callbacks run, so the stuck
  step unwinds through Drake. No signal handler is installed.

Either guard ends the run with a one-line reason, which ``simulate`` turns into a
``SimulationError``.
"""

from __future__ import annotations

import ctypes
import math
import threading
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import EventStatus


_SUCCEEDED = EventStatus.Succeeded()  # one object for every step that is fine


class WatchdogStop(BaseException):  # noqa: N818 - not an error of the caller's code
    """Raised inside the simulating thread by the watchdog's timer thread.

    A BaseException, so that ``except Exception`` in a user's LeafSystem cannot swallow it.
    """


@dataclass(frozen=True)
class RunBudget:
    """Limits of one simulation run; a run past any of them is stopped with its reason.

    Args:
        wall_time_s: wall-clock budget of one run [s].
        stall_s: wall time without one completed integrator step that counts as stalled [s].
        max_steps: integrator steps.
        min_step_size: steps shorter than this [s] count as tiny (1e-7 s: ten thousand
            times below the scenarios' 1 ms max step; a chattering law such as eq. 20 with
            RK3 takes steps of about 4e-8 s, and touchdown isolation only a few short ones)
            ...
        max_tiny_steps: ... and this many tiny steps in a row count as stalled (about 2 s
            of wall time on the compiled backend, whatever the pace).
        assumed_realtime_rate: simulated seconds per wall second assumed by
            :meth:`estimate_wall_time` to refuse a ``t_final`` that cannot fit the budget
            (the measured rates are 1.4 to 2 on a 2-core machine: 1 is conservative).
    """

    wall_time_s: float = 600.0
    stall_s: float = 5.0
    max_steps: int = 50_000_000
    min_step_size: float = 1e-7
    max_tiny_steps: int = 100_000
    assumed_realtime_rate: float = 1.0

    def __post_init__(self):
        for name, lo in (("wall_time_s", 0.0), ("stall_s", 0.0), ("max_steps", 0),
                         ("min_step_size", 0.0), ("max_tiny_steps", 0),
                         ("assumed_realtime_rate", 0.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or not value > lo:
                raise ValueError(f"RunBudget.{name} = {value!r} is invalid: allowed range is "
                                 f"({lo:g}, inf)")

    def estimate_wall_time(self, t_final: float) -> float:
        """Expected wall time [s] of a run of ``t_final`` simulated seconds."""
        return float(t_final) / self.assumed_realtime_rate

    def check_t_final(self, t_final: float, allow_long: bool = False) -> None:
        """Refuse, before running, a ``t_final`` whose expected wall time exceeds the budget."""
        estimate = self.estimate_wall_time(t_final)
        if estimate > self.wall_time_s and not allow_long:
            raise ValueError(
                f"t_final = {t_final:g} s is too long: expected wall time about "
                f"{estimate:.3g} s (at {self.assumed_realtime_rate:g} simulated s per wall s) "
                f"exceeds the run budget of {self.wall_time_s:g} s; shorten t_final, raise "
                "the budget, or allow long runs (--allow-long)")


class Watchdog:
    """Guards one ``Simulator.AdvanceTo``; use as a context manager around it.

    ``monitor`` is to be passed to ``Simulator.set_monitor`` (it may chain ``then``, a
    callable of the time, e.g. a progress line). After ``AdvanceTo`` returns or raises,
    :attr:`reason` says why the watchdog stopped the run (None if it did not): the monitor
    ends the run as "reached termination", so the caller must check it.
    """

    #: the state, ``stop_when``, the budgets and the progress line are checked at the first
    #: step and then every this many steps: the full check costs about 15 us a step in
    #: Python, a whole compiled descent step about 20 us; a step that is not checked costs
    #: only the call (about 3 us)
    CHECK_EVERY = 8

    def __init__(self, system, budget: RunBudget, t_final: float | None = None,
                 state_names=None, then=None, stop_when=None):
        self.system, self.budget, self.then = system, budget, then
        # fn(root_context, x) -> reason or None: the run's own end (x: the root's
        # continuous state vector, already read for the finiteness check)
        self.stop_when = stop_when
        self.t_final = t_final
        self._t0 = 0.0
        self.state_names = list(state_names) if state_names is not None else None
        self.reason = None
        self.steps = 0
        self.tiny = 0
        self.last_t = None
        self._last_checked_step = 0
        self._progress_t = -math.inf
        self._progress_wall = None
        self._start = None
        self._last_step_wall = None
        self._lock = threading.Lock()
        self._running = False
        self._thread = None
        self._target = None
        self._done = threading.Event()

    # -- the monitor -------------------------------------------------------------------

    def _fail(self, reason: str):
        # ReachedTermination, not Failed: AdvanceTo returns and the caller raises with
        # ``reason`` (pydrake 1.51 crashes formatting Failed for a LeafSystem root)
        self.reason = reason
        return EventStatus.ReachedTermination(self.system, reason)

    def monitor(self, context):
        self.steps += 1
        if self.steps % self.CHECK_EVERY and self.steps > 1:
            return _SUCCEEDED
        return self._check(context)

    def _check(self, context):
        t, steps = context.get_time(), self.steps
        budget = self.budget
        if self.last_t is None:
            self._t0 = t
        else:  # the steps since the last check count as tiny if their mean is below the floor
            window = steps - self._last_checked_step
            self.tiny = self.tiny + window if t - self.last_t < window * budget.min_step_size \
                else 0
        self.last_t, self._last_checked_step = t, steps
        now = time.perf_counter()
        self._last_step_wall = now
        if t - self._progress_t >= budget.min_step_size:
            self._progress_t, self._progress_wall = t, now
        x = context.get_continuous_state_vector().CopyToVector()
        # NaN and inf propagate through the sum: a cheap test, confirmed element by element
        # (finite states summing past 1.8e308 overflow it without being non-finite)
        if x.size and not math.isfinite(x.sum()) and not np.all(np.isfinite(x)):
            bad = np.nonzero(~np.isfinite(x))[0]
            names = ([self.state_names[i] for i in bad] if self.state_names
                     and len(self.state_names) == x.size else [f"x[{i}]" for i in bad])
            return self._fail(f"the run diverged: state {', '.join(names[:4])} became "
                              f"non-finite at t = {t:.6g} s")
        if self.stop_when is not None:
            reason = self.stop_when(context, x)
            if reason is not None:
                return self._fail(reason)
        if now - self._progress_wall > budget.stall_s:
            return self._fail(f"the run stalled: simulated time has not advanced past "
                              f"t = {self._progress_t:.6g} s in {budget.stall_s:g} s of wall "
                              "time (a non-finite or extremely stiff derivative)")
        if self.tiny >= budget.max_tiny_steps:
            return self._fail(f"the run stalled: {budget.max_tiny_steps} integrator steps in "
                              f"a row shorter than {budget.min_step_size:g} s on average at "
                              f"t = {t:.6g} s "
                              "(a stiff or chattering law: use a sampled controller or an "
                              "implicit integrator)")
        if self.steps > budget.max_steps:
            return self._fail(f"the run exceeded its step budget of {budget.max_steps} "
                              f"integrator steps at t = {t:.6g} s")
        wall = now - self._start
        if wall > budget.wall_time_s:
            return self._fail(f"the run exceeded its wall-clock budget of "
                              f"{budget.wall_time_s:g} s at t = {t:.6g} s")
        if self.t_final is not None and wall > budget.stall_s and t > self._t0:
            projected = wall * (self.t_final - self._t0) / (t - self._t0)
            if projected > 2.0 * budget.wall_time_s:
                return self._fail(
                    f"the run is too slow: {t - self._t0:.3g} of {self.t_final - self._t0:.3g} "
                    f"s simulated in {wall:.1f} s of wall time, about {projected:.3g} s in all, "
                    f"over the wall-clock budget of {budget.wall_time_s:g} s (a stiff or "
                    "chattering law: use a sampled controller or an implicit integrator)")
        if self.then is not None:
            self.then(t)
        return _SUCCEEDED

    # -- the timer thread ----------------------------------------------------------------

    def _watch(self):
        budget = self.budget
        period = min(0.1, budget.stall_s / 10)
        while not self._done.wait(period):
            now = time.perf_counter()
            if now - min(self._last_step_wall, self._progress_wall) > budget.stall_s:
                t = self.last_t if self.last_t is not None else 0.0
                reason = (f"the run stalled: simulated time has not advanced past "
                          f"t = {t:.6g} s in {budget.stall_s:g} s of wall time (a "
                          "non-finite or extremely stiff derivative)")
            elif now - self._start > budget.wall_time_s:
                reason = (f"the run exceeded its wall-clock budget of "
                          f"{budget.wall_time_s:g} s after t = "
                          f"{self.last_t if self.last_t is not None else 0.0:.6g} s")
            else:
                continue
            with self._lock:
                if self._running:
                    self.reason = reason
                    ctypes.pythonapi.PyThreadState_SetAsyncExc(
                        ctypes.c_ulong(self._target), ctypes.py_object(WatchdogStop))
                    self._running = False
            return

    def __enter__(self):
        self._start = self._last_step_wall = self._progress_wall = time.perf_counter()
        self._target = threading.get_ident()
        self._running = True
        self._thread = threading.Thread(target=self._watch, name="sgo-drake-watchdog",
                                        daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        with self._lock:
            self._running = False
        self._done.set()
        self._thread.join()
        return False
