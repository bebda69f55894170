"""PAM laws of the landing phase: PdT sliding mode (eqs. 27-29, R-13..R-15), force tracking."""

import dataclasses
import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Linearize

from sgo_drake.params import (GRAVITY_TARGETS, ActuatorLimits, LandingControllerParams,
                              SgoParams, SupportParams, operating_point)
from sgo_drake.systems.landing_support import support_force
from sgo_drake.systems.pdt_landing_pam_controller import (
    MIN_PRESSURE_GAIN, ForceTrackingPamController, PdTLandingPamController,
    boundary_layer_slope, landing_gain, static_sag)

PARAMS = SgoParams()
RIG, PAM, SUPPORT, LIMITS = PARAMS.rig, PARAMS.pam, PARAMS.support, PARAMS.limits
SHIFTED = LandingControllerParams()
PRINTED = LandingControllerParams(shifted_surface=False)
OP = {name: operating_point(PARAMS, frac * RIG.g) for name, frac in GRAVITY_TARGETS.items()}
INPUTS = ["x1", "x1_dot", "x2", "x2_dot"]
OUTPUTS = ["pressure_command", "pressure_unsaturated", "sliding_variable"]
PHI = 0.05  # m/s, boundary layer of the linearisable law

# By hand: M a_r / k_l with M = 45 kg, k_l = 15 kN/m (docs/model.md section 4.2: 4.9 mm, 11.17 mm)
SAG_BY_HAND = {"moon": 45 * 9.8 / 6 / 15000, "mars": 45 * 0.38 * 9.8 / 15000}
# c_L = pi / (eta_L T_d sqrt(alpha beta)) with 0.4, 0.6 s, 0.9, 0.9
C_L_BY_HAND = math.pi / (0.4 * 0.6 * 0.9)


def controller(target="moon", landing=SHIFTED, phi=0.0, limits=LIMITS, support=SUPPORT):
    return PdTLandingPamController(RIG, landing, support, limits, OP[target], phi)


def expected_law(target, landing, phi, x1, x1_dot, x2, x2_dot, support=SUPPORT):
    """(u0 + du, s2) from eq. (29) with R-13, R-14 written out."""
    op, M, g = OP[target], RIG.M, RIG.g
    x2_star = -M * op.a_r / support.k_l if landing.shifted_surface else 0.0
    s2 = x2_dot + landing.gamma * (x2 - x2_star)
    e = landing.eta_L
    c = math.pi / (e * landing.T_d * math.sqrt(landing.alpha * landing.beta))
    a, b = landing.alpha, landing.beta
    if phi > 0 and abs(s2) < phi:
        v_sgn = c * (a * phi ** (1 - e / 2) + b * phi ** (1 + e / 2)) * s2 / phi
    else:
        v_sgn = c * (a * abs(s2) ** (1 - e / 2) + b * abs(s2) ** (1 + e / 2)) * np.sign(s2)
    f_g = max(0.0, -support.k_l * x2 - support.c_l * x2_dot) if x2 < 0 else 0.0
    du = (M * g - op.F_s - op.K_a * (x1 - x2) - op.K_b * (x1_dot - x2_dot) - f_g
          - M * landing.gamma * x2_dot - M * v_sgn) / op.K_c
    return op.u0 + du, s2


def evaluate(sys, context, x1, x1_dot, x2, x2_dot):
    fix_inputs(sys, context, dict(x1=x1, x1_dot=x1_dot, x2=x2, x2_dot=x2_dot))
    return {name: to_float(sys.GetOutputPort(name).Eval(context))[0]
            for name in OUTPUTS if sys.HasOutputPort(name)}


# -- structure -------------------------------------------------------------------------


def test_ports_and_feedthrough():
    sys = controller()
    assert port_names(sys) == (INPUTS, OUTPUTS)
    for name in INPUTS:
        assert sys.GetInputPort(name).size() == 1
        assert feedthrough(sys, name, "pressure_command")
        assert feedthrough(sys, name, "pressure_unsaturated")
        assert feedthrough(sys, name, "sliding_variable") == (name in ("x2", "x2_dot"))
    assert sys.CreateDefaultContext().num_total_states() == 0
    tracking = ForceTrackingPamController(PAM, LIMITS, OP["moon"].F_s)
    assert port_names(tracking) == (INPUTS, ["pressure_command"])
    for name in INPUTS:
        assert feedthrough(tracking, name, "pressure_command")


