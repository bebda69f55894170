"""FilteredDerivative: z_dot = (y - z)/T, derivative = (y - z)/T."""

import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from sgo_drake.systems.sensors import FilteredDerivative


def test_ports_and_feedthrough():
    fd = FilteredDerivative(0.01)
    assert port_names(fd) == (["signal"], ["derivative"])
    assert fd.get_input_port(0).size() == 1
    assert fd.get_output_port(0).size() == 1
    assert feedthrough(fd, "signal", "derivative")
    assert fd.CreateDefaultContext().num_continuous_states() == 1


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_derivative_and_state_rate_are_the_first_order_filter(T):
    time_constant = 0.02
    fd = as_scalar_type(FilteredDerivative(time_constant), T)
    context = fd.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(5):
        z, y = rng.uniform(-5, 5, size=2)
        context.SetContinuousState([z])
        fix_inputs(fd, context, {"signal": y})
        expected = (y - z) / time_constant
        assert to_float(fd.GetOutputPort("derivative").Eval(context))[0] == \
            pytest.approx(expected, rel=1e-13)
        assert to_float(fd.EvalTimeDerivatives(context).CopyToVector())[0] == \
            pytest.approx(expected, rel=1e-13)


def test_set_initial_signal_gives_zero_initial_derivative():
    fd = FilteredDerivative(1e-3)
    context = fd.CreateDefaultContext()
    fix_inputs(fd, context, {"signal": 2.5})
    fd.set_initial_signal(context, 2.5)
    assert fd.GetOutputPort("derivative").Eval(context)[0] == 0.0


def test_scalar_conversion_keeps_time_constant():
    fd = FilteredDerivative(0.004)
    for T in SCALAR_TYPES[1:]:
        assert as_scalar_type(fd, T).time_constant == 0.004


@pytest.mark.parametrize("time_constant", [0.0, -1e-3, math.inf, math.nan])
def test_nonpositive_time_constant_is_rejected_by_name(time_constant):
    with pytest.raises(ValueError, match="time_constant"):
        FilteredDerivative(time_constant)


def test_derivative_of_a_sine_matches_the_filter_frequency_response():
    w, time_constant = 10.0, 2e-3
    builder = DiagramBuilder()
    sine = builder.AddSystem(Sine(1.0, w, 0.0, 1))
    fd = builder.AddSystem(FilteredDerivative(time_constant))
    builder.Connect(sine.get_output_port(0), fd.get_input_port(0))
    log = LogVectorOutput(fd.get_output_port(0), builder, publish_period=1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    data = log.FindLog(simulator.get_context())
    t, d = data.sample_times(), data.data()[0]
    # Steady state of s / (T s + 1) on sin(w t): w / sqrt(1 + (wT)^2) cos(w t - atan(wT)).
    gain = w / math.sqrt(1 + (w * time_constant) ** 2)
    expected = gain * np.cos(w * t - math.atan(w * time_constant))
    late = t > 10 * time_constant
    assert np.max(np.abs(d[late] - expected[late])) < 1e-3 * w
    # and it is close to the true derivative w cos(w t), lagging by about T
    assert np.max(np.abs(d[late] - w * np.cos(w * t[late]))) < 1.5 * w * w * time_constant
