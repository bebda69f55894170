"""ImpedanceMotorController: paper eqs. (24)-(26), R-11."""

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd

from sgo_drake.params import LandingControllerParams, RigParams
from sgo_drake.systems.impedance_motor_controller import ImpedanceMotorController
from sgo_drake.systems.motor_drum import MotorDrum

RIG = RigParams()
RIG_W = RigParams(include_cable_weight=True, c_r=0.2, r=0.07)
LANDING = LandingControllerParams()
INPUTS = ["x1", "x1_dot", "x2", "x2_dot", "cable_force", "d_hat"]

# By hand from the defaults (docs/model.md section 10).
J_L_BY_HAND = (2.259e-3 + 1.095e-2) * 4**2 + (0.5 + 0.5) * 0.08 * 0.08  # 0.217744 kg m^2


def expected_tau(rig, ld, x1, x1_dot, x2, x2_dot, f_p, d_hat):
    x1_ddot_tar = -ld.k_v * (x1_dot - x2_dot) - ld.k_p * (x1 - x2)
    return (rig.r * f_p + rig.J_L / rig.R * x1_ddot_tar + rig.c_r / rig.R * x1_dot - d_hat
            + rig.drum_weight_torque)


def evaluate(sys, context, values):
    fix_inputs(sys, context, values)
    return to_float(sys.GetOutputPort("tau").Eval(context))[0]


def random_inputs(rng):
    return dict(x1=rng.uniform(-0.06, 0.01), x1_dot=rng.uniform(-2.0, 0.5),
                x2=rng.uniform(-0.06, 0.01), x2_dot=rng.uniform(-2.0, 0.5),
                cable_force=rng.uniform(0.0, 800.0), d_hat=rng.uniform(-3.0, 3.0))


def test_ports_and_feedthrough():
    sys = ImpedanceMotorController(RIG, LANDING)
    assert port_names(sys) == (INPUTS, ["tau"])
    for i in range(sys.num_input_ports()):
        assert sys.get_input_port(i).size() == 1
    assert sys.get_output_port(0).size() == 1
    for name in INPUTS:
        assert feedthrough(sys, name, "tau")
    assert sys.CreateDefaultContext().num_total_states() == 0


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("rig", [RIG, RIG_W], ids=["rig", "rig_with_weight"])
def test_torque_equals_the_closed_form_law(T, rig):
    ld = LandingControllerParams(k_p=1800.0, k_v=90.0)
    sys = as_scalar_type(ImpedanceMotorController(rig, ld), T)
    context = sys.CreateDefaultContext()
    rng = np.random.default_rng(26)
    for _ in range(5):
        values = random_inputs(rng)
        assert evaluate(sys, context, values) == pytest.approx(
            expected_tau(rig, ld, *values.values()), rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_at_equilibrium_with_no_disturbance_the_torque_is_r_times_the_cable_force(T):
    sys = as_scalar_type(ImpedanceMotorController(RIG, LANDING), T)
    context = sys.CreateDefaultContext()
    for x, f_p in ((-0.0049, 367.5), (-0.011172, 273.42), (0.0, 441.0)):
        tau = evaluate(sys, context, dict(x1=x, x1_dot=0.0, x2=x, x2_dot=0.0,
                                          cable_force=f_p, d_hat=0.0))
        assert tau == pytest.approx(0.08 * f_p, rel=1e-12)
    weighted = ImpedanceMotorController(RIG_W, LANDING)
    w_context = weighted.CreateDefaultContext()
    tau = evaluate(weighted, w_context, dict(x1=0.0, x1_dot=0.0, x2=0.0, x2_dot=0.0,
                                             cable_force=367.5, d_hat=0.0))
    assert tau == pytest.approx(0.07 * 367.5 + (0.5 + 0.5) * 9.8 * 0.07, rel=1e-12)


def test_autodiff_gradient_is_the_impedance_gains():
    sys = ImpedanceMotorController(RIG, LANDING).ToAutoDiffXd()
    context = sys.CreateDefaultContext()
    values = dict(x1=-0.02, x1_dot=-1.2, x2=-0.01, x2_dot=-0.3, cable_force=300.0, d_hat=0.5)
    for i, name in enumerate(INPUTS):
        grad = np.zeros(len(INPUTS))
        grad[i] = 1.0
        sys.GetInputPort(name).FixValue(context, np.array([AutoDiffXd(values[name], grad)]))
    grad = sys.GetOutputPort("tau").Eval(context)[0].derivatives()
    j_over_r = J_L_BY_HAND / 0.08
    expected = [-j_over_r * 2500.0, -j_over_r * 110.0 + 0.05 / 0.08, j_over_r * 2500.0,
                j_over_r * 110.0, 0.08, -1.0]
    np.testing.assert_allclose(grad, expected, rtol=1e-12)


def test_drum_driven_by_the_law_follows_the_impedance_target():
    """Eq. (8) with tau of eq. (26) and d = d_hat gives x1_ddot = x1_ddot_tar (eq. 24)."""
    rig = RIG_W
    ctl = ImpedanceMotorController(rig, LANDING)
    drum = MotorDrum(rig, "full")
    ctl_context, drum_context = ctl.CreateDefaultContext(), drum.CreateDefaultContext()
    rng = np.random.default_rng(24)
    for _ in range(4):
        values = random_inputs(rng)
        omega = values["x1_dot"] / rig.R
        tau = evaluate(ctl, ctl_context, values)
        drum_context.SetContinuousState([values["x1"], omega])
        fix_inputs(drum, drum_context, dict(tau=tau, cable_force=values["cable_force"],
                                            drum_disturbance=values["d_hat"]))
        x1_ddot = rig.R * drum.GetOutputPort("omega_dot").Eval(drum_context)[0]
        target = -LANDING.k_v * (values["x1_dot"] - values["x2_dot"]) \
            - LANDING.k_p * (values["x1"] - values["x2"])
        assert x1_ddot == pytest.approx(target, rel=1e-9, abs=1e-9)


def test_scalar_conversion_keeps_configuration_and_bad_arguments_raise():
    sys = ImpedanceMotorController(RIG_W, LandingControllerParams(k_p=100.0))
    for T in SCALAR_TYPES[1:]:
        other = as_scalar_type(sys, T)
        assert (other.rig, other.landing) == (RIG_W, LandingControllerParams(k_p=100.0))
    with pytest.raises(ValueError, match="rig"):
        ImpedanceMotorController({"R": 0.08}, LANDING)
    with pytest.raises(ValueError, match="landing"):
        ImpedanceMotorController(RIG, None)