# -- the PdT law -----------------------------------------------------------------------


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("target", ["moon", "mars"])
@pytest.mark.parametrize("landing", [SHIFTED, PRINTED], ids=["shifted", "printed"])
@pytest.mark.parametrize("phi", [0.0, PHI], ids=["strict", "boundary_layer"])
def test_outputs_equal_the_closed_form_law(T, target, landing, phi):
    sys = as_scalar_type(controller(target, landing, phi), T)
    context = sys.CreateDefaultContext()
    rng = np.random.default_rng(29)
    for s_scale in (0.01, 0.03, 0.2, 1.5):  # inside and outside the layer
        x2 = rng.uniform(-0.05, 0.01)  # in contact and above the support
        x1 = x2 + rng.uniform(-0.02, 0.02)
        x2_star = -RIG.M * OP[target].a_r / SUPPORT.k_l if landing.shifted_surface else 0.0
        s2 = rng.choice([-1, 1]) * s_scale * rng.uniform(0.5, 1.0)
        x2_dot = s2 - landing.gamma * (x2 - x2_star)
        x1_dot = x2_dot + rng.uniform(-0.5, 0.5)
        out = evaluate(sys, context, x1, x1_dot, x2, x2_dot)
        u, s2_expected = expected_law(target, landing, phi, x1, x1_dot, x2, x2_dot)
        assert out["sliding_variable"] == pytest.approx(s2_expected, rel=1e-9, abs=1e-12)
        assert out["pressure_unsaturated"] == pytest.approx(u, rel=1e-9, abs=1e-9)
        assert out["pressure_command"] == pytest.approx(
            min(max(u, LIMITS.u_min), LIMITS.u_max), rel=1e-9, abs=1e-9)


