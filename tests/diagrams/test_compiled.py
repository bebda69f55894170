"""The compiled backend runs the same loops as the Python diagrams (sgo_drake.diagrams.compiled).

Agreement is checked per logged signal against a scale: the larger of the signal's range and
its largest magnitude over the run, and at least 1e-5 in the signal's SI unit (a signal that
stays below that, e.g. d_hat of a loop without drum disturbance at 1e-14 N m, is zero to
rounding, and its rounding differs between the two evaluation orders). Timing signals of the MPCs (wall-clock
QP times and the slow-solve counter) are machine-dependent and not compared.
"""

import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import SymbolicVectorSystem

from sgo_drake.analysis.metrics import descent_metrics
from sgo_drake.analysis.landing_metrics import landing_metrics
from sgo_drake.analysis.simulate import CompiledBackendFallback, simulate
from sgo_drake.diagrams.compiled import compile_loop, why_not_fused
from sgo_drake.diagrams.controllers import (DESCENT_CONTROLLERS, ControllerConfig,
                                            ControllerPorts)
from sgo_drake.diagrams.descent import build_descent
from sgo_drake.diagrams.mission import touchdown_time
from sgo_drake.params import copy_simulator_config
from sgo_drake.reproduction import FIGURES, run_config
from sgo_drake.scenarios import SCENARIOS, build, resolve_run

MACHINE_SIGNALS = {"qp_solve_time", "qp_slow_solves", "qp_solve_time_landing",
                   "qp_slow_solves_landing"}

#: every run of `sgo-drake reproduce`, as (scenario, controller, disturbance)
REPRODUCE_RUNS = sorted({key for spec in FIGURES.values() for key in spec.runs},
                        key=lambda k: (k[0], k[1], str(k[2])))


def _worst(a, b) -> tuple:
    """(largest |a - b| / scale over signals and samples, the signal)."""
    worst = (0.0, None)
    for name in a.names:
        if name == "t" or name in MACHINE_SIGNALS:
            continue
        x, y = a[name], b[name]
        scale = max(float(np.ptp(x)), float(np.max(np.abs(x))), 1e-5)
        err = float(np.max(np.abs(x - y))) / scale
        worst = max(worst, (err, name), key=lambda w: w[0])
    return worst


def _both(config, sim_config=None, t_final=None):
    loop = build(config, cache=False)
    results = {b: simulate(loop, config=sim_config, t_final=t_final, backend=b)
               for b in ("python", "compiled")}
    return results["python"], results["compiled"]


def _fixed_steps(config, step):
    cfg = copy_simulator_config(config.scenario.simulator_config)
    cfg.use_error_control = False
    cfg.max_step_size = step
    return cfg


@pytest.mark.parametrize("key", REPRODUCE_RUNS, ids=lambda k: "-".join(map(str, k)))
def test_fixed_step_runs_agree_on_every_signal_to_1e8(key):
    """RK3 at fixed 0.25 ms steps, the first 0.3 s (a mission: through touchdown)."""
    config = run_config(key)
    phase = SCENARIOS[config.scenario_name].phase
    t_final = 1.2 if phase == "mission" else 0.3
    py, comp = _both(config, _fixed_steps(config, 2.5e-4), t_final)
    assert comp.info["backend"] == "compiled" and py.info["backend"] == "python"
    assert comp.info["integrator_steps"] == py.info["integrator_steps"]
    err, name = _worst(py, comp)
    assert err < 1e-8, f"{name} differs by {err:.2e} of its scale"


@pytest.mark.slow
@pytest.mark.parametrize("key", REPRODUCE_RUNS, ids=lambda k: "-".join(map(str, k)))
def test_default_runs_agree_within_1e4_and_metrics_to_4_digits(key):
    """The scenario's own settings (error control may pick slightly different steps)."""
    config = run_config(key)
    py, comp = _both(config)
    err, name = _worst(py, comp)
    assert err < 1e-4, f"{name} differs by {err:.2e} of its scale"
    measure = descent_metrics if SCENARIOS[config.scenario_name].phase == "descent" else \
        landing_metrics
    a, b = measure(py, config.params), measure(comp, config.params)
    assert set(a) == set(b)
    for metric, value in a.items():
        if isinstance(value, bool) or not isinstance(value, float) or not np.isfinite(value):
            assert b[metric] == value or (value != value and b[metric] != b[metric]), metric
            continue
        # 4 significant digits, or equal to rounding where the metric is ~0 (1e-11 N)
        assert b[metric] == pytest.approx(value, rel=5e-4, abs=1e-8), metric


