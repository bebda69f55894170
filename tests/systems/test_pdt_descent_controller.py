"""PdTDescentController: paper eqs. (20) strict and (22) boundary layer (R-8)."""

import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from sgo_drake.params import (ActuatorLimits, DescentControllerParams, ObserverParams,
                              RigParams)
from sgo_drake.systems.descent_reference import DescentReference
from sgo_drake.systems.pdt_descent_controller import (PdTDescentController,
                                                      boundary_layer_gain, closed_loop_pole)
from sgo_drake.systems.pdt_observer import PdTDisturbanceObserver

RIG = RigParams()
RIG_W = RigParams(include_cable_weight=True, c_r=0.2)
CTL = DescentControllerParams()
CTL_STRICT = DescentControllerParams(law="strict")
LIMITS = ActuatorLimits()
INPUTS = ["omega", "omega_ref", "omega_ref_dot", "d_hat"]

# By hand from the defaults (docs/model.md section 10).
J_BY_HAND = (2.259e-3 + 1.095e-2) * 4**2 + (0.5 + 0.5 + 45.0) * 0.08 * 0.08  # 0.505744
C_P_BY_HAND = math.pi / (0.5 * 0.05 * math.sqrt(0.9 * 0.9))
K_BL_BY_HAND = C_P_BY_HAND * (0.9 * 0.4**0.75 * 0.1**-0.5 + 0.9 * 0.4**1.25 * 0.1**0.5) \
    + 20.0 / 0.1


def expected_feedback(ctl, w):
    a = ctl.alpha * ctl.lam ** (1 - ctl.delta / 2)
    b = ctl.beta * ctl.lam ** (1 + ctl.delta / 2)
    dl, eta, k, c_p = ctl.delta, ctl.eta_bl, ctl.k, ctl.c_p
    sgn = float(np.sign(w))
    if ctl.law == "strict" or abs(w) >= eta:
        return -c_p * (a * abs(w) ** (1 - dl) + b * abs(w) ** (1 + dl)) * sgn - k * sgn
    return -c_p * (a * eta ** -dl + b * eta ** dl) * w - k * w / eta


def expected_y_hat(rig, omega_ref, omega_ref_dot, d_hat):
    return rig.J * omega_ref_dot + rig.c_r * omega_ref + rig.M * rig.g * rig.r \
        + rig.drum_weight_torque - d_hat


def evaluate(ctl_system, context, omega, omega_ref=-5.0, omega_ref_dot=-20.4, d_hat=0.3):
    fix_inputs(ctl_system, context, dict(omega=omega, omega_ref=omega_ref,
                                         omega_ref_dot=omega_ref_dot, d_hat=d_hat))
    return {name: to_float(ctl_system.GetOutputPort(name).Eval(context))[0]
            for name in ("tau", "tau_unsaturated", "omega_error")}


# -- structure -------------------------------------------------------------------------


@pytest.mark.parametrize("ctl", [CTL, CTL_STRICT], ids=["boundary_layer", "strict"])
def test_ports_and_feedthrough(ctl):
    sys = PdTDescentController(RIG, ctl, LIMITS)
    assert port_names(sys) == (INPUTS, ["tau", "tau_unsaturated", "omega_error"])
    for i in range(sys.num_input_ports()):
        assert sys.get_input_port(i).size() == 1
    for i in range(sys.num_output_ports()):
        assert sys.get_output_port(i).size() == 1
    for name in INPUTS:
        assert feedthrough(sys, name, "tau")
        assert feedthrough(sys, name, "tau_unsaturated")
        assert feedthrough(sys, name, "omega_error") == (name in ("omega", "omega_ref"))
    assert sys.CreateDefaultContext().num_total_states() == 0


