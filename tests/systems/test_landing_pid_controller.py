"""LandingPidController: the FF-PID baseline after touchdown (force PID, slack PD + r F_p)."""

import dataclasses
import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float

from sgo_drake.params import LandingFfPidParams
from sgo_drake.params import (ActuatorLimits, DescentControllerParams, LandingControllerParams,
                              RigParams, SgoParams, operating_point)
from sgo_drake.systems.landing_pid_controller import LandingPidController, landing_pid_gains
from sgo_drake.systems.pdt_descent_controller import closed_loop_pole

RIG = RigParams()
RIG_W = RigParams(include_cable_weight=True)
LANDING = LandingControllerParams()
DESCENT = DescentControllerParams()
LIMITS = ActuatorLimits()
OP = {t: operating_point(SgoParams(), a) for t, a in (("moon", 9.8 / 6), ("mars", 0.38 * 9.8))}
INPUTS = ["x1", "x1_dot", "x2", "x2_dot", "cable_force", "pressure_applied"]
OUTPUTS = ["tau", "pressure_command", "pressure_unsaturated", "force_error"]
J_L = (2.259e-3 + 1.095e-2) * 16 + 1.0 * 0.08 * 0.08  # 0.217744 kg m^2
MANUAL = LandingFfPidParams(rule="manual", force_kp=2e-3, force_ki=3.0, force_kd=1e-5,
                            motor_kp=5000.0, motor_kd=250.0, filter_time_constant=2e-3,
                            tracking_time_ratio=2.0)


def controller(pid=LandingFfPidParams(), target="moon", rig=RIG, limits=LIMITS):
    return LandingPidController(rig, LANDING, DESCENT, pid, limits, OP[target])


def test_matched_bandwidth_gains_by_hand():
    g = landing_pid_gains(RIG, LANDING, DESCENT, LandingFfPidParams(), OP["moon"])
    assert g.motor_kp == pytest.approx(J_L * 2500 / 0.08, rel=1e-12)  # 6804.5 N m/m
    assert g.motor_kd == pytest.approx(J_L * 110 / 0.08, rel=1e-12)  # 299.4 N m s/m
    p_bl = -closed_loop_pole(RIG, DESCENT)
    assert p_bl == pytest.approx(815.8, abs=0.1)
    assert g.force_ki == pytest.approx(p_bl / OP["moon"].K_c, rel=1e-12)  # about 4.18
    assert OP["moon"].K_c == pytest.approx(195.1, abs=0.1)
    assert g.force_kp == 0.0 and g.force_kd == 0.0
    scaled = landing_pid_gains(RIG, LANDING, DESCENT, LandingFfPidParams(bandwidth_scale=0.5),
                               OP["mars"])
    assert scaled.force_ki == pytest.approx(0.5 * p_bl / OP["mars"].K_c, rel=1e-12)
    m = landing_pid_gains(RIG, LANDING, DESCENT, MANUAL, None)
    assert (m.force_kp, m.force_ki, m.force_kd, m.motor_kp, m.motor_kd) == (
        2e-3, 3.0, 1e-5, 5000.0, 250.0)
    with pytest.raises(ValueError, match="operating_point"):
        landing_pid_gains(RIG, LANDING, DESCENT, LandingFfPidParams(), None)


def test_params_are_validated():
    with pytest.raises(ValueError, match="LandingFfPidParams.rule"):
        LandingFfPidParams(rule="ziegler")
    with pytest.raises(ValueError, match="LandingFfPidParams.force_ki"):
        LandingFfPidParams(force_ki=-1.0)
    with pytest.raises(ValueError, match="LandingFfPidParams.filter_time_constant"):
        LandingFfPidParams(filter_time_constant=0.0)


@pytest.mark.parametrize("pid, n_states", [(LandingFfPidParams(), 1), (MANUAL, 3),
                                           (dataclasses.replace(MANUAL, force_kd=0.0), 2)],
                         ids=["rule", "manual_pid", "manual_pi"])
def test_ports_feedthrough_and_states(pid, n_states):
    sys = controller(pid)
    assert port_names(sys) == (INPUTS, OUTPUTS)
    for name in ("x1", "x1_dot", "x2", "x2_dot", "cable_force"):
        assert feedthrough(sys, name, "tau")
    assert not feedthrough(sys, "pressure_applied", "tau")
    for name in INPUTS:  # the pressure comes from the state only
        assert not feedthrough(sys, name, "pressure_command")
        assert not feedthrough(sys, name, "pressure_unsaturated")
    assert feedthrough(sys, "cable_force", "force_error")
    assert not feedthrough(sys, "x1", "force_error")
    assert sys.CreateDefaultContext().num_continuous_states() == n_states


def _expected(pid_gains, op, rig, limits, pid, x, state):
    x1, x1_dot, x2, x2_dot, f_p, u_a = x
    g = pid_gains
    tau = rig.r * f_p + rig.drum_weight_torque - g.motor_kp * (x1 - x2) - g.motor_kd * (
        x1_dot - x2_dot)
    e = f_p - op.F_s
    q = state[0]
    e_f = state[1] if len(state) > 1 else 0.0
    z = state[2] if len(state) > 2 else 0.0
    T_f = pid.filter_time_constant
    u_lin = op.u0 - g.force_kp * e_f - g.force_ki * q - g.force_kd * (e_f - z) / T_f
    u = min(max(u_lin, limits.u_min), limits.u_max)
    T_t = pid.tracking_time_ratio / (op.K_c * g.force_ki)
    derivs = [e + (u_lin - u_a) / (g.force_ki * T_t)]
    if len(state) > 1:
        derivs.append((e - e_f) / T_f)
    if len(state) > 2:
        derivs.append((e_f - z) / T_f)
    return tau, u, u_lin, e, np.array(derivs)


