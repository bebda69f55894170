"""PhaseSupervisor: touchdown witness (docs/model.md section 5) and the fixed-phase input mode."""

import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Evaluate, Expression, Variable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (ConstantVectorSource, Gain, Integrator, Linearize,
                                        LogVectorOutput)

from sgo_drake.systems.phase_supervisor import PhaseSupervisor

ROUTED = ["tau_descent", "tau_landing", "pressure_descent", "pressure_landing"]
OUTPUTS = ["tau", "pressure_command", "phase"]
VALUES = dict(tau_descent=22.5, tau_landing=140.0, pressure_descent=3.573,
              pressure_landing=6.0)
A_MOON = 9.8 / 6


# -- structure -------------------------------------------------------------------------


def test_witness_mode_ports_feedthrough_and_state():
    sys = PhaseSupervisor()
    assert sys.mode == "witness"
    assert port_names(sys) == (["x2"] + ROUTED, OUTPUTS)
    for name in OUTPUTS:
        assert not feedthrough(sys, "x2", name)  # x2 only acts through the witness
    assert feedthrough(sys, "tau_descent", "tau") and feedthrough(sys, "tau_landing", "tau")
    assert not feedthrough(sys, "pressure_landing", "tau")
    assert feedthrough(sys, "pressure_descent", "pressure_command")
    assert feedthrough(sys, "pressure_landing", "pressure_command")
    assert not feedthrough(sys, "tau_landing", "pressure_command")
    assert not any(feedthrough(sys, name, "phase") for name in ["x2"] + ROUTED)
    context = sys.CreateDefaultContext()
    assert context.num_continuous_states() == 0 and context.num_discrete_state_groups() == 1
    assert context.get_discrete_state(0).size() == 2
    assert sys.touchdown_time(context) is None
    assert len(sys.GetWitnessFunctions(context)) == 1


def test_input_mode_ports_and_feedthrough():
    sys = PhaseSupervisor(mode="input")
    assert port_names(sys) == (["phase_command"] + ROUTED, OUTPUTS)
    for name in OUTPUTS:
        assert feedthrough(sys, "phase_command", name)
    assert feedthrough(sys, "tau_landing", "tau")
    assert not feedthrough(sys, "tau_landing", "pressure_command")
    assert feedthrough(sys, "pressure_landing", "pressure_command")
    assert not any(feedthrough(sys, name, "phase") for name in ROUTED)
    assert sys.CreateDefaultContext().num_total_states() == 0


def test_detect_mode_is_the_witness_alone_and_copies_itself():
    sys = PhaseSupervisor(mode="detect")
    assert port_names(sys) == (["x2"], ["phase"])
    assert not feedthrough(sys, "x2", "phase")
    context = sys.CreateDefaultContext()
    assert context.num_discrete_state_groups() == 1 and context.get_discrete_state(0).size() == 2
    assert len(sys.GetWitnessFunctions(context)) == 1
    with pytest.raises(ValueError, match="'detect' supports float only"):
        sys.ToAutoDiffXd()
    sys.set_name("touchdown_detector")
    copy = sys.fresh_copy()  # Drake's Clone goes through AutoDiffXd, which it refuses
    assert copy is not sys and copy.mode == "detect" and copy.get_name() == "touchdown_detector"


@pytest.mark.parametrize("a", [A_MOON, 0.38 * 9.8], ids=["moon", "mars"])
def test_detect_feeding_input_mode_switches_at_the_witness_instant(a):
    """The mission's pair: detect (witness, state) -> input mode (routing, a plain law)."""
    h = 1.0
    runs = {}
    for layout in ("witness", "detect+input"):
        builder = DiagramBuilder()
        position = _falling_position(builder, a)
        if layout == "witness":
            sup = detector = builder.AddSystem(PhaseSupervisor())
            builder.Connect(position.get_output_port(), sup.GetInputPort("x2"))
        else:
            detector = builder.AddSystem(PhaseSupervisor(mode="detect"))
            sup = builder.AddSystem(PhaseSupervisor(mode="input"))
            builder.Connect(position.get_output_port(), detector.GetInputPort("x2"))
            builder.Connect(detector.GetOutputPort("phase"), sup.GetInputPort("phase_command"))
        _routing_sources(builder, sup)
        tau_log = LogVectorOutput(sup.GetOutputPort("tau"), builder)
        diagram = builder.Build()
        simulator = _simulator(diagram)
        context = simulator.get_mutable_context()
        position.set_integral_value(position.GetMyMutableContextFromRoot(context), [h])
        simulator.AdvanceTo(math.sqrt(2 * h / a) + 0.2)
        runs[layout] = (detector.touchdown_time(detector.GetMyContextFromRoot(context)),
                        tau_log.FindLog(context).data()[0])
    assert runs["detect+input"][0] == runs["witness"][0]
    np.testing.assert_array_equal(runs["detect+input"][1], runs["witness"][1])