# -- the law ---------------------------------------------------------------------------


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("ctl", [CTL, CTL_STRICT], ids=["boundary_layer", "strict"])
@pytest.mark.parametrize("rig", [RIG, RIG_W], ids=["rig", "rig_with_weight"])
@pytest.mark.parametrize("saturate", [True, False])
def test_outputs_equal_the_closed_form_law(T, ctl, rig, saturate):
    sys = as_scalar_type(PdTDescentController(rig, ctl, LIMITS, saturate), T)
    context = sys.CreateDefaultContext()
    rng = np.random.default_rng(22)
    for scale in (0.03, 0.08, 0.3, 2.0):  # inside and outside the layer
        omega_ref = rng.uniform(-20, 0)
        w = rng.choice([-1, 1]) * scale * rng.uniform(0.5, 1.0)
        omega_ref_dot, d_hat = rng.uniform(-40, -10), rng.uniform(-3, 3)
        out = evaluate(sys, context, omega_ref + w, omega_ref, omega_ref_dot, d_hat)
        tau_u = expected_feedback(ctl, w) + expected_y_hat(rig, omega_ref, omega_ref_dot, d_hat)
        tau = min(max(tau_u, LIMITS.tau_min), LIMITS.tau_max) if saturate else tau_u
        assert out["omega_error"] == pytest.approx(w, rel=1e-9, abs=1e-12)
        assert out["tau_unsaturated"] == pytest.approx(tau_u, rel=1e-9, abs=1e-9)
        assert out["tau"] == pytest.approx(tau, rel=1e-9, abs=1e-9)


def test_boundary_layer_law_is_continuous_at_eta():
    sys = PdTDescentController(RIG, CTL, LIMITS, saturate=False)
    context = sys.CreateDefaultContext()
    eta = CTL.eta_bl
    omega_ref = -5.0
    for side in (1.0, -1.0):
        outside = evaluate(sys, context, omega_ref + side * eta * (1 + 1e-12), omega_ref)
        inside = evaluate(sys, context, omega_ref + side * eta * (1 - 1e-12), omega_ref)
        assert inside["tau"] == pytest.approx(outside["tau"], rel=1e-9)
        # the two one-sided formulas agree at |w| = eta exactly
        a = CTL.alpha * CTL.lam ** 0.75
        b = CTL.beta * CTL.lam ** 1.25
        outer = -CTL.c_p * (a * eta ** -0.5 + b * eta ** 0.5) * side * eta - CTL.k * side
        inner = -CTL.c_p * (a * eta ** -0.5 + b * eta ** 0.5) * side * eta - CTL.k * side * eta / eta
        assert outer == pytest.approx(inner, rel=1e-12)
        assert outer == pytest.approx(-K_BL_BY_HAND * side * eta, rel=1e-12)


@pytest.mark.parametrize("ctl", [CTL, CTL_STRICT], ids=["boundary_layer", "strict"])
def test_feedback_is_odd_in_the_speed_error(ctl):
    sys = PdTDescentController(RIG, ctl, LIMITS, saturate=False)
    context = sys.CreateDefaultContext()
    omega_ref = -4.0
    y_hat = expected_y_hat(RIG, omega_ref, -20.4, 0.3)
    for w in (1e-3, 0.05, 0.0999, 0.1, 0.7, 3.0):
        plus = evaluate(sys, context, omega_ref + w, omega_ref)["tau_unsaturated"] - y_hat
        minus = evaluate(sys, context, omega_ref - w, omega_ref)["tau_unsaturated"] - y_hat
        assert plus == pytest.approx(-minus, rel=1e-9, abs=1e-9)
        assert plus < 0  # opposes the error


def test_saturation_clips_exactly_at_the_limits():
    sys = PdTDescentController(RIG, CTL, LIMITS, saturate=True)
    context = sys.CreateDefaultContext()
    high = evaluate(sys, context, omega=-5.0, omega_ref=-5.0, d_hat=-500.0)
    assert high["tau_unsaturated"] > LIMITS.tau_max
    assert high["tau"] == LIMITS.tau_max
    low = evaluate(sys, context, omega=-5.0, omega_ref=-5.0, d_hat=100.0)
    assert low["tau_unsaturated"] < LIMITS.tau_min
    assert low["tau"] == LIMITS.tau_min
    mid = evaluate(sys, context, omega=-5.0, omega_ref=-5.0, d_hat=0.0)
    assert LIMITS.tau_min < mid["tau"] == mid["tau_unsaturated"] < LIMITS.tau_max
    free = PdTDescentController(RIG, CTL, LIMITS, saturate=False)
    free_context = free.CreateDefaultContext()
    unclipped = evaluate(free, free_context, omega=-5.0, omega_ref=-5.0, d_hat=-500.0)
    assert unclipped["tau"] == unclipped["tau_unsaturated"] == high["tau_unsaturated"]


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_strict_law_at_zero_error_is_the_feedforward(T):
    sys = as_scalar_type(PdTDescentController(RIG, CTL_STRICT, LIMITS), T)
    context = sys.CreateDefaultContext()
    out = evaluate(sys, context, omega=-5.0, omega_ref=-5.0, omega_ref_dot=-20.4, d_hat=0.3)
    y_hat = expected_y_hat(RIG, -5.0, -20.4, 0.3)
    assert np.isfinite(out["tau"]) and out["tau"] == pytest.approx(y_hat, rel=1e-12)
    assert out["tau_unsaturated"] == pytest.approx(y_hat, rel=1e-12)