def test_the_mission_touchdown_is_found_by_the_same_witness_to_1e9_s():
    config = resolve_run("mission-moon")
    loop = build(config, cache=False)
    compiled = compile_loop(loop)
    assert "touchdown_detector" in compiled.kept  # the hybrid part stays as it is
    assert "supervisor" in compiled.fused  # the routing is a law like the others
    py, comp = (simulate(loop, backend=b) for b in ("python", "compiled"))
    jumps = [np.flatnonzero(np.diff(r["phase"]) != 0) for r in (py, comp)]
    assert [len(j) for j in jumps] == [1, 1]  # the phase switches once
    assert comp["phase"][-1] == 1.0
    # the switch time itself, read from each diagram's final context
    from sgo_drake.analysis.simulate import prepare_backend
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    times = []
    for backend in ("python", "compiled"):
        diagram, context, *_ = prepare_backend(loop, backend)
        simulator = Simulator(diagram, context)
        ApplySimulatorConfig(config.scenario.simulator_config, simulator)
        context.SetAccuracy(config.scenario.simulator_config.accuracy)
        simulator.AdvanceTo(1.2)
        detector = loop.systems["touchdown_detector"] if backend == "python" else \
            compiled.system(loop.systems["touchdown_detector"])
        times.append(detector.touchdown_time(detector.GetMyContextFromRoot(context)))
    assert times[0] == pytest.approx(1.1066, abs=1e-4)
    assert times[1] == pytest.approx(times[0], abs=1e-9)
    assert touchdown_time(loop, loop.create_context()) is None  # starts in the descent


def test_sampled_and_qp_laws_stay_python_and_still_sample():
    loop = build(resolve_run("descent-moon", controller="ofmpc"), cache=False)
    compiled = compile_loop(loop)
    assert set(compiled.kept) == {"ofmpc"}
    assert "discrete" in compiled.kept["ofmpc"]
    comp = simulate(loop, t_final=0.05, backend="compiled")
    tau = comp["tau_command"]
    changes = np.flatnonzero(np.diff(tau) != 0)
    # the MPC's period is 1 ms (one QP per period), logged at 1 ms: a new value per sample
    assert len(changes) > 30


def test_each_fused_law_comes_from_its_leaf_system_and_the_state_is_the_same():
    loop = build(resolve_run("landing-moon"), cache=False)
    compiled = compile_loop(loop)
    assert set(compiled.fused) >= {"motor_drum", "pam", "load", "support", "landing_observer",
                                   "impedance", "pam_law"}
    assert compiled.kept == {}
    laws = [s for s in compiled.diagram.GetSystems() if isinstance(s, SymbolicVectorSystem)]
    assert laws and all(s.get_name().startswith("compiled_") for s in laws)
    source = loop.create_context()
    target = compiled.context_like(source)
    for system in (loop.plant.motor_drum, loop.plant.load):
        expected = system.GetMyContextFromRoot(source).get_continuous_state_vector()
        np.testing.assert_array_equal(compiled.continuous_state(system, target),
                                      expected.CopyToVector())
    # the derivatives of the whole diagram at the initial state are the same numbers
    xdot_py = loop.diagram.EvalTimeDerivatives(source).CopyToVector()
    xdot_c = compiled.diagram.EvalTimeDerivatives(target).CopyToVector()
    for system in (loop.plant.motor_drum, loop.plant.load):
        index_py = _python_index(loop.diagram, system)
        index_c = compiled.root_state_index(system)
        np.testing.assert_allclose(xdot_c[index_c:index_c + 2], xdot_py[index_py:index_py + 2],
                                   rtol=1e-12, atol=1e-12)


def _observer_derivative(compiled) -> str:
    _, state, dynamics, _ = compiled.expressions["compiled_dynamics"]
    observer = [n for n, v in enumerate(state) if v.get_name().startswith("pdt_observer")]
    assert len(observer) == 1
    return dynamics[observer[0]].to_string()


