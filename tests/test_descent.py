"""The descent closed loop with PdTRC (paper Section 4.1, Figs. 3, 6, 7)."""

import dataclasses

import numpy as np
import pytest

from sgo_drake.analysis.metrics import descent_metrics, settling_time, sign_changes
from sgo_drake.analysis.simulate import simulate
from sgo_drake.diagrams.descent import build_descent
from sgo_drake.params import (DescentControllerParams, DisturbanceParams, Scenario, SensorParams,
                              SgoParams)
from sgo_drake.systems.disturbances import max_rate
from sgo_drake.systems.pdt_observer import residual_radius

DESCENT_TIME = {"moon": 1.1, "mars": 0.73}


def _run(params=SgoParams(), target="moon", disturbance="d2", t_final=None, plant="reduced",
         controller="pdtrc", omega0=None, log_period=1e-3, start="equilibrium"):
    scenario = Scenario(target=target, t_final=t_final or DESCENT_TIME[target], start=start,
                        disturbance=DisturbanceParams(kind=disturbance))
    cl = build_descent(params, scenario, controller, plant, log_period=log_period)
    if omega0 is not None:
        cl.initial_state = dataclasses.replace(cl.initial_state, omega=omega0)
    result = simulate(cl)
    return result, descent_metrics(result, params)


@pytest.mark.parametrize("target", ["moon", "mars"])
@pytest.mark.parametrize("disturbance", ["d1", "d2"])
def test_observer_error_within_004_after_To_and_near_residual_radius(target, disturbance):
    """Paper Fig. 3: |d_hat - d| <= 0.04 for t >= T_o; R-6 predicts the bound."""
    params = SgoParams()
    _, m = _run(params, target, disturbance)
    measured = m["observer_error_max_after_To"]
    assert measured <= 0.04
    predicted = residual_radius(params.observer, max_rate(disturbance))
    assert 0.85 * predicted <= measured <= 1.02 * predicted


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_d2_force_and_velocity_errors_after_Tp_meet_the_paper(target):
    """Paper Figs. 6-7: after T_p, force error < 1 N and velocity error < 3e-3 m/s."""
    result, m = _run(target=target, disturbance="d2")
    assert m["force_error_max_after_Tp"] < 1.0
    assert m["velocity_error_max_after_Tp"] < 3e-3
    assert m["torque_saturated_s"] == 0.0
    # the reference really is followed: the load descends at a_r
    a_r = Scenario(target=target).a_r
    t = result.t
    assert result["x2_dot"][-1] == pytest.approx(-a_r * t[-1], rel=1e-3)