def test_strict_law_autodiff_at_zero_error_has_finite_derivatives():
    sys = PdTDescentController(RIG, CTL_STRICT, LIMITS).ToAutoDiffXd()
    context = sys.CreateDefaultContext()
    sys.GetInputPort("omega").FixValue(context, np.array([AutoDiffXd(-5.0, np.array([1.0]))]))
    for name, value in (("omega_ref", -5.0), ("omega_ref_dot", -20.4), ("d_hat", 0.3)):
        sys.GetInputPort(name).FixValue(context, np.array([AutoDiffXd(value, np.array([0.0]))]))
    tau = sys.GetOutputPort("tau").Eval(context)[0]
    assert np.all(np.isfinite(tau.derivatives()))


def _autodiff_gradient(sys, context, values, output="tau"):
    """d output / d (omega, omega_ref, omega_ref_dot, d_hat) by AutoDiffXd."""
    for i, name in enumerate(INPUTS):
        grad = np.zeros(len(INPUTS))
        grad[i] = 1.0
        sys.GetInputPort(name).FixValue(context, np.array([AutoDiffXd(values[name], grad)]))
    return sys.GetOutputPort(output).Eval(context)[0].derivatives()


def test_autodiff_slope_inside_the_layer_is_minus_K_bl():
    sys = PdTDescentController(RIG, CTL, LIMITS).ToAutoDiffXd()
    context = sys.CreateDefaultContext()
    grad = _autodiff_gradient(sys, context, dict(omega=-5.03, omega_ref=-5.0,
                                                 omega_ref_dot=-20.4, d_hat=0.3))
    assert grad[0] == pytest.approx(-K_BL_BY_HAND, rel=1e-12)
    # d/d omega_ref = K_bl + c_r (error and feedforward), d/d omega_ref_dot = J, d/d d_hat = -1
    assert grad[1] == pytest.approx(K_BL_BY_HAND + RIG.c_r, rel=1e-12)
    assert grad[2] == pytest.approx(J_BY_HAND, rel=1e-12)
    assert grad[3] == pytest.approx(-1.0, rel=1e-12)


def test_autodiff_slope_is_zero_when_saturated():
    sys = PdTDescentController(RIG, CTL, LIMITS).ToAutoDiffXd()
    context = sys.CreateDefaultContext()
    grad = _autodiff_gradient(sys, context, dict(omega=-5.0, omega_ref=-5.0,
                                                 omega_ref_dot=-20.4, d_hat=-500.0))
    assert np.all(grad == 0.0)


def test_boundary_layer_gain_and_closed_loop_pole_match_hand_values():
    assert RIG.J == pytest.approx(J_BY_HAND, rel=1e-12)
    assert boundary_layer_gain(RIG, CTL) == pytest.approx(K_BL_BY_HAND, rel=1e-12)
    assert K_BL_BY_HAND == pytest.approx(412.51, abs=0.01)
    pole = closed_loop_pole(RIG, CTL)
    assert pole == pytest.approx(-(K_BL_BY_HAND + 0.05) / J_BY_HAND, rel=1e-12)
    assert pole == pytest.approx(-815.76, abs=0.01)  # docs/model.md section 3.3: 815.8 1/s


def test_scalar_conversion_keeps_configuration():
    sys = PdTDescentController(RIG_W, CTL_STRICT, LIMITS, saturate=False)
    for T in SCALAR_TYPES[1:]:
        other = as_scalar_type(sys, T)
        assert (other.rig, other.controller, other.limits, other.saturate) == \
            (RIG_W, CTL_STRICT, LIMITS, False)


# -- closed loop on the reduced plant (eq. 7) ------------------------------------------