def test_expanding_cancels_the_torque_the_observer_subtracts_and_keeps_the_values(
        monkeypatch):
    """The PdT observer (eq. 14) reads the drum's acceleration, which holds the motor
    torque, and subtracts the torque again: once expanded, its fused derivative no longer
    holds the controller law (eq. 22, whose fractional powers print as ``pow``), and the
    derivatives are the same numbers to rounding."""
    import sgo_drake.diagrams.compiled.build as compiled_build

    loop = build(resolve_run("descent-moon", plant="reduced", disturbance="d2"), cache=False)
    compiled = compile_loop(loop, cache=False)
    assert "pow(" not in _observer_derivative(compiled)
    with monkeypatch.context() as patch:  # composed as wired, not expanded: the law is there
        patch.setattr(compiled_build, "expanded_if_smaller", lambda e: np.asarray(e))
        assert "pow(" in _observer_derivative(compile_loop(loop, cache=False))
    source = loop.create_context()
    target = compiled.context_like(source)
    for t in (0.0, 0.37, 0.81):
        source.SetTime(t)
        target.SetTime(t)
        xdot_py = loop.diagram.EvalTimeDerivatives(source).CopyToVector()
        xdot_c = compiled.diagram.EvalTimeDerivatives(target).CopyToVector()
        for system in (loop.plant.motor_drum, loop.systems["observer"]):
            n = system.num_continuous_states()
            index_py = _python_index(loop.diagram, system)
            index_c = compiled.root_state_index(system)
            np.testing.assert_allclose(xdot_c[index_c:index_c + n],
                                       xdot_py[index_py:index_py + n], rtol=1e-12, atol=1e-9)


def test_expanded_keeps_if_then_else_as_terms_and_never_grows_an_expression():
    from pydrake.symbolic import Variable, if_then_else
    from pydrake.symbolic import max as symbolic_max

    from sgo_drake.diagrams.compiled.expressions import expanded, expanded_if_smaller

    x, y = Variable("x"), Variable("y")
    branch = if_then_else(x > 0, (x + y) - y, y * (x - x))  # Drake cannot Expand these
    with pytest.raises(RuntimeError, match="Not yet implemented"):
        (branch + x).Expand()
    # the branches are expanded on their own, and equal branches cancel as one term
    assert expanded(branch).EqualTo(if_then_else(x > 0, x + 0.0, 0.0 * y))
    assert expanded((branch + 2 * x) - branch).EqualTo(2 * x)
    # a polynomial in a branch (the PAM force in the phase-switched pressure, eq. 7) is
    # collected in it: the branch is evaluated once, and the value is the same
    pressure = if_then_else(x > 0, x * y, y)
    force = symbolic_max((3 + 2 * pressure) * x + (1 - pressure) * y + 5 * pressure, 0.0)
    assert force.to_string().count("if (") == 3
    collected_force = expanded(force)
    assert collected_force.to_string().count("if (") == 1
    for point in ({x: 0.3, y: -2.0}, {x: -1.5, y: 4.0}, {x: 2.0, y: 7.0}):
        assert collected_force.Evaluate(point) == pytest.approx(force.Evaluate(point),
                                                                rel=1e-14)
    # a product of sums multiplied out is longer: the shorter form is kept
    product = (x + y + 1) * (x - y + 2) * (x + 2 * y - 3)
    kept = expanded_if_smaller([product, (x + y) - y])
    assert kept[0].EqualTo(product) and kept[1].EqualTo(x + 0.0)


def test_a_constant_source_fuses_at_its_value_and_a_context_with_another_is_refused():
    """ConstantVectorSource values are context parameters: the compiled laws hold the value
    as a constant, so a context holding another value must not run on them silently."""
    from sgo_drake.diagrams.compiled import CompileError

    loop = build(resolve_run("descent-moon", plant="reduced", disturbance="d2"), cache=False)
    compiled = compile_loop(loop, cache=False)
    assert "load_disturbance" in compiled.fused
    assert "load_disturbance" not in {s.get_name() for s in compiled.diagram.GetSystems()}
    source_law, = [s for s in compiled.diagram.GetSystems() if isinstance(
        s, SymbolicVectorSystem)]
    assert source_law.num_input_ports() == 0 or source_law.get_input_port(0).size() == 0
    context = loop.create_context()
    compiled.context_like(context)  # the built value: accepted
    load, = [s for s in compiled._source_systems if s.get_name() == "load_disturbance"]
    load.get_mutable_source_value(load.GetMyMutableContextFromRoot(context)).SetFromVector(
        [5.0])
    with pytest.raises(CompileError, match=r"'load_disturbance' in the context \(\[5.0\]\) "
                                           r"is not the one compiled \(\[0.0\]\)"):
        compiled.context_like(context)


def _python_index(diagram, system):
    from sgo_drake.analysis.simulate import root_state_index_in

    return root_state_index_in(diagram)(system)


