"""PdTDisturbanceObserver: paper eq. (15), gain forms of R-5, residual radius of R-6."""

import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd

from sgo_drake.params import ObserverParams, RigParams
from sgo_drake.systems.pdt_observer import (PdTDisturbanceObserver, linear_gain,
                                            residual_radius)

RIG = RigParams()
RIG_W = RigParams(include_cable_weight=True, c_r=0.2)  # tau_w != 0 exercises R-3
OBS = ObserverParams()
OBS_TANGENT = ObserverParams(gain_form="tangent")

# By hand from the defaults: pi / (2 * 0.5 * 0.02) * (1/0.4 + 0.4).
G_BY_HAND = math.pi / 0.02 * 2.9


def expected_d_ap(rig, form, omega, omega_dot, tau_a, f_p=None):
    if form == "descent":
        return rig.J * omega_dot + rig.c_r * omega + rig.M * rig.g * rig.r \
            + rig.drum_weight_torque - tau_a
    return rig.J_L * omega_dot + rig.c_r * omega + rig.r * f_p + rig.drum_weight_torque - tau_a


def expected_rate(observer, e):
    eps = observer.eps_o
    g0 = math.pi / (2 * observer.delta_o * observer.T_o)
    if observer.gain_form == "literal":
        return -g0 * (1 / eps + eps) * e / (abs(e) + eps)
    return -g0 * (1 / eps + eps * e * e) * e / (abs(e) + eps)


def random_inputs(rng, form):
    values = dict(omega=rng.uniform(-25, 5), omega_dot=rng.uniform(-30, 30),
                  tau_applied=rng.uniform(0, 60))
    if form == "load_cell":
        values["cable_force"] = rng.uniform(200, 500)
    return values


def d_ap_of(rig, form, values):
    return expected_d_ap(rig, form, values["omega"], values["omega_dot"],
                         values["tau_applied"], values.get("cable_force"))


# -- structure -------------------------------------------------------------------------


@pytest.mark.parametrize("form, inputs", [
    ("descent", ["omega", "omega_dot", "tau_applied"]),
    ("load_cell", ["omega", "omega_dot", "tau_applied", "cable_force"])])
@pytest.mark.parametrize("sample_period", [0.0, 1e-4])
def test_ports_and_feedthrough(form, inputs, sample_period):
    obs = PdTDisturbanceObserver(RIG, OBS, form, sample_period=sample_period)
    assert port_names(obs) == (inputs, ["d_hat", "d_ap"])
    for i in range(obs.num_input_ports()):
        assert obs.get_input_port(i).size() == 1
    for i in range(obs.num_output_ports()):
        assert obs.get_output_port(i).size() == 1
    for name in inputs:
        assert not feedthrough(obs, name, "d_hat")
        assert feedthrough(obs, name, "d_ap")
    context = obs.CreateDefaultContext()
    if sample_period > 0:
        assert context.num_continuous_states() == 0
        assert context.num_discrete_state_groups() == 1
        assert context.get_discrete_state_vector().size() == 1
    else:
        assert context.num_continuous_states() == 1
        assert context.num_discrete_state_groups() == 0


def test_default_gain_matches_hand_value():
    assert OBS.gain == pytest.approx(G_BY_HAND, rel=1e-14)
    assert G_BY_HAND == pytest.approx(455.53, abs=0.01)


# -- the law ---------------------------------------------------------------------------


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("form", ["descent", "load_cell"])
@pytest.mark.parametrize("observer", [OBS, OBS_TANGENT], ids=["literal", "tangent"])
@pytest.mark.parametrize("rig", [RIG, RIG_W], ids=["rig", "rig_with_weight"])
def test_derivative_and_outputs_equal_eq15(T, form, observer, rig):
    obs = as_scalar_type(PdTDisturbanceObserver(rig, observer, form), T)
    context = obs.CreateDefaultContext()
    rng = np.random.default_rng(15)
    for _ in range(4):
        values = random_inputs(rng, form)
        d_ap = d_ap_of(rig, form, values)
        d_hat = d_ap + rng.choice([-1, 1]) * rng.uniform(0.01, 3.0)
        context.SetContinuousState([d_hat])
        fix_inputs(obs, context, values)
        assert to_float(obs.GetOutputPort("d_hat").Eval(context))[0] == d_hat
        assert to_float(obs.GetOutputPort("d_ap").Eval(context))[0] == \
            pytest.approx(d_ap, rel=1e-12, abs=1e-12)
        rate = to_float(obs.EvalTimeDerivatives(context).CopyToVector())[0]
        assert rate == pytest.approx(expected_rate(observer, d_hat - d_ap), rel=1e-9)
        assert rate * (d_hat - d_ap) < 0  # always towards d_ap


