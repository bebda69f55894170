"""FeedforwardPidController and ffpid_gains: the paper's FF-PID baseline (Section 4, [46])."""

import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize

from sgo_drake.params import FfPidParams
from sgo_drake.params import ActuatorLimits, DescentControllerParams, ObserverParams, RigParams
from sgo_drake.systems.ff_pid_controller import FeedforwardPidController, ffpid_gains
from sgo_drake.systems.motor_drum import MotorDrum

RIG = RigParams()
RIG_W = RigParams(include_cable_weight=True, c_r=0.2)
CTL = DescentControllerParams()
OBS = ObserverParams()
LIMITS = ActuatorLimits()
INPUTS = ["omega", "omega_ref", "omega_ref_dot", "tau_applied"]
OUTPUTS = ["tau", "tau_unsaturated", "tau_feedforward", "omega_error"]
PID = FfPidParams(rule="manual", kp=300.0, ki=2.0e4, kd=0.05, derivative_time_constant=2e-3,
                  tracking_time_ratio=0.5)
PI_NO_AW = FfPidParams(anti_windup="none")

# By hand from the defaults (docs/model.md section 10).
J_BY_HAND = (2.259e-3 + 1.095e-2) * 4**2 + (0.5 + 0.5 + 45.0) * 0.08 * 0.08  # 0.505744
C_P_BY_HAND = math.pi / (0.5 * 0.05 * math.sqrt(0.9 * 0.9))
K_BL_BY_HAND = C_P_BY_HAND * (0.9 * 0.4**0.75 * 0.1**-0.5 + 0.9 * 0.4**1.25 * 0.1**0.5) \
    + 20.0 / 0.1  # 412.51 N m s/rad
P_BL_BY_HAND = (K_BL_BY_HAND + 0.05) / J_BY_HAND  # 815.76 1/s
P_O_BY_HAND = math.pi / (2 * 0.5 * 0.02) * (1 / 0.4 + 0.4) / 0.4  # 1138.8 1/s


# -- the gain rule ---------------------------------------------------------------------


def test_double_pole_rule_places_both_roots_at_the_pdtrc_boundary_layer_pole():
    kp, ki, kd = ffpid_gains(RIG, CTL, FfPidParams(), OBS)
    assert P_BL_BY_HAND == pytest.approx(815.76, abs=0.01)
    assert kp == pytest.approx(2 * J_BY_HAND * P_BL_BY_HAND - 0.05, rel=1e-12)
    assert ki == pytest.approx(J_BY_HAND * P_BL_BY_HAND**2, rel=1e-12)
    assert kd == 0.0
    assert kp == pytest.approx(825.07, abs=0.01)
    assert ki == pytest.approx(3.3656e5, rel=1e-4)
    # J s^2 + (c_r + K_p) s + K_i has the double root -p_bl
    roots = np.roots([J_BY_HAND, 0.05 + kp, ki])
    assert np.allclose(roots, -P_BL_BY_HAND, rtol=1e-6)


def test_pdtrc_poles_rule_reproduces_the_linear_pdtrc_pdtdo_loop():
    kp, ki, kd = ffpid_gains(RIG, CTL, FfPidParams(rule="pdtrc_poles"), OBS)
    assert P_O_BY_HAND == pytest.approx(1138.8, abs=0.1)
    assert kp == pytest.approx(J_BY_HAND * (P_BL_BY_HAND + P_O_BY_HAND) - 0.05, rel=1e-12)
    assert ki == pytest.approx(J_BY_HAND * P_BL_BY_HAND * P_O_BY_HAND, rel=1e-12)
    assert kd == 0.0
    assert sorted(np.roots([J_BY_HAND, 0.05 + kp, ki]).real) == \
        pytest.approx([-P_O_BY_HAND, -P_BL_BY_HAND], rel=1e-9)


def test_bandwidth_scale_and_manual_rule():
    kp, ki, _ = ffpid_gains(RIG, CTL, FfPidParams(bandwidth_scale=0.5), OBS)
    p = 0.5 * P_BL_BY_HAND
    assert (kp, ki) == pytest.approx((2 * J_BY_HAND * p - 0.05, J_BY_HAND * p * p), rel=1e-12)
    assert ffpid_gains(RIG, CTL, PID, OBS) == (300.0, 2.0e4, 0.05)
    with pytest.raises(ValueError, match="K_p < 0"):
        ffpid_gains(RIG, CTL, FfPidParams(bandwidth_scale=1e-6), OBS)


