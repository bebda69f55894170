"""PneumaticMuscle: the PAM force map f_y of paper eq. (10), clamped at 0, and the valve lag."""

import dataclasses

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd

from sgo_drake.params import PamParams, Scenario, SgoParams, operating_point
from sgo_drake.systems.pneumatic_muscle import PneumaticMuscle

PAM = PamParams()
T_U = 0.03
PAM_LAG = dataclasses.replace(PAM, pressure_time_constant=T_U)
INPUTS = ["x1", "x1_dot", "x2", "x2_dot", "pressure_command"]
OUTPUTS = ["force", "pressure", "length"]


def f_y(pam, x_p, x_p_dot, u):
    """Paper eq. (10) written out term by term (independent of PamParams.force_unclamped)."""
    return (pam.f1 + pam.f2 * u
            + (pam.b11 + pam.b12 * u) * x_p_dot + (pam.b21 + pam.b22 * u) * x_p_dot**2
            + (pam.k11 + pam.k12 * u) * x_p + (pam.k21 + pam.k22 * u) * x_p**2)


def evaluate(system, T, x1, x1_dot, x2, x2_dot, u_cmd, u_state=None):
    """(force, pressure, length, derivatives) as floats for scalar type T."""
    sys_T = as_scalar_type(system, T)
    context = sys_T.CreateDefaultContext()
    fix_inputs(sys_T, context, dict(x1=x1, x1_dot=x1_dot, x2=x2, x2_dot=x2_dot,
                                    pressure_command=u_cmd))
    if u_state is not None:
        context.SetContinuousState(np.array([u_state]))
    outs = [to_float(sys_T.GetOutputPort(n).Eval(context))[0] for n in OUTPUTS]
    deriv = to_float(sys_T.EvalTimeDerivatives(context).CopyToVector())
    return (*outs, deriv)


def random_inputs(rng, n):
    """Samples with x_p in the fit range and u in [0, 6] bar."""
    for _ in range(n):
        x2 = rng.uniform(-0.1, 1.0)
        x_p = rng.uniform(PAM.valid_length_min, PAM.valid_length_max)
        x1 = x2 + x_p - PAM.x_p0
        yield x1, rng.uniform(-2, 2), x2, rng.uniform(-2, 2), rng.uniform(0, 6)


@pytest.mark.parametrize("pam", [PAM, PAM_LAG], ids=["ideal", "lag"])
def test_ports_and_sizes(pam):
    pm = PneumaticMuscle(pam)
    assert port_names(pm) == (INPUTS, OUTPUTS)
    for i in range(pm.num_input_ports()):
        assert pm.get_input_port(i).size() == 1
    for i in range(pm.num_output_ports()):
        assert pm.get_output_port(i).size() == 1
    assert pm.num_continuous_states() == (1 if pam.pressure_time_constant > 0 else 0)


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_feedthrough_without_lag_pressure_command_reaches_force(T):
    pm = as_scalar_type(PneumaticMuscle(PAM), T)
    for name in INPUTS:
        assert feedthrough(pm, name, "force")
    assert feedthrough(pm, "pressure_command", "pressure")
    for name in ["x1", "x1_dot", "x2", "x2_dot"]:
        assert not feedthrough(pm, name, "pressure")
    assert feedthrough(pm, "x1", "length") and feedthrough(pm, "x2", "length")
    for name in ["x1_dot", "x2_dot", "pressure_command"]:
        assert not feedthrough(pm, name, "length")


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_feedthrough_with_lag_pressure_command_does_not_reach_force(T):
    pm = as_scalar_type(PneumaticMuscle(PAM_LAG), T)
    for name in ["x1", "x1_dot", "x2", "x2_dot"]:
        assert feedthrough(pm, name, "force")
    assert not feedthrough(pm, "pressure_command", "force")
    for name in INPUTS:
        assert not feedthrough(pm, name, "pressure")
    assert feedthrough(pm, "x1", "length") and feedthrough(pm, "x2", "length")
    assert not feedthrough(pm, "pressure_command", "length")


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_force_equals_eq10_at_random_inputs(T):
    rng = np.random.default_rng(10)
    pm = PneumaticMuscle(PAM)
    for x1, x1_dot, x2, x2_dot, u in random_inputs(rng, 6):
        force, pressure, length, _ = evaluate(pm, T, x1, x1_dot, x2, x2_dot, u)
        x_p, x_p_dot = PAM.x_p0 + x1 - x2, x1_dot - x2_dot
        expected = max(0.0, f_y(PAM, x_p, x_p_dot, u))
        assert force == pytest.approx(expected, rel=1e-12, abs=1e-9)
        assert pressure == pytest.approx(u, rel=1e-14)
        assert length == pytest.approx(x_p, rel=1e-14)
        assert pm.force_from(x1, x1_dot, x2, x2_dot, u) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_with_lag_force_uses_the_pressure_state_not_the_command(T):
    rng = np.random.default_rng(11)
    pm = PneumaticMuscle(PAM_LAG)
    for x1, x1_dot, x2, x2_dot, u in random_inputs(rng, 5):
        u_cmd = rng.uniform(0, 6)
        force, pressure, _, deriv = evaluate(pm, T, x1, x1_dot, x2, x2_dot, u_cmd, u_state=u)
        expected = max(0.0, f_y(PAM, PAM.x_p0 + x1 - x2, x1_dot - x2_dot, u))
        assert force == pytest.approx(expected, rel=1e-12, abs=1e-9)
        assert pressure == pytest.approx(u, rel=1e-14)
        assert deriv[0] == pytest.approx((u_cmd - u) / T_U, rel=1e-12)