def test_static_sag_matches_M_a_r_over_k_l():
    for target in ("moon", "mars"):
        assert static_sag(RIG, SUPPORT, OP[target].a_r) == pytest.approx(-SAG_BY_HAND[target],
                                                                         rel=1e-12)
        assert controller(target).x2_star == pytest.approx(-SAG_BY_HAND[target], rel=1e-12)
        assert controller(target, PRINTED).x2_star == 0.0
    assert SAG_BY_HAND["moon"] == pytest.approx(4.9e-3, rel=1e-12)
    assert SAG_BY_HAND["mars"] == pytest.approx(11.172e-3, rel=1e-12)  # "11.2 mm"
    with pytest.raises(ValueError, match="k_l"):
        controller(support=SupportParams(k_l=0.0))
    controller(landing=PRINTED, support=SupportParams(k_l=0.0))  # no sag needed


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("target", ["moon", "mars"])
def test_shifted_surface_rests_at_the_sag_with_u0_and_the_plant_in_static_balance(T, target):
    """At x2 = x2_star, x1 = x2 (PAM at x_p0, f_y(x_p0, 0, u0) = F_s), at rest: u = u0."""
    op = OP[target]
    sys = as_scalar_type(controller(target, SHIFTED), T)
    context = sys.CreateDefaultContext()
    x2 = -SAG_BY_HAND[target]
    out = evaluate(sys, context, x2, 0.0, x2, 0.0)
    assert out["sliding_variable"] == pytest.approx(0.0, abs=1e-15)
    # du = (M g - F_s - k_l * M a_r / k_l) / K_c = 0 up to rounding
    assert out["pressure_command"] == pytest.approx(op.u0, abs=1e-12)
    f_p = PAM.force_unclamped(PAM.x_p0, 0.0, out["pressure_command"])
    f_g = support_force(SUPPORT, x2, 0.0)
    assert f_p == pytest.approx(op.F_s, abs=1e-8)
    assert f_g == pytest.approx(RIG.M * op.a_r, rel=1e-12)
    assert f_p + f_g == pytest.approx(RIG.M * RIG.g, rel=1e-12)  # paper eq. (9) at rest


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_printed_surface_rests_at_zero_where_the_pam_carries_the_full_weight(target):
    """R-14: at x2 = 0 the law asks u0 + M a_r / K_c and |F_p - F_s| = M a_r > eps_F."""
    op = OP[target]
    sys = controller(target, PRINTED)
    context = sys.CreateDefaultContext()
    out = evaluate(sys, context, 0.0, 0.0, 0.0, 0.0)
    assert out["sliding_variable"] == 0.0
    u_by_hand = op.u0 + RIG.M * op.a_r / op.K_c
    assert out["pressure_command"] == pytest.approx(u_by_hand, rel=1e-12)
    assert out["pressure_command"] - op.u0 == pytest.approx(
        {"moon": 0.37677, "mars": 0.85904}[target], abs=1e-5)
    f_p = PAM.force_unclamped(PAM.x_p0, 0.0, out["pressure_command"])
    assert f_p == pytest.approx(RIG.M * RIG.g, rel=1e-12)  # F_g = 0 at x2 = 0
    assert f_p - op.F_s == pytest.approx({"moon": 73.5, "mars": 167.58}[target], rel=1e-9)
    # the shifted law at the same point lets the load sink towards the sag: F_p = M (g - V)
    shifted_sys = controller(target, SHIFTED)
    shifted = evaluate(shifted_sys, shifted_sys.CreateDefaultContext(), 0.0, 0.0, 0.0, 0.0)
    s2 = shifted["sliding_variable"]
    assert s2 == pytest.approx(10.0 * SAG_BY_HAND[target], rel=1e-12)
    v = C_L_BY_HAND * 0.9 * (s2 ** 0.8 + s2 ** 1.2)
    f_p = PAM.force_unclamped(PAM.x_p0, 0.0, shifted["pressure_command"])
    assert f_p == pytest.approx(RIG.M * (RIG.g - v), rel=1e-12)
    assert f_p < RIG.M * RIG.g


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_off_length_rest_force_error_is_second_order_in_the_pam_stretch(target):
    """x1 - x2 = d != 0 at the sag: u = u0 - K_a d / K_c, F_p - F_s = O(d^2) (eq. 11 error)."""
    op = OP[target]
    sys = controller(target)
    context = sys.CreateDefaultContext()
    x2 = -SAG_BY_HAND[target]
    for d in (-5e-3, 2e-3, 5e-3):
        u = evaluate(sys, context, x2 + d, 0.0, x2, 0.0)["pressure_command"]
        du = -op.K_a * d / op.K_c
        assert u == pytest.approx(op.u0 + du, rel=1e-12)
        residual = d**2 * ((PAM.k21 + PAM.k22 * op.u0)
                           + (PAM.k12 + 2 * PAM.k22 * PAM.x_p0) * du / d + PAM.k22 * du)
        f_p = PAM.force_unclamped(PAM.x_p0 + d, 0.0, u)
        assert f_p - op.F_s == pytest.approx(residual, rel=1e-6)
        assert abs(f_p - op.F_s) < 1.3  # N, far inside eps_F = 30 N


@pytest.mark.parametrize("phi", [0.0, PHI], ids=["strict", "boundary_layer"])
def test_on_the_nominal_linear_model_the_surface_obeys_s2_dot_equals_minus_V_sgn(phi):
    """s2_dot = x2_ddot + gamma x2_dot, with M x2_ddot = F_s + K_a dx_p + ... (eq. 27)."""
    target, op, ld = "moon", OP["moon"], SHIFTED
    sys = controller(target, ld, phi)
    context = sys.CreateDefaultContext()
    rng = np.random.default_rng(27)
    for _ in range(6):
        x2 = rng.uniform(-0.03, 0.005)
        x1 = x2 + rng.uniform(-3e-3, 3e-3)
        x2_dot = rng.uniform(-0.3, 0.3)
        x1_dot = x2_dot + rng.uniform(-0.05, 0.05)
        out = evaluate(sys, context, x1, x1_dot, x2, x2_dot)
        s2 = out["sliding_variable"]
        du = out["pressure_unsaturated"] - op.u0
        f_g = support_force(SUPPORT, x2, x2_dot)
        x2_ddot = (op.F_s + op.K_a * (x1 - x2) + op.K_b * (x1_dot - x2_dot) + op.K_c * du
                   + f_g - RIG.M * RIG.g) / RIG.M
        e = ld.eta_L
        m = max(abs(s2), phi)
        v_sgn = C_L_BY_HAND * (0.9 * m ** (1 - e / 2) + 0.9 * m ** (1 + e / 2)) * s2 / m
        assert x2_ddot + ld.gamma * x2_dot == pytest.approx(-v_sgn, rel=1e-8, abs=1e-8)