def test_a_loop_compiles_once_and_a_rebuilt_run_reuses_it():
    config = resolve_run("descent-moon")
    loop = build(config)
    assert build(config) is loop  # the same resolved run: the same loop
    first = compile_loop(loop)
    assert compile_loop(loop) is first
    assert build(resolve_run("descent-mars")) is not loop


def test_why_not_fused_names_the_reason():
    from sgo_drake.systems.phase_supervisor import PhaseSupervisor
    from sgo_drake.systems.pdt_observer import PdTDisturbanceObserver

    assert why_not_fused(PhaseSupervisor(mode="input")) is None
    assert "discrete" in why_not_fused(PhaseSupervisor(mode="detect"))
    assert why_not_fused(PdTDisturbanceObserver()) is None


class _HeldTorque(LeafSystem):
    """A sampled torque law without a scalar converter: Drake's Clone cannot copy it."""

    def __init__(self, torque: float):
        super().__init__()
        self.DeclareVectorInputPort("omega", 1)
        state = self.DeclareDiscreteState(np.array([torque]))
        self.DeclarePeriodicDiscreteUpdateEvent(1e-3, 0.0, self._update)
        self.DeclareStateOutputPort("tau", state)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetFromVector(
            context.get_discrete_state_vector().CopyToVector())


def test_a_loop_that_cannot_compile_runs_on_python_with_one_line_naming_the_system():
    name = "test_held_torque"

    class HeldTorque(ControllerConfig, phase="descent", name=name):
        def add(self, ci):
            law = ci.builder.AddNamedSystem("held_torque", _HeldTorque(
                ci.params.rig.M * ci.params.rig.g * ci.params.rig.r))
            ci.builder.Connect(ci.measured["omega"], law.get_input_port(0))
            return ControllerPorts(tau_command=law.get_output_port(0), holds_output=True)

    try:
        config = resolve_run("descent-moon")
        loop = build_descent(config.params, config.scenario, name, "reduced")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = simulate(loop, t_final=0.05)
        python = simulate(loop, t_final=0.05, backend="python")
    finally:
        DESCENT_CONTROLLERS.pop(name)
    fallbacks = [w for w in caught if issubclass(w.category, CompiledBackendFallback)]
    assert len(fallbacks) == 1
    message = str(fallbacks[0].message)
    assert "\n" not in message
    assert message.startswith("compiled backend: system 'held_torque' (_HeldTorque) cannot "
                              "be copied into a new diagram")
    assert message.endswith("; running the Python diagram")
    assert result.info["backend"] == "python" and result.info["backend_note"] == message
    np.testing.assert_array_equal(result["omega"], python["omega"])  # the same run


def test_a_bad_backend_is_refused_before_running():
    loop = build(resolve_run("descent-moon"))
    with pytest.raises(ValueError, match=r"backend = 'fast' is invalid: allowed values are "
                                         r"compiled, python"):
        simulate(loop, backend="fast")


def test_drake_symbolic_vector_system_without_state_aborts_in_a_continuous_diagram():
    """Why each stateless fused law carries a constant dummy state: shown on the installed
    Drake in a subprocess (DRAKE_DEMAND aborts). When this test fails, Drake no longer
    aborts and the dummy state can go (``dummy_state`` in
    sgo_drake.diagrams.compiled.build._add_fused_laws)."""
    script = textwrap.dedent("""
        from pydrake.symbolic import Variable
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import (ConstantVectorSource, Integrator,
                                                SymbolicVectorSystem)
        u = Variable("u")
        builder = DiagramBuilder()
        law = builder.AddSystem(SymbolicVectorSystem(input=[u], output=[2 * u]))
        source = builder.AddSystem(ConstantVectorSource([1.0]))
        integrator = builder.AddSystem(Integrator(1))
        builder.Connect(source.get_output_port(), law.get_input_port())
        builder.Connect(law.get_output_port(), integrator.get_input_port())
        diagram = builder.Build()
        diagram.EvalTimeDerivatives(diagram.CreateDefaultContext())
        print("no abort")
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode != 0 and "no abort" not in run.stdout
    assert "dynamics_.size() > 0" in run.stderr


def test_the_cli_backend_option_is_recorded_in_metrics_json(tmp_path):
    import json

    from sgo_drake.cli import main

    for backend in ("python", "compiled"):
        out = tmp_path / backend
        assert main(["simulate", "descent-moon", "--t-final", "0.05", "--backend", backend,
                     "--out", str(out)]) == 0
        run = json.loads((out / "metrics.json").read_text())["run"]
        assert run["backend"] == backend
