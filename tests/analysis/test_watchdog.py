"""The run watchdog: a run that diverges, stalls or overruns its budget stops within
seconds with a one-line reason, and a t_final that cannot fit the budget is refused."""

from __future__ import annotations

import time

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem

from sgo_drake import SimulationError, simulate
from sgo_drake.analysis.watchdog import RunBudget, Watchdog, WatchdogStop
from sgo_drake.scenarios import build, resolve_run


class _Scalar(LeafSystem):
    """x_dot = f(t, x): 1 until t = 0.01 s, then ``law``."""

    def __init__(self, law):
        super().__init__()
        self.law = law
        self.DeclareContinuousState(1)

    def DoCalcTimeDerivatives(self, context, derivatives):
        t, x = context.get_time(), context.get_continuous_state_vector()[0]
        derivatives.get_mutable_vector().SetAtIndex(0, 1.0 if t < 0.01 else self.law(x))


def _run_guarded(law, budget):
    builder = DiagramBuilder()
    builder.AddSystem(_Scalar(law))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetAccuracy(1e-6)
    simulator = Simulator(diagram, context)
    watchdog = Watchdog(diagram, budget, t_final=1.0)
    simulator.set_monitor(watchdog.monitor)
    start = time.perf_counter()
    try:
        with watchdog:
            simulator.AdvanceTo(1.0)
    except WatchdogStop:
        pass
    return watchdog, time.perf_counter() - start, context.get_time()


def _spin_forever(x):
    while True:  # a derivative that never returns
        pass


def test_a_nan_derivative_stalls_the_integrator_and_is_stopped():
    watchdog, wall, t = _run_guarded(lambda x: float("nan"), RunBudget(stall_s=1.0))
    assert watchdog.reason.startswith("the run stalled: simulated time has not advanced")
    assert t == pytest.approx(0.01, abs=1e-3)
    assert wall < 5.0


def test_a_derivative_that_never_returns_is_interrupted_by_the_timer_thread():
    watchdog, wall, _ = _run_guarded(_spin_forever, RunBudget(stall_s=1.0))
    assert "stalled" in watchdog.reason
    assert 1.0 <= wall < 5.0


def test_a_healthy_run_is_not_stopped():
    watchdog, _, t = _run_guarded(lambda x: -x, RunBudget(stall_s=1.0))
    assert watchdog.reason is None and t == pytest.approx(1.0)


def test_the_strict_law_with_an_error_controlled_integrator_stops_as_too_slow():
    """eq. 20 chatters: RK3 takes steps of ~4e-8 s; on the Python diagram the pace projects
    hours (the compiled backend's pace projects minutes, within the budget: it would run)."""
    loop = build(resolve_run("descent-moon", overrides=["descent.law=strict"]))
    start = time.perf_counter()
    with pytest.raises(SimulationError, match=r"the run is too slow: .* over the wall-clock "
                                              r"budget of 600 s"):
        simulate(loop, budget=RunBudget(stall_s=1.0), backend="python")
    assert time.perf_counter() - start < 10.0


def test_the_wall_clock_budget_ends_a_run():
    loop = build(resolve_run("descent-moon"))
    with pytest.raises(SimulationError, match="exceeded its wall-clock budget of 1e-06 s"):
        simulate(loop, budget=RunBudget(wall_time_s=1e-6, assumed_realtime_rate=1e9))


def test_the_step_budget_ends_a_run():
    loop = build(resolve_run("descent-moon"))
    with pytest.raises(SimulationError, match="exceeded its step budget of 10 integrator"):
        simulate(loop, budget=RunBudget(max_steps=10))


def test_a_t_final_past_the_budget_is_refused_before_running_unless_allowed():
    loop = build(resolve_run("descent-moon"))
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"t_final = 1e\+09 s is too long: expected wall time "
                                         r"about 1e\+09 s .*\(--allow-long\)"):
        simulate(loop, t_final=1e9)
    assert time.perf_counter() - start < 1.0
    budget = RunBudget(wall_time_s=1e-6, assumed_realtime_rate=1.0)
    with pytest.raises(SimulationError, match="wall-clock budget"):  # allowed: it runs
        simulate(loop, t_final=0.05, budget=budget, allow_long=True)


@pytest.mark.parametrize("field, value", [("wall_time_s", 0.0), ("stall_s", -1.0),
                                          ("max_steps", float("inf")), ("min_step_size", None),
                                          ("assumed_realtime_rate", True)])
def test_a_bad_budget_names_its_field(field, value):
    with pytest.raises(ValueError, match=rf"RunBudget\.{field} = .* allowed range is"):
        RunBudget(**{field: value})


@pytest.mark.parametrize("plant", ["reduced", "full"])
def test_a_descent_only_run_past_touchdown_fails_with_the_touchdown_time(plant):
    loop = build(resolve_run("descent-moon", plant=plant, t_final=1.3))
    with pytest.raises(SimulationError, match=r"the load reached the landing support at "
                                              r"t = 1\.10[78] s in a descent-only run"):
        simulate(loop)


def test_a_huge_but_finite_state_is_not_called_non_finite():
    """The cheap finiteness check (it was x.x, which overflows above 1e154) must not call a
    huge finite state non-finite (it stopped such a run with an empty state name); a NaN
    state still stops it."""
    builder = DiagramBuilder()
    builder.AddSystem(_Scalar(lambda x: 0.0))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    watchdog = Watchdog(diagram, RunBudget(), t_final=1.0)
    with watchdog:
        context.SetContinuousState([1e200])
        for k in range(2 * Watchdog.CHECK_EVERY):  # every check of the state comes round
            context.SetTime(1e-3 * (k + 1))
            status = watchdog.monitor(context)
            assert status.severity() == EventStatus.Succeeded().severity()
        assert watchdog.reason is None
        context.SetContinuousState([float("nan")])
        for k in range(Watchdog.CHECK_EVERY):
            context.SetTime(0.1 + 1e-3 * k)
            watchdog.monitor(context)
    assert watchdog.reason.startswith("the run diverged: state x[0] became non-finite at t = ")


def _tiny_step_watchdog(steps):
    """Feed ``Watchdog.monitor`` one context whose time advances by each of ``steps``."""
    builder = DiagramBuilder()
    builder.AddSystem(_Scalar(lambda x: 0.0))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    watchdog = Watchdog(diagram, RunBudget(max_tiny_steps=800, min_step_size=1e-7),
                        t_final=1.0)
    t = 0.0
    with watchdog:
        for dt in steps:
            t += dt
            context.SetTime(t)
            if watchdog.monitor(context).severity() != EventStatus.Succeeded().severity():
                break
    return watchdog


def test_tiny_steps_are_counted_in_windows_of_checks_and_stop_a_stalled_run():
    """The full check runs every CHECK_EVERY steps: a window whose steps are shorter than
    the floor on average counts all its steps as tiny; 800 in a row stop the run."""
    stalled = _tiny_step_watchdog([1e-3] + [4e-8] * 2000)
    assert stalled.reason.startswith("the run stalled: 800 integrator steps in a row shorter "
                                     "than 1e-07 s on average at t = ")
    assert 800 <= stalled.steps <= 800 + 2 * Watchdog.CHECK_EVERY
    # one normal step in each window keeps the mean above the floor: not stalled
    mixed = _tiny_step_watchdog(([4e-8] * (Watchdog.CHECK_EVERY - 1) + [1e-5]) * 250)
    assert mixed.reason is None and mixed.steps == 250 * Watchdog.CHECK_EVERY