def test_pressure_is_clipped_exactly_at_the_limits():
    for limits in (LIMITS, ActuatorLimits(u_min=1.0, u_max=5.0)):
        sys = controller(limits=limits)
        context = sys.CreateDefaultContext()
        rising = evaluate(sys, context, 0.0, 1.0, 0.0, 1.0)  # load moving up fast
        assert rising["pressure_unsaturated"] < limits.u_min
        assert rising["pressure_command"] == limits.u_min
        falling = evaluate(sys, context, 0.0, -1.8, 0.0, -1.8)  # touchdown speed (Moon)
        assert falling["pressure_unsaturated"] > limits.u_max
        assert falling["pressure_command"] == limits.u_max
        x2 = -SAG_BY_HAND["moon"]
        rest = evaluate(sys, context, x2, 0.0, x2, 0.0)
        assert limits.u_min < rest["pressure_command"] == rest["pressure_unsaturated"] \
            < limits.u_max


@pytest.mark.parametrize("phi", [0.0, PHI], ids=["strict", "boundary_layer"])
def test_reaching_term_is_odd_and_opposes_the_sliding_variable(phi):
    sys = controller(phi=phi)
    for s2 in (1e-4, 0.02, PHI, 0.3, 2.0):
        plus, minus = sys.reaching_term(s2), sys.reaching_term(-s2)
        assert plus == pytest.approx(-minus, rel=1e-12) and plus > 0
    assert sys.reaching_term(0.0) == 0.0


def test_boundary_layer_law_is_continuous_at_phi_and_strict_outside():
    layered, strict = controller(phi=PHI), controller(phi=0.0)
    for side in (1.0, -1.0):
        outside = layered.reaching_term(side * PHI * (1 + 1e-12))
        inside = layered.reaching_term(side * PHI * (1 - 1e-12))
        assert inside == pytest.approx(outside, rel=1e-9)
        assert outside == pytest.approx(strict.reaching_term(side * PHI * (1 + 1e-12)),
                                        rel=1e-12)
    # linear inside: the value at phi times s2 / phi
    slope = boundary_layer_slope(SHIFTED, PHI)
    assert layered.reaching_term(0.01) == pytest.approx(slope * 0.01, rel=1e-12)
    assert slope == pytest.approx(C_L_BY_HAND * 0.9 * (PHI ** -0.2 + PHI ** 0.2), rel=1e-12)
    assert landing_gain(SHIFTED) == pytest.approx(C_L_BY_HAND, rel=1e-12)


def _gradient(sys, values):
    context = sys.CreateDefaultContext()
    for i, name in enumerate(INPUTS):
        grad = np.zeros(len(INPUTS))
        grad[i] = 1.0
        sys.GetInputPort(name).FixValue(context, np.array([AutoDiffXd(values[name], grad)]))
    return sys.GetOutputPort("pressure_command").Eval(context)[0].derivatives()


@pytest.mark.parametrize("contact", [False, True])
def test_autodiff_slope_inside_the_boundary_layer_is_the_linear_law(contact):
    op, M, gamma = OP["moon"], RIG.M, SHIFTED.gamma
    sys = controller(phi=PHI).ToAutoDiffXd()
    x2 = -6e-3 if contact else 2e-3
    x2_star = -SAG_BY_HAND["moon"]
    x2_dot = 0.01 - gamma * (x2 - x2_star)  # s2 = 0.01, inside the layer
    values = dict(x1=x2 + 1e-3, x1_dot=x2_dot, x2=x2, x2_dot=x2_dot)
    grad = _gradient(sys, values)
    assert (support_force(SUPPORT, x2, x2_dot) > 0) == contact
    k_l, c_l = (SUPPORT.k_l, SUPPORT.c_l) if contact else (0.0, 0.0)
    S = boundary_layer_slope(SHIFTED, PHI)
    expected = np.array([-op.K_a, -op.K_b, op.K_a - M * S * gamma + k_l,
                         op.K_b - M * gamma - M * S + c_l]) / op.K_c
    np.testing.assert_allclose(grad, expected, rtol=1e-12)