@pytest.mark.parametrize("T", SCALAR_TYPES, ids=lambda T: T.__name__)
@pytest.mark.parametrize("pid", [LandingFfPidParams(), MANUAL], ids=["rule", "manual"])
@pytest.mark.parametrize("rig, target", [(RIG, "moon"), (RIG_W, "mars")],
                         ids=["moon", "mars_with_weight"])
def test_outputs_and_derivatives_equal_the_closed_form_law(T, pid, rig, target):
    base = controller(pid, target, rig)
    sys = as_scalar_type(base, T)
    op = OP[target]
    rng = np.random.default_rng(46)
    for _ in range(4):
        x = [rng.normal(0, 0.01), rng.normal(-1, 0.5), rng.normal(0, 0.01),
             rng.normal(-1, 0.5), op.F_s + rng.normal(0, 30), rng.uniform(0, 6)]
        n = base.num_states
        state = rng.normal(0, [0.3, 20.0, 20.0][:n])
        context = sys.CreateDefaultContext()
        fix_inputs(sys, context, dict(zip(INPUTS, x)))
        context.SetContinuousState(state)
        tau, u, u_lin, e, derivs = _expected(base.gains, op, rig, LIMITS, pid, x, state)
        out = {name: to_float(sys.GetOutputPort(name).Eval(context))[0] for name in OUTPUTS}
        assert out["tau"] == pytest.approx(tau, rel=1e-12)
        assert out["pressure_command"] == pytest.approx(u, rel=1e-12, abs=1e-12)
        assert out["pressure_unsaturated"] == pytest.approx(u_lin, rel=1e-12)
        assert out["force_error"] == pytest.approx(e, rel=1e-12, abs=1e-12)
        got = to_float(sys.EvalTimeDerivatives(context).CopyToVector())
        assert got == pytest.approx(derivs, rel=1e-10, abs=1e-9)


def test_pressure_is_clipped_and_the_integrator_bleeds_towards_the_applied_pressure():
    sys = controller(limits=ActuatorLimits(u_max=4.0))
    op = OP["moon"]
    context = sys.CreateDefaultContext()
    q = -0.2  # u_lin = u0 + K_i 0.2 = 4.41 bar > u_max
    context.SetContinuousState([q])
    fix_inputs(sys, context, dict(x1=0, x1_dot=0, x2=0, x2_dot=0, cable_force=op.F_s,
                                  pressure_applied=4.0))
    assert sys.GetOutputPort("pressure_command").Eval(context)[0] == 4.0
    u_lin = sys.GetOutputPort("pressure_unsaturated").Eval(context)[0]
    assert u_lin > 4.0
    # zero force error: the integrator moves u_lin down towards 4 bar at rate 1/T_t
    q_dot = sys.EvalTimeDerivatives(context).CopyToVector()[0]
    rate = -sys.gains.force_ki * q_dot
    assert rate == pytest.approx(-(u_lin - 4.0) / sys.tracking_time, rel=1e-12)
    assert sys.tracking_time == pytest.approx(1.0 / 815.8, rel=1e-3)  # the loop's own


def test_at_the_operating_point_the_commands_hold_the_rest():
    """F_p = F_s, PAM at x_p0, at rest, integrator at 0: u = u0 and tau = r F_s + tau_w."""
    for rig in (RIG, RIG_W):
        sys = controller(rig=rig)
        context = sys.CreateDefaultContext()
        op = OP["moon"]
        fix_inputs(sys, context, dict(x1=-0.0049, x1_dot=0, x2=-0.0049, x2_dot=0,
                                      cable_force=op.F_s, pressure_applied=op.u0))
        assert sys.GetOutputPort("pressure_command").Eval(context)[0] == pytest.approx(op.u0)
        assert sys.GetOutputPort("tau").Eval(context)[0] == pytest.approx(
            rig.r * op.F_s + rig.drum_weight_torque, rel=1e-12)
        assert sys.EvalTimeDerivatives(context).CopyToVector() == pytest.approx([0.0])


def test_force_loop_root_is_the_placed_pole():
    """Static force map F_p = A + K_c u: e_dot = K_c u_dot = -K_c K_i e (no saturation)."""
    sys = controller()
    op = OP["moon"]
    context = sys.CreateDefaultContext()
    context.SetContinuousState([0.0])
    e = 2.0
    fix_inputs(sys, context, dict(x1=0, x1_dot=0, x2=0, x2_dot=0, cable_force=op.F_s + e,
                                  pressure_applied=op.u0))
    q_dot = sys.EvalTimeDerivatives(context).CopyToVector()[0]
    e_dot = op.K_c * (-sys.gains.force_ki * q_dot)
    assert e_dot / e == pytest.approx(closed_loop_pole(RIG, DESCENT), rel=1e-12)


def test_bad_arguments_raise_and_scalar_conversion_keeps_configuration():
    with pytest.raises(ValueError, match="operating_point"):
        LandingPidController(RIG, LANDING, DESCENT, LandingFfPidParams(), LIMITS, None)
    with pytest.raises(ValueError, match="pid"):
        LandingPidController(RIG, LANDING, DESCENT, "pid", LIMITS, OP["moon"])
    bad = dataclasses.replace(OP["moon"], K_c=0.0)
    with pytest.raises(ValueError, match="K_c"):
        LandingPidController(RIG, LANDING, DESCENT, LandingFfPidParams(), LIMITS, bad)
    sys = controller(MANUAL, "mars", RIG_W)
    for T in SCALAR_TYPES[1:]:
        converted = sys.ToScalarType[T]()
        assert converted.pid == MANUAL and converted.rig == RIG_W
        assert converted.operating_point == OP["mars"]
        assert converted.num_states == 3
    assert math.isfinite(sys.tracking_time)
