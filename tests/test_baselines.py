"""The paper's baselines FF-PID and OF-MPC in the descent closed loop (paper Section 4,
Figs. 4-7), against PdTRC, on the reduced plant (paper eq. 7)."""

import dataclasses

import numpy as np
import pytest

from sgo_drake.analysis.metrics import descent_metrics
from sgo_drake.analysis.simulate import simulate
from sgo_drake.diagrams.controllers import DESCENT_CONTROLLERS
from sgo_drake.diagrams.descent import build_descent
from sgo_drake.params import (ActuatorLimits, DisturbanceParams, FfPidParams, OfMpcParams,
                              Scenario, SgoParams)

#: Descent durations of the hand simulation (docs/model.md section 8.3): Moon 1.107 s, Mars 0.733 s.
DESCENT_TIME = {"moon": 1.1, "mars": 0.73}


def run(params, controller, target="moon", disturbance="none", t_final=0.3, omega0=None):
    closed_loop = build_descent(params, Scenario(target=target, t_final=t_final,
                                                 disturbance=DisturbanceParams(kind=disturbance)),
                                controller, "reduced")
    if omega0 is not None:  # start off the reference: an initial speed error
        closed_loop.initial_state = dataclasses.replace(closed_loop.initial_state, omega=omega0)
    result = simulate(closed_loop)
    return result, descent_metrics(result, params)


def test_both_baselines_are_registered():
    assert {"pdtrc", "ffpid", "ofmpc"} <= set(DESCENT_CONTROLLERS)


def test_adders_read_the_baseline_fields():
    params = SgoParams(ofmpc=OfMpcParams(horizon=7),
                                 ffpid=FfPidParams(bandwidth_scale=0.5))
    scenario = Scenario(t_final=0.01)
    mpc = build_descent(params, scenario, "ofmpc").systems["controller"]
    assert mpc.horizon == 7 and mpc.prog.num_vars() == 7
    pid = build_descent(params, scenario, "ffpid").systems["controller"]
    assert pid.ffpid.bandwidth_scale == 0.5
    default = build_descent(SgoParams(), scenario, "ffpid").systems["controller"]
    assert pid.kp < default.kp


# -- no disturbance, nominal model: vanishing tracking error ----------------------------


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_ffpid_tracks_exactly_without_disturbance(target):
    """The nominal feedforward is the exact inverse of the reduced model: w stays 0."""
    _, m = run(SgoParams(), "ffpid", target)
    assert m["force_error_max"] < 1e-6  # measured 2e-11 N
    assert m["velocity_error_max_after_Tp"] < 1e-9  # measured 4e-16 m/s


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_ofmpc_tracks_without_disturbance_up_to_the_hold_ripple(target):
    """Between samples the held torque cannot follow the friction torque c_r omega, which
    changes by c_r |omega_ref_dot| h per period: a force ripple of amplitude
    M R c_r |omega_ref_dot| h / (2 J) (3.6 mN Moon, 8.3 mN Mars). Nothing else remains."""
    params = SgoParams()
    rig, h = params.rig, OfMpcParams().period
    result, m = run(params, "ofmpc", target)
    omega_ref_dot = Scenario(target=target).a_r / rig.R
    ripple = rig.M * rig.R * rig.c_r * omega_ref_dot * h / (2 * rig.J)
    assert 0.9 * ripple < m["force_error_max_after_Tp"] < 1.1 * ripple
    assert m["force_error_max"] < 1.1 * ripple
    assert m["velocity_error_max_after_Tp"] < 1e-8  # measured 6e-11 m/s at the samples' ends
    assert result["qp_failures"][-1] == 0


# -- torque limits ---------------------------------------------------------------------

TIGHT = ActuatorLimits(tau_min=5.0, tau_max=45.0)  # the descent needs about 25 N m