def test_without_lag_there_are_no_derivatives_and_no_pressure_state():
    pm = PneumaticMuscle(PAM)
    context = pm.CreateDefaultContext()
    assert pm.EvalTimeDerivatives(context).size() == 0
    with pytest.raises(ValueError, match="pressure_time_constant"):
        pm.set_pressure(context, 1.0)


def test_set_pressure_sets_the_lag_state():
    pm = PneumaticMuscle(PAM_LAG)
    context = pm.CreateDefaultContext()
    pm.set_pressure(context, 2.5)
    assert pm.GetOutputPort("pressure").Eval(context)[0] == 2.5


@pytest.mark.parametrize("target, F_s_paper", [("moon", 367.5), ("mars", 273.42)])
@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_operating_point_holds_the_offload_force(target, F_s_paper, T):
    op = operating_point(SgoParams(), Scenario(target=target).a_r)
    assert op.F_s == pytest.approx(F_s_paper, rel=1e-9)
    for pam in (PAM, PAM_LAG):
        force, _, length, _ = evaluate(PneumaticMuscle(pam), T, 0.0, 0.0, 0.0, 0.0, op.u0,
                                       u_state=op.u0 if pam is PAM_LAG else None)
        assert length == pytest.approx(PAM.x_p0, rel=1e-15)
        assert force == pytest.approx(op.F_s, rel=1e-9)


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_linearisation_constants_match_finite_differences(target):
    op = operating_point(SgoParams(), Scenario(target=target).a_r)
    x, v, u = PAM.x_p0, 0.0, op.u0
    hx, hv, hu = 1e-6, 1e-6, 1e-5
    K_a = (f_y(PAM, x + hx, v, u) - f_y(PAM, x - hx, v, u)) / (2 * hx)
    K_b = (f_y(PAM, x, v + hv, u) - f_y(PAM, x, v - hv, u)) / (2 * hv)
    K_c = (f_y(PAM, x, v, u + hu) - f_y(PAM, x, v, u - hu)) / (2 * hu)
    assert op.K_a == pytest.approx(K_a, rel=1e-6)
    assert op.K_b == pytest.approx(K_b, rel=1e-6)
    assert op.K_c == pytest.approx(K_c, rel=1e-6)


def _ad(value, i, n=5):
    grad = np.zeros(n)
    grad[i] = 1.0
    return np.array([AutoDiffXd(value, grad)])


@pytest.mark.parametrize("target", ["moon", "mars"])
@pytest.mark.parametrize("pam", [PAM, PAM_LAG], ids=["ideal", "lag"])
def test_autodiff_gradient_of_force_is_Ka_Kb_Kc(target, pam):
    op = operating_point(SgoParams(), Scenario(target=target).a_r)
    pm = PneumaticMuscle(pam).ToScalarType[AutoDiffXd]()
    context = pm.CreateDefaultContext()
    for i, name in enumerate(["x1", "x1_dot", "x2", "x2_dot"]):
        pm.GetInputPort(name).FixValue(context, _ad(0.0, i))
    if pam.pressure_time_constant > 0:
        pm.GetInputPort("pressure_command").FixValue(context, np.array([op.u0]))
        context.SetContinuousState(_ad(op.u0, 4))
    else:
        pm.GetInputPort("pressure_command").FixValue(context, _ad(op.u0, 4))
    force = pm.GetOutputPort("force").Eval(context)[0]
    assert force.value() == pytest.approx(op.F_s, rel=1e-9)
    grad = force.derivatives()
    expected = [op.K_a, op.K_b, -op.K_a, -op.K_b, op.K_c]
    np.testing.assert_allclose(grad, expected, rtol=1e-9)


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_pam_never_pushes(T):
    rng = np.random.default_rng(12)
    pm = PneumaticMuscle(PAM)
    slack = taut = 0
    for _ in range(12):
        x2 = rng.uniform(-0.1, 1.0)
        x_p = rng.uniform(0.05, 0.32)  # from very slack to stretched
        x1 = x2 + x_p - PAM.x_p0
        x1_dot, x2_dot, u = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(0, 6)
        force, *_ = evaluate(pm, T, x1, x1_dot, x2, x2_dot, u)
        fy = f_y(PAM, x_p, x1_dot - x2_dot, u)
        assert force >= 0.0
        if fy < 0:
            slack += 1
            assert force == 0.0
        else:
            taut += 1
            assert force == pytest.approx(fy, rel=1e-12, abs=1e-9)
    assert slack > 0 and taut > 0  # both branches were exercised


def test_force_is_exactly_zero_for_a_deflated_muscle_shortening():
    # x_p = x_p0, no pressure, shortening at 3 m/s: f_y is about -930 N, F_p must be 0.
    x1, x1_dot = 0.0, -3.0
    assert f_y(PAM, PAM.x_p0 + x1, x1_dot, 0.0) < -500
    force, *_ = evaluate(PneumaticMuscle(PAM), float, x1, x1_dot, 0.0, 0.0, 0.0)
    assert force == 0.0


def test_bad_constructor_argument_names_it():
    with pytest.raises(ValueError, match="pam"):
        PneumaticMuscle(pam={"x_p0": 0.25})
    with pytest.raises(ValueError, match="pressure_time_constant"):
        PamParams(pressure_time_constant=-0.01)