class _ReducedPlant(LeafSystem):
    """J omega_dot = tau + d - c_r omega - M g r with d = sin(10 pi t) (test-only plant)."""

    def __init__(self, rig):
        super().__init__()
        self.rig = rig
        self.tau_port = self.DeclareVectorInputPort("tau", 1)
        self.DeclareContinuousState(1)
        self.DeclareVectorOutputPort("omega", 1, self._calc_omega, {self.xc_ticket()})
        self.DeclareVectorOutputPort("omega_dot", 1, self._calc_omega_dot,
                                     {self.xc_ticket(), self.time_ticket(),
                                      self.all_input_ports_ticket()})

    def omega_dot(self, context):
        rig = self.rig
        omega = context.get_continuous_state_vector()[0]
        d = math.sin(10 * math.pi * context.get_time())
        return (self.tau_port.Eval(context)[0] + d - rig.c_r * omega
                - rig.M * rig.g * rig.r) / rig.J

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetAtIndex(0, self.omega_dot(context))

    def _calc_omega(self, context, output):
        output.SetAtIndex(0, context.get_continuous_state_vector()[0])

    def _calc_omega_dot(self, context, output):
        output.SetAtIndex(0, self.omega_dot(context))


def test_closed_loop_observer_estimates_d1_and_controller_tracks_within_eta():
    obs_params = ObserverParams()
    rig = RIG
    a_r = rig.g / 6
    builder = DiagramBuilder()
    plant = builder.AddSystem(_ReducedPlant(rig))
    ref = builder.AddSystem(DescentReference(rig, a_r))
    obs = builder.AddSystem(PdTDisturbanceObserver(rig, obs_params, "descent"))
    ctl = builder.AddSystem(PdTDescentController(rig, CTL, LIMITS))
    builder.Connect(plant.GetOutputPort("omega"), ctl.GetInputPort("omega"))
    builder.Connect(plant.GetOutputPort("omega"), obs.GetInputPort("omega"))
    builder.Connect(plant.GetOutputPort("omega_dot"), obs.GetInputPort("omega_dot"))
    builder.Connect(ref.GetOutputPort("omega_ref"), ctl.GetInputPort("omega_ref"))
    builder.Connect(ref.GetOutputPort("omega_ref_dot"), ctl.GetInputPort("omega_ref_dot"))
    builder.Connect(obs.GetOutputPort("d_hat"), ctl.GetInputPort("d_hat"))
    builder.Connect(ctl.GetOutputPort("tau"), plant.get_input_port(0))
    builder.Connect(ctl.GetOutputPort("tau"), obs.GetInputPort("tau_applied"))
    d_hat_log = LogVectorOutput(obs.GetOutputPort("d_hat"), builder)
    error_log = LogVectorOutput(ctl.GetOutputPort("omega_error"), builder)
    tau_log = LogVectorOutput(ctl.GetOutputPort("tau_unsaturated"), builder)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-6,
                                         max_step_size=1e-3), simulator)
    context = simulator.get_mutable_context()
    # start off the reference (5 eta too fast) and with a 2 N m estimation error
    plant.GetMyMutableContextFromRoot(context).SetContinuousState([-5 * CTL.eta_bl])
    obs.set_initial_estimate(obs.GetMyMutableContextFromRoot(context), 2.0)
    simulator.Initialize()
    simulator.AdvanceTo(0.2)

    d_hat_data = d_hat_log.FindLog(context)
    times = d_hat_data.sample_times()
    d_error = d_hat_data.data()[0] - np.sin(10 * np.pi * times)
    after_T_o = times >= obs_params.T_o
    assert np.count_nonzero(after_T_o) > 50
    assert abs(d_error[0]) == pytest.approx(2.0)
    assert np.max(np.abs(d_error[after_T_o])) <= 0.04

    error_data = error_log.FindLog(context)
    assert abs(error_data.data()[0][0]) == pytest.approx(5 * CTL.eta_bl)
    after_T_p = error_data.sample_times() >= CTL.T_p
    assert np.max(np.abs(error_data.data()[0][after_T_p])) < CTL.eta_bl

    tau_u = tau_log.FindLog(context).data()[0]
    assert LIMITS.tau_min < tau_u.min() and tau_u.max() < LIMITS.tau_max  # never saturated
    # the drum follows the descending reference (R-2: omega < 0 in descent)
    omega_final = plant.GetMyContextFromRoot(context).get_continuous_state_vector()[0]
    assert omega_final == pytest.approx(-a_r * 0.2 / rig.R, abs=CTL.eta_bl)