@pytest.mark.parametrize("omega0, bound", [(-2.0, "tau_max"), (2.0, "tau_min")])
def test_ofmpc_command_stays_within_the_torque_limits_and_reaches_them(omega0, bound):
    """A 2 rad/s initial speed error asks for hundreds of N m; the QP's bounds hold."""
    params = SgoParams(limits=TIGHT)
    result, m = run(params, "ofmpc", "moon", "d2", t_final=0.3, omega0=omega0)
    tau = result["tau_command"]
    assert np.all(tau >= TIGHT.tau_min - 1e-6) and np.all(tau <= TIGHT.tau_max + 1e-6)
    limit = getattr(TIGHT, bound)
    assert np.min(np.abs(tau - limit)) < 1e-6  # the limit was reached
    assert np.count_nonzero(np.abs(tau - limit) < 1e-6) >= 2  # ... and held, not grazed
    assert m["torque_saturated_s"] == 0.0  # the builder's Saturation never had to act
    assert result["qp_failures"][-1] == 0
    # it recovers: after 0.1 s only the d2 hold error is left
    assert np.max(np.abs(result["force_error"][result.t > 0.1])) < 0.5


@pytest.mark.parametrize("omega0", [-2.0, 2.0])
def test_ffpid_back_calculation_prevents_windup_at_the_torque_limits(omega0):
    """Same start as above. With back-calculation the PI leaves the limits with a small
    overshoot; without anti-windup the integrator (K_i = 3.4e5 N m/rad) winds up and the
    saturated loop keeps oscillating between the limits."""
    params = SgoParams(limits=TIGHT)
    result, m = run(params, "ffpid", "moon", "d2", t_final=0.3, omega0=omega0)
    w = result["omega_error"]
    overshoot = np.max(np.abs(w[np.sign(w) == -np.sign(omega0)]), initial=0.0)
    assert overshoot < 0.05 * abs(omega0)  # measured 0.017-0.019 rad/s
    assert np.max(np.abs(result["force_error"][result.t > 0.1])) < 0.05  # measured 0.018 N
    assert m["torque_saturated_s"] < 0.06  # measured 0.049-0.053 s

    wound = SgoParams(limits=TIGHT, ffpid=FfPidParams(anti_windup="none"))
    result_w, m_w = run(wound, "ffpid", "moon", "d2", t_final=0.3, omega0=omega0)
    assert np.max(np.abs(result_w["force_error"][result_w.t > 0.1])) > 20.0  # measured 150 N
    assert m_w["torque_saturated_s"] > 0.25


# -- paper Figs. 4-7: Moon and Mars, d1 and d2 -------------------------------------------

FIGURE_CASES = [(t, d) for t in ("moon", "mars") for d in ("d1", "d2")]


@pytest.fixture(scope="module")
def figure_runs():
    """Every controller on every Figs. 4-7 case over the whole descent, run once."""
    runs = {}
    params = SgoParams()
    for target, dist in FIGURE_CASES:
        for controller in ("pdtrc", "ffpid", "ofmpc"):
            runs[target, dist, controller] = run(params, controller, target, dist,
                                                 t_final=DESCENT_TIME[target])
    return runs


@pytest.mark.slow
@pytest.mark.parametrize("target, dist", FIGURE_CASES)
def test_pdtrc_beats_ffpid_after_Tp(figure_runs, target, dist):
    """Paper Figs. 4-7: PdTRC's force and velocity errors after T_p are below FF-PID's.

    With FF-PID at PdTRC's bandwidth the margin is modest (about x1.4: the PdTDO adds a
    second fast root), not the paper's x10 or more."""
    _, pdt = figure_runs[target, dist, "pdtrc"]
    _, pid = figure_runs[target, dist, "ffpid"]
    assert pdt["force_error_max_after_Tp"] < pid["force_error_max_after_Tp"]
    assert pdt["velocity_error_max_after_Tp"] < pid["velocity_error_max_after_Tp"]


@pytest.mark.slow
@pytest.mark.parametrize("target, dist", FIGURE_CASES)
def test_every_controller_keeps_the_force_error_within_20_N(figure_runs, target, dist):
    """Paper Figs. 4-7: all three within 20 N over the whole descent."""
    for controller in ("pdtrc", "ffpid", "ofmpc"):
        result, m = figure_runs[target, dist, controller]
        assert m["force_error_max"] < 20.0, controller
    mpc_result, _ = figure_runs[target, dist, "ofmpc"]
    assert mpc_result["qp_failures"][-1] == 0


def test_baseline_params_round_trip_through_yaml():
    from sgo_drake.params import dump_yaml, load_yaml

    for value in (FfPidParams(rule="pdtrc_poles", bandwidth_scale=0.8),
                  OfMpcParams(horizon=7, solver="osqp", torque_rate_weight=1e-7)):
        assert load_yaml(type(value), data=dump_yaml(value)) == value