def test_strict_law_at_zero_sliding_variable_has_finite_autodiff_derivatives():
    x2 = -SAG_BY_HAND["moon"]
    grad = _gradient(controller(phi=0.0).ToAutoDiffXd(), dict(x1=x2, x1_dot=0.0, x2=x2,
                                                              x2_dot=0.0))
    assert np.all(np.isfinite(grad))


def test_bad_arguments_raise_and_scalar_conversion_keeps_configuration():
    with pytest.raises(ValueError, match="boundary_layer"):
        controller(phi=-0.1)
    with pytest.raises(ValueError, match="operating_point"):
        PdTLandingPamController(RIG, SHIFTED, SUPPORT, LIMITS, None)
    heavy = dataclasses.replace(RIG, m_l=60.0)
    with pytest.raises(ValueError, match="does not belong to this rig"):
        PdTLandingPamController(heavy, SHIFTED, SUPPORT, LIMITS, OP["moon"])
    sys = controller("mars", PRINTED, PHI, ActuatorLimits(u_max=5.0))
    for T in SCALAR_TYPES[1:]:
        other = as_scalar_type(sys, T)
        assert (other.rig, other.landing, other.support, other.limits, other.operating_point,
                other.boundary_layer) == (RIG, PRINTED, SUPPORT, ActuatorLimits(u_max=5.0),
                                          OP["mars"], PHI)


# -- force tracking --------------------------------------------------------------------


def expected_tracking(pam, limits, f_s, x1, x1_dot, x2, x2_dot):
    x_p, xpd = pam.x_p0 + x1 - x2, x1_dot - x2_dot
    num = (f_s - pam.f1 - pam.b11 * xpd - pam.b21 * xpd**2 - pam.k11 * x_p
           - pam.k21 * x_p**2)
    den = pam.f2 + pam.b12 * xpd + pam.b22 * xpd**2 + pam.k12 * x_p + pam.k22 * x_p**2
    return min(max(num / den, limits.u_min), limits.u_max), num / den


PAM_Q = dataclasses.replace(PAM, b21=15.0, b22=-4.0)  # exercise the quadratic damping terms


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("pam", [PAM, PAM_Q], ids=["pam", "pam_quadratic_damping"])
def test_force_tracking_equals_the_closed_form_inverse(T, pam):
    f_s = OP["mars"].F_s
    sys = as_scalar_type(ForceTrackingPamController(pam, LIMITS, f_s), T)
    context = sys.CreateDefaultContext()
    rng = np.random.default_rng(10)
    for _ in range(6):
        x2 = rng.uniform(-0.05, 0.01)
        x1 = x2 + rng.uniform(-0.012, 0.015)
        x2_dot = rng.uniform(-1.0, 0.3)
        x1_dot = x2_dot + rng.uniform(-0.6, 0.6)
        u = evaluate(sys, context, x1, x1_dot, x2, x2_dot)["pressure_command"]
        clipped, raw = expected_tracking(pam, LIMITS, f_s, x1, x1_dot, x2, x2_dot)
        assert u == pytest.approx(clipped, rel=1e-9, abs=1e-12)
        if LIMITS.u_min < raw < LIMITS.u_max:  # unsaturated: the PAM force is the set point
            x_p, xpd = pam.x_p0 + x1 - x2, x1_dot - x2_dot
            assert pam.force_unclamped(x_p, xpd, u) == pytest.approx(f_s, rel=1e-9)


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_force_tracking_at_the_operating_point_gives_u0(target):
    op = OP[target]
    sys = ForceTrackingPamController(PAM, LIMITS, op.F_s)
    u = evaluate(sys, sys.CreateDefaultContext(), -0.003, 0.0, -0.003, 0.0)["pressure_command"]
    assert u == pytest.approx(op.u0, rel=1e-12)
    assert u == pytest.approx({"moon": 3.573, "mars": 3.091}[target], abs=1e-3)