def test_params_are_validated():
    with pytest.raises(ValueError, match="FfPidParams.rule"):
        FfPidParams(rule="ziegler")
    with pytest.raises(ValueError, match="FfPidParams.kp"):
        FfPidParams(kp=-1.0)
    with pytest.raises(ValueError, match="FfPidParams.derivative_time_constant"):
        FfPidParams(derivative_time_constant=0.0)


# -- structure -------------------------------------------------------------------------


@pytest.mark.parametrize("ffpid, n_states", [(FfPidParams(), 1), (PID, 2)], ids=["PI", "PID"])
def test_ports_feedthrough_and_states(ffpid, n_states):
    sys = FeedforwardPidController(RIG, CTL, ffpid, OBS, LIMITS)
    assert port_names(sys) == (INPUTS, OUTPUTS)
    assert all(sys.get_input_port(i).size() == 1 for i in range(sys.num_input_ports()))
    assert all(sys.get_output_port(i).size() == 1 for i in range(sys.num_output_ports()))
    for out in ("tau", "tau_unsaturated"):
        for name in ("omega", "omega_ref", "omega_ref_dot"):
            assert feedthrough(sys, name, out)
        # the anti-windup input only drives the integrator: no algebraic loop with the
        # builder's Saturation
        assert not feedthrough(sys, "tau_applied", out)
    for name in INPUTS:
        assert feedthrough(sys, name, "tau_feedforward") == (name in ("omega_ref",
                                                                      "omega_ref_dot"))
        assert feedthrough(sys, name, "omega_error") == (name in ("omega", "omega_ref"))
    context = sys.CreateDefaultContext()
    assert context.num_continuous_states() == n_states
    assert context.num_discrete_state_groups() == 0
    assert "omega_dot" not in INPUTS  # the D term never reads the plant's acceleration


# -- the law ---------------------------------------------------------------------------


def expected(rig, kp, ki, kd, T_f, T_t, back_calc, omega, omega_ref, omega_ref_dot, tau_a,
             q, z):
    w = omega - omega_ref
    tau_ff = rig.J * omega_ref_dot + rig.c_r * omega_ref + rig.M * rig.g * rig.r \
        + rig.drum_weight_torque
    w_f_dot = (w - z) / T_f if kd > 0 else 0.0
    tau_u = tau_ff - (kp * w + ki * q + kd * w_f_dot)
    # back-calculation on the integral torque I = -K_i q: I_dot = -K_i w + (tau_a - tau_u) / T_t
    q_dot = w - ((tau_a - tau_u) / (ki * T_t) if back_calc else 0.0)
    return dict(w=w, tau_ff=tau_ff, tau_u=tau_u, q_dot=q_dot, z_dot=w_f_dot)


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("ffpid", [FfPidParams(), PID, PI_NO_AW], ids=["PI", "PID", "PI_no_aw"])
@pytest.mark.parametrize("rig", [RIG, RIG_W], ids=["rig", "rig_with_weight"])
@pytest.mark.parametrize("saturate", [True, False])
def test_outputs_and_derivatives_equal_the_closed_form_law(T, ffpid, rig, saturate):
    base = FeedforwardPidController(rig, CTL, ffpid, OBS, LIMITS, saturate)
    kp, ki, kd = ffpid_gains(rig, CTL, ffpid, OBS)
    T_t = ffpid.tracking_time_ratio * kp / ki
    back_calc = ffpid.anti_windup == "back_calculation"
    sys = as_scalar_type(base, T)
    context = sys.CreateDefaultContext()
    rng = np.random.default_rng(46)
    for _ in range(6):
        omega_ref = rng.uniform(-20, 0)
        omega = omega_ref + rng.normal(0.0, 0.05)
        omega_ref_dot, tau_a = rng.uniform(-50, -10), rng.uniform(0, 60)
        q = rng.normal(0.0, 2e-4)
        z = rng.normal(0.0, 0.05)
        fix_inputs(sys, context, dict(omega=omega, omega_ref=omega_ref,
                                      omega_ref_dot=omega_ref_dot, tau_applied=tau_a))
        context.SetContinuousState([q, z] if kd > 0 else [q])
        e = expected(rig, kp, ki, kd, ffpid.derivative_time_constant, T_t, back_calc, omega,
                     omega_ref, omega_ref_dot, tau_a, q, z)
        out = {name: to_float(sys.GetOutputPort(name).Eval(context))[0] for name in OUTPUTS}
        tau = min(max(e["tau_u"], LIMITS.tau_min), LIMITS.tau_max) if saturate else e["tau_u"]
        assert out["omega_error"] == pytest.approx(e["w"], rel=1e-12, abs=1e-14)
        assert out["tau_feedforward"] == pytest.approx(e["tau_ff"], rel=1e-12)
        assert out["tau_unsaturated"] == pytest.approx(e["tau_u"], rel=1e-10, abs=1e-9)
        assert out["tau"] == pytest.approx(tau, rel=1e-10, abs=1e-9)
        xdot = to_float(sys.EvalTimeDerivatives(context).CopyToVector())
        assert xdot[0] == pytest.approx(e["q_dot"], rel=1e-10, abs=1e-12)
        if kd > 0:
            assert xdot[1] == pytest.approx(e["z_dot"], rel=1e-10, abs=1e-12)


