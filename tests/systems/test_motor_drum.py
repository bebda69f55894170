"""MotorDrum: paper eqs. (8) (full) and (7) (reduced)."""

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff

from sgo_drake.params import RigParams
from sgo_drake.systems.motor_drum import MotorDrum

RIG = RigParams()


def test_full_ports_and_feedthrough():
    drum = MotorDrum(RIG, "full")
    inputs, outputs = port_names(drum)
    assert inputs == ["tau", "cable_force", "drum_disturbance"]
    assert outputs == ["state", "x1", "x1_dot", "omega", "omega_dot"]
    assert drum.get_output_port(0).size() == 2
    for name in inputs:
        assert feedthrough(drum, name, "omega_dot")
        for out in ("state", "x1", "x1_dot", "omega"):
            assert not feedthrough(drum, name, out)


def test_reduced_ports_and_feedthrough():
    drum = MotorDrum(RIG, "reduced")
    inputs, outputs = port_names(drum)
    assert inputs == ["tau", "drum_disturbance", "load_disturbance"]
    assert outputs == ["state", "x1", "x1_dot", "omega", "omega_dot", "cable_force"]
    assert feedthrough(drum, "tau", "cable_force")
    assert not feedthrough(drum, "tau", "omega")


def test_bad_variant_raises():
    with pytest.raises(ValueError, match="variant"):
        MotorDrum(RIG, "rigid")


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_full_derivatives_equal_eq8(T):
    rng = np.random.default_rng(1)
    drum = as_scalar_type(MotorDrum(RIG, "full"), T)
    for _ in range(5):
        x1, omega = rng.uniform(-1, 1), rng.uniform(-30, 30)
        tau, F_p, d = rng.uniform(0, 100), rng.uniform(0, 800), rng.uniform(-2, 2)
        ctx = drum.CreateDefaultContext()
        ctx.SetContinuousState(np.array([x1, omega]))
        fix_inputs(drum, ctx, {"tau": tau, "cable_force": F_p, "drum_disturbance": d})
        xdot = to_float(drum.EvalTimeDerivatives(ctx).CopyToVector())
        omega_dot = (tau - RIG.r * F_p - RIG.c_r * omega + d) / RIG.J_L
        np.testing.assert_allclose(xdot, [RIG.R * omega, omega_dot], rtol=1e-12)
        out = to_float(drum.GetOutputPort("omega_dot").Eval(ctx))
        np.testing.assert_allclose(out, [omega_dot], rtol=1e-12)
        np.testing.assert_allclose(to_float(drum.GetOutputPort("x1_dot").Eval(ctx)),
                                   [RIG.R * omega], rtol=1e-12)


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_reduced_derivatives_equal_eq7(T):
    rng = np.random.default_rng(2)
    drum = as_scalar_type(MotorDrum(RIG, "reduced"), T)
    for _ in range(5):
        omega = rng.uniform(-30, 30)
        tau, d, d_load = rng.uniform(0, 100), rng.uniform(-2, 2), rng.uniform(-20, 20)
        ctx = drum.CreateDefaultContext()
        ctx.SetContinuousState(np.array([0.3, omega]))
        fix_inputs(drum, ctx, {"tau": tau, "drum_disturbance": d, "load_disturbance": d_load})
        omega_dot = (tau + d + RIG.r * d_load - RIG.c_r * omega - RIG.M * RIG.g * RIG.r) / RIG.J
        xdot = to_float(drum.EvalTimeDerivatives(ctx).CopyToVector())
        np.testing.assert_allclose(xdot, [RIG.R * omega, omega_dot], rtol=1e-12)
        F = to_float(drum.GetOutputPort("cable_force").Eval(ctx))[0]
        assert F == pytest.approx(RIG.M * (RIG.g + RIG.R * omega_dot) - d_load, rel=1e-12)


def test_reduced_holds_still_under_weight_torque():
    drum = MotorDrum(RIG, "reduced")
    ctx = drum.CreateDefaultContext()
    fix_inputs(drum, ctx, {"tau": RIG.M * RIG.g * RIG.r, "drum_disturbance": 0,
                           "load_disturbance": 0})
    assert drum.EvalTimeDerivatives(ctx).CopyToVector() == pytest.approx([0, 0], abs=1e-14)
    assert drum.GetOutputPort("cable_force").Eval(ctx)[0] == pytest.approx(RIG.M * RIG.g)


def test_cable_weight_option_adds_drum_torque():
    rig = RigParams(include_cable_weight=True)
    drum = MotorDrum(rig, "full")
    ctx = drum.CreateDefaultContext()
    fix_inputs(drum, ctx, {"tau": 0, "cable_force": 0, "drum_disturbance": 0})
    expected = -(rig.m_c + rig.m_p) * rig.g * rig.r / rig.J_L
    assert drum.EvalTimeDerivatives(ctx)[1] == pytest.approx(expected, rel=1e-12)


def test_autodiff_gradient_of_acceleration():
    drum = MotorDrum(RIG, "full").ToAutoDiffXd()
    ctx = drum.CreateDefaultContext()
    ctx.SetContinuousState(np.array([AutoDiffXd(0.0), AutoDiffXd(2.0)]))
    u = InitializeAutoDiff(np.array([10.0, 300.0, 0.0]))  # d/d(tau, F_p, d)
    drum.GetInputPort("tau").FixValue(ctx, u[0])
    drum.GetInputPort("cable_force").FixValue(ctx, u[1])
    drum.GetInputPort("drum_disturbance").FixValue(ctx, u[2])
    acc = drum.GetOutputPort("omega_dot").Eval(ctx)[0]
    np.testing.assert_allclose(acc.derivatives(), [1 / RIG.J_L, -RIG.r / RIG.J_L, 1 / RIG.J_L],
                               rtol=1e-12)