def test_force_tracking_saturates_at_the_best_admissible_pressure():
    """f_y is affine in u: the clipped root minimises |f_y - F_s| on [u_min, u_max]."""
    f_s = OP["moon"].F_s
    sys = ForceTrackingPamController(PAM, LIMITS, f_s)
    context = sys.CreateDefaultContext()
    grid = np.linspace(LIMITS.u_min, LIMITS.u_max, 601)
    # stretching fast makes df_y/du change sign near xpd = -K_c / b12 = -1.77 m/s
    singular = -PAM.static_gain(PAM.x_p0) / PAM.b12
    assert singular == pytest.approx(-1.7734, abs=1e-4)
    for xpd in (-2.5, singular, -1.0, 0.0, 0.8):
        for stretch in (-0.012, 0.0, 0.015):
            u = evaluate(sys, context, stretch, xpd, 0.0, 0.0)["pressure_command"]
            assert np.isfinite(u) and LIMITS.u_min <= u <= LIMITS.u_max
            x_p = PAM.x_p0 + stretch
            best = np.min(np.abs(PAM.force_unclamped(x_p, xpd, grid) - f_s))
            assert abs(PAM.force_unclamped(x_p, xpd, u) - f_s) <= best + 1e-6
    assert MIN_PRESSURE_GAIN > 0


def test_force_tracking_bad_arguments_raise_and_conversion_keeps_configuration():
    with pytest.raises(ValueError, match="force_setpoint"):
        ForceTrackingPamController(PAM, LIMITS, None)
    with pytest.raises(ValueError, match="force_setpoint"):
        ForceTrackingPamController(PAM, LIMITS, -1.0)
    with pytest.raises(ValueError, match="pam"):
        ForceTrackingPamController(SUPPORT, LIMITS, 300.0)
    sys = ForceTrackingPamController(PAM_Q, ActuatorLimits(u_min=0.5), 300.0)
    for T in SCALAR_TYPES[1:]:
        other = as_scalar_type(sys, T)
        assert (other.pam, other.limits, other.force_setpoint) == \
            (PAM_Q, ActuatorLimits(u_min=0.5), 300.0)


# -- linearisation ---------------------------------------------------------------------


def _linearize_law(sys, values):
    """D of the law w.r.t. (x1, x1_dot, x2, x2_dot) through one exported 4-vector input."""
    builder = DiagramBuilder()
    law = builder.AddSystem(sys)
    split = builder.AddSystem(Demultiplexer(4))
    for i, name in enumerate(INPUTS):
        builder.Connect(split.get_output_port(i), law.GetInputPort(name))
    builder.ExportInput(split.get_input_port(), "x")
    builder.ExportOutput(law.GetOutputPort("pressure_command"), "u")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, [values[name] for name in INPUTS])
    return Linearize(diagram, context).D()[0]


def test_boundary_layer_law_linearizes_at_the_rest_point_and_when_saturated():
    op, M, gamma = OP["moon"], RIG.M, SHIFTED.gamma
    x2 = -SAG_BY_HAND["moon"]
    rest = dict(x1=x2, x1_dot=0.0, x2=x2, x2_dot=0.0)
    S = boundary_layer_slope(SHIFTED, PHI)
    expected = np.array([-op.K_a, -op.K_b, op.K_a - M * S * gamma + SUPPORT.k_l,
                         op.K_b - M * gamma - M * S + SUPPORT.c_l]) / op.K_c
    np.testing.assert_allclose(_linearize_law(controller(phi=PHI), rest), expected, rtol=1e-12)
    # saturated at u_max (touchdown speed): zero slope, and no empty AutoDiff derivatives
    falling = dict(x1=0.0, x1_dot=-1.8, x2=0.0, x2_dot=-1.8)
    np.testing.assert_array_equal(_linearize_law(controller(phi=PHI), falling), np.zeros(4))
    tracking = ForceTrackingPamController(PAM, LIMITS, op.F_s)
    stretching = dict(x1=0.0, x1_dot=-2.5, x2=0.0, x2_dot=0.0)  # df_y/du < 0: u = u_min
    np.testing.assert_array_equal(_linearize_law(tracking, stretching), np.zeros(4))