@pytest.mark.parametrize("observer", [OBS, OBS_TANGENT], ids=["literal", "tangent"])
def test_rate_is_zero_when_the_estimate_equals_the_apparent_disturbance(observer):
    obs = PdTDisturbanceObserver(RIG, observer)
    context = obs.CreateDefaultContext()
    values = dict(omega=-3.0, omega_dot=-20.0, tau_applied=25.0)
    fix_inputs(obs, context, values)
    obs.set_initial_estimate(context, obs.GetOutputPort("d_ap").Eval(context)[0])
    assert obs.EvalTimeDerivatives(context).CopyToVector()[0] == pytest.approx(0.0, abs=1e-9)


def test_literal_rate_saturates_at_G_for_large_errors():
    obs = PdTDisturbanceObserver(RIG, OBS)
    context = obs.CreateDefaultContext()
    fix_inputs(obs, context, dict(omega=0.0, omega_dot=0.0, tau_applied=RIG.M * RIG.g * RIG.r))
    # here d_ap = 0, so e = d_hat
    for e in (1e3, 1e6, -1e6):
        obs.set_initial_estimate(context, e)
        rate = obs.EvalTimeDerivatives(context).CopyToVector()[0]
        assert rate == pytest.approx(-math.copysign(G_BY_HAND, e) * abs(e) / (abs(e) + 0.4),
                                     rel=1e-12)
        assert abs(rate) < G_BY_HAND
    obs.set_initial_estimate(context, 1e6)
    assert abs(obs.EvalTimeDerivatives(context).CopyToVector()[0]) == \
        pytest.approx(G_BY_HAND, rel=1e-6)


def test_tangent_rate_grows_with_the_error():
    obs = PdTDisturbanceObserver(RIG, OBS_TANGENT)
    context = obs.CreateDefaultContext()
    fix_inputs(obs, context, dict(omega=0.0, omega_dot=0.0, tau_applied=RIG.M * RIG.g * RIG.r))
    g0 = math.pi / 0.02
    for e in (0.1, 1.0, 10.0):
        obs.set_initial_estimate(context, e)
        rate = obs.EvalTimeDerivatives(context).CopyToVector()[0]
        assert rate == pytest.approx(-g0 * (2.5 + 0.4 * e * e) * e / (e + 0.4), rel=1e-12)
    obs.set_initial_estimate(context, 10.0)
    assert abs(obs.EvalTimeDerivatives(context).CopyToVector()[0]) > 10 * G_BY_HAND


@pytest.mark.parametrize("observer, pole", [
    (OBS, -G_BY_HAND / 0.4),
    (OBS_TANGENT, -(math.pi / 0.02) / 0.4**2)], ids=["literal", "tangent"])
def test_autodiff_slope_at_zero_error_is_the_linear_pole(observer, pole):
    obs = PdTDisturbanceObserver(RIG, observer).ToAutoDiffXd()
    context = obs.CreateDefaultContext()
    values = dict(omega=-2.0, omega_dot=-20.0, tau_applied=24.0)
    fix_inputs(obs, context, values)
    d_ap = to_float(obs.GetOutputPort("d_ap").Eval(context))[0]
    context.SetContinuousState(np.array([AutoDiffXd(d_ap, np.array([1.0]))]))
    rate = obs.EvalTimeDerivatives(context).CopyToVector()[0]
    assert rate.value() == pytest.approx(0.0, abs=1e-9)
    assert rate.derivatives()[0] == pytest.approx(pole, rel=1e-9)
    assert linear_gain(observer) == pytest.approx(-pole, rel=1e-12)
    if observer is OBS:
        assert -pole == pytest.approx(1138.8, abs=0.1)


# -- residual radius (R-6) -------------------------------------------------------------