def test_witness_mode_is_float_only_and_bad_arguments_raise():
    with pytest.raises(ValueError, match="float only"):
        PhaseSupervisor().ToAutoDiffXd()
    with pytest.raises(ValueError, match="mode"):
        PhaseSupervisor(mode="timer")
    sys = PhaseSupervisor()
    with pytest.raises(ValueError, match="phase"):
        sys.set_phase(sys.CreateDefaultContext(), 2)
    with pytest.raises(ValueError, match="witness"):
        PhaseSupervisor(mode="input").touchdown_time(None)


# -- witness mode ----------------------------------------------------------------------


def _routing_sources(builder, sup):
    for name, value in VALUES.items():
        source = builder.AddSystem(ConstantVectorSource([value]))
        builder.Connect(source.get_output_port(), sup.GetInputPort(name))


def _falling_position(builder, a):
    """x2'' = -a as two integrators; returns the position integrator."""
    accel = builder.AddSystem(ConstantVectorSource([-a]))
    velocity = builder.AddSystem(Integrator(1))
    position = builder.AddSystem(Integrator(1))
    builder.Connect(accel.get_output_port(), velocity.get_input_port())
    builder.Connect(velocity.get_output_port(), position.get_input_port())
    return position


def _falling_load_diagram(h, a):
    """x2 = h - a t^2 / 2 as a double integrator (continuous state), into the supervisor."""
    builder = DiagramBuilder()
    position = _falling_position(builder, a)
    sup = builder.AddSystem(PhaseSupervisor())
    builder.Connect(position.get_output_port(), sup.GetInputPort("x2"))
    _routing_sources(builder, sup)
    logs = {name: LogVectorOutput(sup.GetOutputPort(name), builder) for name in OUTPUTS}
    logs["x2"] = LogVectorOutput(position.get_output_port(), builder)
    diagram = builder.Build()
    return diagram, sup, position, logs


def _simulator(diagram, accuracy=1e-8, set_context_accuracy=True):
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=accuracy,
                                         max_step_size=1e-2), simulator)
    if set_context_accuracy:
        simulator.get_mutable_context().SetAccuracy(accuracy)
    return simulator


@pytest.mark.parametrize("a", [A_MOON, 0.38 * 9.8], ids=["moon", "mars"])
def test_witness_switches_once_at_touchdown_time_and_routes_the_landing_commands(a):
    h = 1.0
    diagram, sup, position, logs = _falling_load_diagram(h, a)
    simulator = _simulator(diagram)
    context = simulator.get_mutable_context()
    position.set_integral_value(position.GetMyMutableContextFromRoot(context), [h])
    simulator.Initialize()
    sup_context = sup.GetMyContextFromRoot(context)
    assert sup.phase(sup_context) == 0.0 and sup.touchdown_time(sup_context) is None
    t_touch = math.sqrt(2 * h / a)  # 1.10657 s (Moon), 0.73283 s (Mars)
    simulator.AdvanceTo(t_touch + 0.3)

    t_switch = sup.touchdown_time(sup_context)
    assert t_switch == pytest.approx(t_touch, abs=1e-6)
    assert sup.phase(sup_context) == 1.0
    phase_log = logs["phase"].FindLog(context)
    times, phase = phase_log.sample_times(), phase_log.data()[0]
    assert set(np.unique(phase)) == {0.0, 1.0}
    assert np.count_nonzero(np.diff(phase)) == 1 and np.all(np.diff(phase) >= 0)  # once
    assert np.all(phase[times < t_switch] == 0.0) and np.all(phase[times > t_switch] == 1.0)
    tau = logs["tau"].FindLog(context).data()[0]
    pressure = logs["pressure_command"].FindLog(context).data()[0]
    landing = phase == 1.0
    assert np.all(tau[~landing] == VALUES["tau_descent"])
    assert np.all(tau[landing] == VALUES["tau_landing"])
    assert np.all(pressure[~landing] == VALUES["pressure_descent"])
    assert np.all(pressure[landing] == VALUES["pressure_landing"])
    x2_log = logs["x2"].FindLog(context)
    assert np.all(x2_log.data()[0][x2_log.sample_times() < t_switch] > 0)
    assert len(sup.GetWitnessFunctions(sup_context)) == 0  # withdrawn after the switch