@pytest.mark.parametrize("w0", [0.5, 5.0, 50.0, 500.0, 5000.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_predefined_time_property_without_torque_limits(w0, sign):
    """Errors over four orders of magnitude, both signs: |omega_tilde| < eta_bl within T_p
    and stays there; the settling time stays bounded as the error grows."""
    params = SgoParams(sensors=SensorParams(saturate_torque=False))
    result, m = _run(params, disturbance="d2", t_final=0.1, omega0=sign * w0, log_period=1e-4)
    T_p, eta = params.descent.T_p, params.descent.eta_bl
    entered = settling_time(result.t, result["omega_error"], eta)
    assert entered < T_p
    assert m["omega_error_max_after_Tp"] < eta


def test_settling_time_saturates_with_initial_error():
    """Measured: 3.5 ms at 0.5 rad/s, 23 ms at 5000 rad/s: bounded, not growing as w0 does."""
    params = SgoParams(sensors=SensorParams(saturate_torque=False))
    times = []
    for w0 in (0.5, 50.0, 5000.0):
        result, _ = _run(params, disturbance="none", t_final=0.06, omega0=-w0, log_period=1e-4)
        times.append(settling_time(result.t, result["omega_error"], params.descent.eta_bl))
    assert times[0] < times[1] < times[2] < params.descent.T_p
    assert times[2] / times[1] < 2.0  # 100x the error, well under 2x the time


def test_torque_limits_break_the_predefined_time_for_large_errors():
    """With tau in [0, 240] N m, a drum hoisting 5 rad/s too fast can only be slowed by
    gravity (tau = 0): about 0.1 s, twice T_p. The metrics report the saturation."""
    params = SgoParams()
    result, m = _run(params, disturbance="none", t_final=0.3, omega0=5.0, log_period=1e-4)
    entered = settling_time(result.t, result["omega_error"], params.descent.eta_bl)
    assert entered > params.descent.T_p
    # free deceleration under gravity alone: w0 / (M g r / J)
    rig = params.rig
    expected = 5.0 / (rig.M * rig.g * rig.r / rig.J)
    assert entered == pytest.approx(expected, rel=0.5)
    assert m["torque_saturated_s"] > 0.5 * expected
    assert np.min(result["tau"]) >= params.limits.tau_min


def test_strict_law_chatters_and_the_boundary_layer_removes_it():
    """Eq. (20) switches k sgn(w) every sample; eq. (22) is linear inside the layer.

    Both run as sampled controllers at 10 kHz (an error-controlled integrator would chase
    the strict law's discontinuity with ever smaller steps). The strict law still keeps
    the speed error inside the layer, but its chattering torque shakes the load-cell
    force by about +-2 k M R / J (hundreds of N)."""
    counts, variation, metrics = {}, {}, {}
    for law in ("strict", "boundary_layer"):
        params = SgoParams(descent=DescentControllerParams(law=law),
                           sensors=SensorParams(sample_period=1e-4))
        result, m = _run(params, disturbance="d1", t_final=0.2, log_period=1e-4)
        after = result.after(params.descent.T_p)
        counts[law] = sign_changes(np.diff(result["tau"][after]))
        variation[law], metrics[law] = m["tau_total_variation"], m
        assert m["omega_error_max_after_Tp"] < params.descent.eta_bl
    samples = int(0.15 / 1e-4)
    assert counts["strict"] > 0.9 * samples  # reverses at nearly every sample
    assert counts["boundary_layer"] < 10
    assert variation["strict"] > 1000 * variation["boundary_layer"]
    assert metrics["strict"]["force_error_max_after_Tp"] > 50.0
    assert metrics["boundary_layer"]["force_error_max_after_Tp"] < 1.0


def test_full_plant_descent_from_equilibrium_tracks():
    result, m = _run(plant="full", disturbance="d2")
    assert m["force_error_max_after_Tp"] < 1.0
    assert m["velocity_error_max_after_Tp"] < 3e-3
    # the PAM stays near x_p0: the load follows the drum
    assert np.max(np.abs(result["x1"] - result["x2"])) < 1e-3


def test_full_plant_pam_load_mode_rings_after_release_from_a_1g_hang():
    """Released from a 1 g hang the force must drop by M a_r; the PAM-load mode (about
    3 Hz, zeta about 0.35, docs/model.md R-4) rings in the load-cell force."""
    params = SgoParams()
    result, m = _run(params, plant="full", disturbance="none", start="hang", t_final=1.0)
    M, a_r = params.rig.M, Scenario().a_r
    assert m["force_error_max"] == pytest.approx(M * a_r, rel=1e-6)  # at release
    err, t = result["force_error"], result.t
    crossings = t[1:][np.sign(err[1:]) != np.sign(err[:-1])]
    period = 2 * np.mean(np.diff(crossings[:5]))
    # hand-derived: load mass M on the PAM spring K_a, damper K_b (drum held by the loop)
    from sgo_drake.params import operating_point
    op = operating_point(params, a_r)
    wn = np.sqrt(op.K_a / M)
    zeta = op.K_b / (2 * np.sqrt(op.K_a * M))
    assert period == pytest.approx(2 * np.pi / (wn * np.sqrt(1 - zeta**2)), rel=0.05)
    # successive extrema decay by exp(-pi zeta / sqrt(1 - zeta^2)) per half period
    peaks = [np.max(np.abs(err[(t >= a) & (t < b)])) for a, b in zip(crossings[:3],
                                                                      crossings[1:4])]
    ratio = peaks[1] / peaks[0]
    assert ratio == pytest.approx(np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)), rel=0.15)


def test_linearized_pdtrc_loop_has_the_hand_derived_poles():
    """Inside the boundary layer and with e = 0 the loop is linear: on the reduced plant
    J w_dot = -(K_bl + c_r) w - d_hat_err and d_hat_dot = -(G / eps_o) e (d_ap equals the
    true d whatever the state, so the observer decouples): poles -(K_bl + c_r)/J, -G/eps_o,
    and 0 for the position x1."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import FirstOrderTaylorApproximation

    params = SgoParams()
    loop = build_descent(params, Scenario(t_final=0.5), "pdtrc", "reduced")
    ctx = loop.create_context()
    sim = Simulator(loop.diagram, ctx)
    ctx.SetAccuracy(1e-8)
    sim.AdvanceTo(0.5)  # a snapshot on the ramp, inside the layer
    A = FirstOrderTaylorApproximation(loop.diagram, ctx).A()
    poles = np.sort(np.linalg.eigvals(A).real)

    rig, c, o = params.rig, params.descent, params.observer
    dl = c.delta
    K_bl = c.c_p * (c.alpha * c.lam**(1 - dl / 2) * c.eta_bl**(-dl)
                    + c.beta * c.lam**(1 + dl / 2) * c.eta_bl**dl) + c.k / c.eta_bl
    G = np.pi / (2 * o.delta_o * o.T_o) * (1 / o.eps_o + o.eps_o)
    expected = np.sort([-(K_bl + rig.c_r) / rig.J, -G / o.eps_o, 0.0])
    np.testing.assert_allclose(poles, expected, rtol=0.01, atol=1e-9)
    assert expected[1] == pytest.approx(-815.8, abs=0.5)
    assert expected[0] == pytest.approx(-1138.8, abs=0.5)