def test_residual_radius_for_the_papers_disturbances():
    # d1 = sin(10 pi t): D = 10 pi.
    eps_d1 = residual_radius(OBS, 10 * math.pi)
    assert eps_d1 == pytest.approx(10 * math.pi * 0.4 / (G_BY_HAND - 10 * math.pi), rel=1e-12)
    assert eps_d1 == pytest.approx(0.030, abs=5e-4)
    # d2 = sin(2 pi t) + 0.5 sin(10 pi t) + 0.3 sin(20 pi t): D numerically on a fine grid.
    t = np.linspace(0.0, 1.0, 2_000_001)
    d2_dot = 2 * np.pi * np.cos(2 * np.pi * t) + 5 * np.pi * np.cos(10 * np.pi * t) \
        + 6 * np.pi * np.cos(20 * np.pi * t)
    D2 = np.max(np.abs(d2_dot))
    assert D2 == pytest.approx(13 * math.pi, rel=1e-9)
    eps_d2 = residual_radius(OBS, D2)
    assert eps_d2 == pytest.approx(0.039, abs=5e-4)
    assert eps_d1 < eps_d2 < 0.04  # the paper's 0.04 bound (Fig. 3)


def test_residual_radius_with_model_error_and_tangent_form():
    D, delta_d = 10 * math.pi, 0.05
    assert residual_radius(OBS, D, delta_d) == pytest.approx(
        (delta_d * (G_BY_HAND + D) + D * 0.4) / (G_BY_HAND - D), rel=1e-12)
    g_t = math.pi / 0.02 / 0.4  # smallest tangent gain, near e = 0
    assert residual_radius(OBS_TANGENT, D) == pytest.approx(D * 0.4 / (g_t - D), rel=1e-12)


def test_residual_radius_needs_gain_above_disturbance_rate():
    with pytest.raises(ValueError, match="max_disturbance_rate"):
        residual_radius(OBS, G_BY_HAND)
    with pytest.raises(ValueError, match="max_disturbance_rate"):
        residual_radius(OBS, -1.0)
    with pytest.raises(ValueError, match="model_error_bound"):
        residual_radius(OBS, 1.0, -0.1)


# -- discrete variant ------------------------------------------------------------------


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("observer", [OBS, OBS_TANGENT], ids=["literal", "tangent"])
def test_discrete_update_is_forward_euler_of_eq15(T, observer):
    h = 2e-4
    obs0 = PdTDisturbanceObserver(RIG, observer, "load_cell", sample_period=h)
    obs = as_scalar_type(obs0, T)
    assert obs.sample_period == h
    context = obs.CreateDefaultContext()
    rng = np.random.default_rng(22)
    for _ in range(3):
        values = random_inputs(rng, "load_cell")
        d_ap = d_ap_of(RIG, "load_cell", values)
        d_hat = d_ap + rng.uniform(-2, 2)
        context.SetDiscreteState([d_hat])
        fix_inputs(obs, context, values)
        updated = to_float(obs.EvalUniquePeriodicDiscreteUpdate(context).get_vector().
                           CopyToVector())[0]
        assert updated == pytest.approx(d_hat + h * expected_rate(observer, d_hat - d_ap),
                                        rel=1e-12)
        assert to_float(obs.GetOutputPort("d_hat").Eval(context))[0] == d_hat
    attribute = obs0.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attribute.period_sec(), attribute.offset_sec()) == (h, 0.0)


def test_set_initial_estimate_discrete():
    obs = PdTDisturbanceObserver(RIG, OBS, sample_period=1e-3)
    context = obs.CreateDefaultContext()
    obs.set_initial_estimate(context, 1.25)
    assert obs.GetOutputPort("d_hat").Eval(context)[0] == 1.25


# -- construction ----------------------------------------------------------------------


def test_scalar_conversion_keeps_configuration():
    obs = PdTDisturbanceObserver(RIG_W, OBS_TANGENT, "load_cell", sample_period=5e-4)
    for T in SCALAR_TYPES[1:]:
        other = as_scalar_type(obs, T)
        assert (other.rig, other.observer, other.form, other.sample_period) == \
            (RIG_W, OBS_TANGENT, "load_cell", 5e-4)


def test_bad_form_and_sample_period_are_rejected_by_name():
    with pytest.raises(ValueError, match="form"):
        PdTDisturbanceObserver(RIG, OBS, "landing")
    for bad in (-1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="sample_period"):
            PdTDisturbanceObserver(RIG, OBS, sample_period=bad)