def test_back_calculation_bleeds_the_integrator_towards_the_applied_torque():
    sys = FeedforwardPidController(RIG, CTL, FfPidParams(), OBS, LIMITS, saturate=False)
    context = sys.CreateDefaultContext()
    fix_inputs(sys, context, dict(omega=-1.0, omega_ref=-1.0, omega_ref_dot=-20.0,
                                  tau_applied=0.0))
    tau_u = sys.GetOutputPort("tau_unsaturated").Eval(context)[0]
    assert tau_u > 0.0
    # w = 0: only the bleed moves q; it raises q, so K_i q lowers tau towards tau_applied
    q_dot = sys.EvalTimeDerivatives(context).CopyToVector()[0]
    assert q_dot > 0.0
    sys.GetInputPort("tau_applied").FixValue(context, [tau_u])
    assert sys.EvalTimeDerivatives(context).CopyToVector()[0] == pytest.approx(0.0, abs=1e-15)


def test_scalar_conversion_keeps_configuration():
    sys = FeedforwardPidController(RIG_W, CTL, PID, OBS, LIMITS, saturate=False)
    for T in SCALAR_TYPES[1:]:
        other = as_scalar_type(sys, T)
        assert (other.rig, other.descent, other.ffpid, other.observer, other.limits,
                other.saturate) == (RIG_W, CTL, PID, OBS, LIMITS, False)
        assert (other.kp, other.ki, other.kd) == (sys.kp, sys.ki, sys.kd)


# -- the closed loop on the reduced plant (eq. 7), linearised by Drake -----------------


@pytest.mark.parametrize("rule", ["double_pole", "pdtrc_poles"])
def test_linearised_closed_loop_has_the_placed_poles(rule):
    """Drake's Linearize (AutoDiffXd of both systems) of MotorDrum + FF-PID at a steady
    descent speed: eigenvalues 0 (x1) and the two placed roots."""
    omega0 = -4.0
    builder = DiagramBuilder()
    drum = builder.AddSystem(MotorDrum(RIG, "reduced"))
    ctl = builder.AddSystem(FeedforwardPidController(RIG, CTL, FfPidParams(rule=rule), OBS,
                                                     LIMITS, saturate=False))
    for port, value in ((ctl.GetInputPort("omega_ref"), omega0),
                        (ctl.GetInputPort("omega_ref_dot"), 0.0),
                        (drum.GetInputPort("drum_disturbance"), 0.0),
                        (drum.GetInputPort("load_disturbance"), 0.0)):
        builder.Connect(builder.AddSystem(ConstantVectorSource([value])).get_output_port(),
                        port)
    builder.Connect(drum.GetOutputPort("omega"), ctl.GetInputPort("omega"))
    builder.Connect(ctl.GetOutputPort("tau"), drum.GetInputPort("tau"))
    builder.Connect(ctl.GetOutputPort("tau"), ctl.GetInputPort("tau_applied"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    drum.GetMyMutableContextFromRoot(context).SetContinuousState([1.0, omega0])
    assert np.allclose(diagram.EvalTimeDerivatives(context).CopyToVector(),
                       [RIG.R * omega0, 0.0, 0.0], atol=1e-12)  # an equilibrium (x1 aside)
    lin = Linearize(diagram, context, equilibrium_check_tolerance=1.0)
    eig = np.sort_complex(np.linalg.eigvals(lin.A()))
    if rule == "double_pole":
        expected_eig = [-P_BL_BY_HAND, -P_BL_BY_HAND, 0.0]
        tol = 1e-5 * P_BL_BY_HAND  # a double root: the computed pair splits by sqrt(eps)
    else:
        expected_eig = [-P_O_BY_HAND, -P_BL_BY_HAND, 0.0]
        tol = 1e-8 * P_O_BY_HAND
    assert np.allclose(eig, expected_eig, atol=tol)