def test_witness_never_returns_to_descent_when_the_load_rebounds_and_falls_again():
    """x2 = h cos(w t) from an oscillator: down at 0.125 s, up at 0.375 s, down at 0.625 s."""
    h, w = 0.05, 2 * math.pi * 2.0
    builder = DiagramBuilder()
    velocity = builder.AddSystem(Integrator(1))
    position = builder.AddSystem(Integrator(1))
    spring = builder.AddSystem(Gain(-w**2, 1))
    builder.Connect(spring.get_output_port(), velocity.get_input_port())
    builder.Connect(velocity.get_output_port(), position.get_input_port())
    builder.Connect(position.get_output_port(), spring.get_input_port())
    sup = builder.AddSystem(PhaseSupervisor())
    builder.Connect(position.get_output_port(), sup.GetInputPort("x2"))
    _routing_sources(builder, sup)
    phase_log = LogVectorOutput(sup.GetOutputPort("phase"), builder)
    x2_log = LogVectorOutput(position.get_output_port(), builder)
    diagram = builder.Build()
    simulator = _simulator(diagram)
    context = simulator.get_mutable_context()
    position.set_integral_value(position.GetMyMutableContextFromRoot(context), [h])
    simulator.AdvanceTo(0.8)  # two downward crossings, one upward in between
    sup_context = sup.GetMyContextFromRoot(context)
    assert sup.touchdown_time(sup_context) == pytest.approx(0.125, abs=1e-6)
    x2 = x2_log.FindLog(context).data()[0]
    assert x2.max() == pytest.approx(h, rel=1e-3) and x2[-1] < 0  # it did come back up
    data = phase_log.FindLog(context)
    phase = data.data()[0]
    assert np.count_nonzero(np.diff(phase)) == 1
    assert np.all(phase[data.sample_times() > 0.13] == 1.0)
    assert sup.GetOutputPort("tau").Eval(sup_context)[0] == VALUES["tau_landing"]


@pytest.mark.parametrize("x2_start", [0.0, -0.01])
def test_a_run_that_starts_at_or_below_the_support_starts_in_the_landing_phase(x2_start):
    diagram, sup, position, logs = _falling_load_diagram(1.0, A_MOON)
    simulator = _simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetTime(0.25)
    position.set_integral_value(position.GetMyMutableContextFromRoot(context), [x2_start])
    simulator.Initialize()
    sup_context = sup.GetMyContextFromRoot(context)
    assert sup.phase(sup_context) == 1.0
    assert sup.touchdown_time(sup_context) == 0.25
    simulator.AdvanceTo(0.3)
    assert np.all(logs["phase"].FindLog(context).data()[0] == 1.0)


def test_set_phase_writes_the_state_and_the_routing_follows():
    sys = PhaseSupervisor()
    context = sys.CreateDefaultContext()
    fix_inputs(sys, context, dict(x2=0.3, **VALUES))
    assert sys.GetOutputPort("tau").Eval(context)[0] == VALUES["tau_descent"]
    sys.set_phase(context, 1, touchdown_time=0.42)
    assert sys.touchdown_time(context) == 0.42
    assert sys.GetOutputPort("phase").Eval(context)[0] == 1.0
    assert sys.GetOutputPort("tau").Eval(context)[0] == VALUES["tau_landing"]
    assert sys.GetOutputPort("pressure_command").Eval(context)[0] == VALUES["pressure_landing"]
    sys.set_phase(context, 0)
    assert sys.touchdown_time(context) is None
    assert sys.GetOutputPort("pressure_command").Eval(context)[0] == VALUES["pressure_descent"]


def test_without_context_accuracy_drake_refuses_to_isolate_the_witness():
    """The style-guide pitfall: ApplySimulatorConfig does not set the context accuracy."""
    diagram, _, position, _ = _falling_load_diagram(1.0, A_MOON)
    simulator = _simulator(diagram, set_context_accuracy=False)
    context = simulator.get_mutable_context()
    position.set_integral_value(position.GetMyMutableContextFromRoot(context), [1.0])
    simulator.AdvanceTo(1.0)  # no crossing yet: nothing to isolate
    with pytest.raises(RuntimeError, match="accuracy is not set in the context"):
        simulator.AdvanceTo(1.5)


# -- input mode ------------------------------------------------------------------------


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_input_mode_routes_by_phase_command(T):
    sys = as_scalar_type(PhaseSupervisor(mode="input"), T)
    context = sys.CreateDefaultContext()
    for command, landing in ((0.0, False), (0.49, False), (0.5, True), (1.0, True)):
        fix_inputs(sys, context, dict(phase_command=command, **VALUES))
        out = {name: to_float(sys.GetOutputPort(name).Eval(context))[0] for name in OUTPUTS}
        assert out["phase"] == (1.0 if landing else 0.0)
        assert out["tau"] == VALUES["tau_landing" if landing else "tau_descent"]
        assert out["pressure_command"] == \
            VALUES["pressure_landing" if landing else "pressure_descent"]


def test_input_mode_symbolic_output_is_a_switch_on_the_phase_command():
    sys = PhaseSupervisor(mode="input").ToSymbolic()
    context = sys.CreateDefaultContext()
    p = Variable("p")
    sys.GetInputPort("phase_command").FixValue(context, np.array([Expression(p)]))
    for name, value in VALUES.items():
        sys.GetInputPort(name).FixValue(context, np.array([Expression(value)]))
    tau = sys.GetOutputPort("tau").Eval(context)[0]
    phase = sys.GetOutputPort("phase").Eval(context)[0]
    for command, expected in ((0.2, VALUES["tau_descent"]), (0.8, VALUES["tau_landing"])):
        env = {p: command}
        assert Evaluate(np.array([[tau]]), env)[0, 0] == expected
        assert Evaluate(np.array([[phase]]), env)[0, 0] == float(command >= 0.5)


def test_input_mode_autodiff_derivative_passes_only_the_routed_input():
    sys = PhaseSupervisor(mode="input").ToAutoDiffXd()
    context = sys.CreateDefaultContext()
    names = ["phase_command"] + ROUTED
    values = dict(phase_command=1.0, **VALUES)
    for i, name in enumerate(names):
        grad = np.zeros(len(names))
        grad[i] = 1.0
        sys.GetInputPort(name).FixValue(context, np.array([AutoDiffXd(values[name], grad)]))
    np.testing.assert_array_equal(sys.GetOutputPort("tau").Eval(context)[0].derivatives(),
                                  [0, 0, 1, 0, 0])
    np.testing.assert_array_equal(
        sys.GetOutputPort("pressure_command").Eval(context)[0].derivatives(), [0, 0, 0, 0, 1])


@pytest.mark.parametrize("command", [0.0, 1.0])
def test_a_diagram_with_the_phase_fixed_linearizes(command):
    """v -> integrator x; tau_descent = 2 x, tau_landing = x: C picks the routed gain.

    Both routed torques depend on the state: drake 1.51 ``Linearize`` crashes the process
    (SIGSEGV) when the chosen output is a constant (AutoDiffXd with no derivatives).
    """
    builder = DiagramBuilder()
    state = builder.AddSystem(Integrator(1))
    double = builder.AddSystem(Gain(2.0, 1))
    sup = builder.AddSystem(PhaseSupervisor(mode="input"))
    builder.Connect(state.get_output_port(), sup.GetInputPort("tau_landing"))
    builder.Connect(state.get_output_port(), double.get_input_port())
    builder.Connect(double.get_output_port(), sup.GetInputPort("tau_descent"))
    for name, value in dict(phase_command=command, pressure_descent=3.5,
                            pressure_landing=6.0).items():
        source = builder.AddSystem(ConstantVectorSource([value]))
        builder.Connect(source.get_output_port(), sup.GetInputPort(name))
    builder.ExportInput(state.get_input_port(), "v")
    builder.ExportOutput(sup.GetOutputPort("tau"), "tau")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, [0.0])
    linear = Linearize(diagram, context)
    np.testing.assert_array_equal(linear.A(), [[0.0]])
    np.testing.assert_array_equal(linear.B(), [[1.0]])
    np.testing.assert_array_equal(linear.C(), [[1.0 if command else 2.0]])
    np.testing.assert_array_equal(linear.D(), [[0.0]])


@pytest.mark.parametrize("output", OUTPUTS)
def test_input_mode_alone_linearizes_in_the_phase_command_with_constant_routed_inputs(output):
    """Every output carries phase_command's derivatives (0 * phase_command), so Linearize
    does not meet an AutoDiffXd output with empty derivatives (a crash in drake 1.51)."""
    sys = PhaseSupervisor(mode="input")
    context = sys.CreateDefaultContext()
    fix_inputs(sys, context, dict(phase_command=1.0, **VALUES))
    linear = Linearize(sys, context, input_port_index=sys.GetInputPort("phase_command").get_index(),
                       output_port_index=sys.GetOutputPort(output).get_index())
    np.testing.assert_array_equal(linear.D(), [[0.0]])
