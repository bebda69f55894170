"""The landing closed loop from touchdown (paper Section 4.2, Figs. 8-9) and its metrics."""

import dataclasses
import math

import numpy as np
import pytest

from sgo_drake.analysis.landing_metrics import find_touchdown, landing_metrics
from sgo_drake.analysis.simulate import SimulationResult, simulate
from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.controllers import (LANDING_CONTROLLERS, ControllerConfig,
                                            ControllerPorts)
from sgo_drake.diagrams.landing import build_landing, touchdown_state
from sgo_drake.diagrams.signals import SIGNAL_UNITS
from sgo_drake.params import (ActuatorLimits, LandingControllerParams, PamParams, Scenario,
                              SensorParams, SgoParams, operating_point)
from sgo_drake.systems.pdt_landing_pam_controller import static_sag

TARGETS = ("moon", "mars")
T_RUN = 0.8  # s: T_d = 0.6 s plus margin


def _run(params=SgoParams(), target="moon", t_final=T_RUN, **kw):
    closed_loop = build_landing(params, Scenario(target=target, t_final=t_final), **kw)
    result = simulate(closed_loop)
    return closed_loop, result, landing_metrics(result, params)


@pytest.fixture(scope="module")
def pdt_runs():
    """The paper's landing (impedance + PdT PAM law), Moon and Mars, run once."""
    return {target: _run(target=target) for target in TARGETS}


# -- the start at touchdown ------------------------------------------------------------


@pytest.mark.parametrize("target", TARGETS)
def test_run_starts_at_touchdown_with_the_pam_at_its_operating_point(pdt_runs, target):
    closed_loop, result, m = pdt_runs[target]
    assert isinstance(closed_loop, ClosedLoop) and closed_loop.phase == "landing"
    a_r = Scenario(target=target).a_r
    v_td = math.sqrt(2 * a_r * 1.0)  # 1.807 m/s Moon, 2.729 m/s Mars
    s = closed_loop.initial_state
    assert (s.x1, s.x2) == (0.0, 0.0)
    assert s.x2_dot == pytest.approx(-v_td) and s.omega * 0.08 == pytest.approx(-v_td)
    op = operating_point(SgoParams(), a_r)
    assert s.u == pytest.approx(op.u0)
    assert result["x_p"][0] == pytest.approx(0.25)
    assert result["d_hat"][0] == 0.0 and np.all(result["phase"] == 1.0)
    # At the touchdown instant itself (x2 = 0) the support does not push yet, and neither
    # does the PdT law's model of it (Fbar_g = 0): s2 = -v_td asks for u_max, F_p jumps to
    # f_y(x_p0, 0, u_max). An instant later the law sees Fbar_g = c_l v_td and comes back
    # near u0. The metrics count from the first sample after touchdown.
    assert result["u_command"][0] == 6.0 and result["F_g"][0] == 0.0
    assert result["u_command"][1] < 4.5 and result["F_g"][1] > 2000.0
    assert m["touchdown_time"] == 0.0
    assert m["touchdown_speed"] == pytest.approx(v_td, rel=1e-12)
    for name in closed_loop.signal_names:
        assert name in SIGNAL_UNITS, f"{name} has no unit"


# -- the paper's objectives (docs/model.md section 4.4) --------------------------------


@pytest.mark.parametrize("target", TARGETS)
def test_pdt_landing_meets_the_objectives_within_Td(pdt_runs, target):
    """Measured: compression 39.5 mm (Moon), 60.6 mm (Mars); after T_d speeds 2.3e-3 and
    3.4e-3 m/s, force errors 0.70 and 1.01 N."""
    params = SgoParams()
    _, result, m = pdt_runs[target]
    specs = params.specs
    assert m["max_compression"] < specs.stroke and not m["stroke_exceeded"]
    assert m["max_compression"] == pytest.approx({"moon": 0.0395, "mars": 0.0606}[target],
                                                 rel=0.05)
    assert m["landing_velocity_max_after_Td"] <= specs.eps_v
    assert m["landing_force_error_max_after_Td"] <= specs.eps_F
    assert m["meets_specs_after_Td"]
    # it settles at the static sag where the support carries M a_r
    a_r = Scenario(target=target).a_r
    x2_star = static_sag(params.rig, params.support, a_r)
    assert result["x2"][-1] == pytest.approx(x2_star, rel=0.02)


@pytest.mark.parametrize("target", TARGETS)
def test_impedance_law_keeps_the_pam_in_its_valid_range_without_saturating(pdt_runs, target):
    _, result, m = pdt_runs[target]
    pam = SgoParams().pam
    assert pam.valid_length_min <= m["pam_length_min"] < m["pam_length_max"] <= \
        pam.valid_length_max
    assert np.all((result["x_p"] >= pam.valid_length_min)
                  & (result["x_p"] <= pam.valid_length_max))
    assert not m["pam_left_valid_range"]
    assert m["pressure_saturated_s"] == 0.0 and m["torque_saturated_s"] == 0.0
    after = result.t > 0  # see the start test for the instant of touchdown itself
    assert np.max(result["u_command"][after]) < 6.0 and np.min(result["tau"]) > 0.0


def test_soft_impedance_leaves_the_valid_range_and_saturates_and_the_metrics_say_so():
    """k_p = 100 1/s^2, k_v = 20 1/s: the drum lags the load by centimetres; the PAM leaves
    its fit's range, the PdT law pins the pressure at its limits, the torque saturates."""
    params = SgoParams(landing=LandingControllerParams(k_p=100.0, k_v=20.0))
    _, result, m = _run(params, "moon", t_final=0.5)
    pam = params.pam
    assert m["pam_left_valid_range"]
    assert m["pam_length_min"] < pam.valid_length_min or m["pam_length_max"] > \
        pam.valid_length_max
    assert m["pam_length_min"] == pytest.approx(np.min(result["x_p"][result.t > 0]))
    assert m["pressure_saturated_s"] > 0.1 and m["torque_saturated_s"] > 0.01
    lim = params.limits
    assert np.all((result["u_command"] >= lim.u_min) & (result["u_command"] <= lim.u_max))
    assert np.all((result["tau"] >= lim.tau_min) & (result["tau"] <= lim.tau_max))
    assert not m["meets_specs_after_Td"] or math.isnan(m["landing_velocity_max_after_Td"])


def test_low_pressure_limit_saturates_the_pdt_law_briefly():
    params = SgoParams(limits=ActuatorLimits(u_max=4.0))
    _, result, m = _run(params, "moon", t_final=0.4)
    assert np.max(result["u_command"]) == pytest.approx(4.0, abs=1e-12)
    assert 0.005 < m["pressure_saturated_s"] < 0.2
    assert not m["pam_left_valid_range"]


@pytest.mark.parametrize("target", TARGETS)
def test_printed_surface_leaves_the_force_error_M_a_r(target):
    """R-14: with s2 = x2_dot + gamma x2 the rest is x2 = 0 where the PAM carries M g."""
    params = SgoParams(landing=LandingControllerParams(shifted_surface=False))
    _, result, m = _run(params, target, t_final=1.2)
    M_a_r = params.rig.M * Scenario(target=target).a_r  # 73.5 N Moon, 167.58 N Mars
    late = result.t > 1.0
    residual = result["F_p"][late] - result["F_ref"][late]
    assert residual == pytest.approx(np.full(residual.size, M_a_r), rel=0.01)
    assert m["landing_force_error_max_after_Td"] == pytest.approx(M_a_r, rel=0.06)
    assert m["landing_force_error_max_after_Td"] > params.specs.eps_F
    assert abs(result["x2"][-1]) < 1e-4  # rests at the contact point, not the sag


# -- PAM laws compared -----------------------------------------------------------------


def test_force_tracking_law_keeps_the_force_while_the_pdt_law_buffers(pdt_runs):
    """Measured (Moon): force tracking |F_p - F_s| < 1e-6 N, compression 37.7 mm; the PdT
    law 119.8 N peak (it pulls the load up), compression 39.5 mm; constant u0 239 N."""
    _, _, m_track = _run(target="moon", pam_law="force_tracking")
    _, _, m_pdt = pdt_runs["moon"]
    _, _, m_const = _run(target="moon", pam_law="constant")
    assert m_track["landing_force_error_max"] < 1.0
    assert m_pdt["landing_force_error_max"] > 100.0
    assert m_const["landing_force_error_max"] > 200.0
    for m in (m_track, m_const):
        assert m["meets_specs_after_Td"] and m["max_compression"] < 0.045


# -- the baselines ---------------------------------------------------------------------


@pytest.mark.parametrize("controller", ["ofmpc", "ffpid"])
@pytest.mark.parametrize("target", TARGETS)
def test_baselines_land_within_the_stroke_and_meet_the_objectives(controller, target):
    """Measured peak force errors: OF-MPC 13.1 N (Moon), 12.1 N (Mars); FF-PID 36.8 N and
    53.6 N (over eps_F: its integral force loop lags the support's impact)."""
    closed_loop, result, m = _run(target=target, controller=controller)
    assert m["max_compression"] < 0.08 and not m["pam_left_valid_range"]
    assert m["meets_specs_after_Td"]
    if controller == "ofmpc":
        assert m["landing_force_error_max"] <= 30.0
        assert result["qp_failures"][-1] == 0
    else:
        assert 30.0 < m["landing_force_error_max"] < 60.0
    assert m["pressure_saturated_s"] == 0.0 and m["torque_saturated_s"] == 0.0


def test_with_a_valve_lag_the_landing_mpc_models_it_and_still_lands():
    """pam.pressure_time_constant = 30 ms (docs/model.md section 2.4). Measured (Moon): OF-MPC,
    whose model carries the lag, 7.9 N; PdTRC 201 N; both meet the specs after T_d."""
    params = SgoParams(pam=dataclasses.replace(PamParams(), pressure_time_constant=0.03))
    closed_loop, _, m_mpc = _run(params, "moon", controller="ofmpc")
    assert closed_loop.systems["controller"].n == 7
    _, _, m_pdt = _run(params, "moon")
    assert m_mpc["landing_force_error_max"] < 30.0 < m_pdt["landing_force_error_max"]
    assert m_mpc["meets_specs_after_Td"] and m_pdt["meets_specs_after_Td"]


def test_sampled_controllers_hold_both_commands_from_the_first_sample():
    params = SgoParams(sensors=SensorParams(sample_period=5e-4))
    closed_loop, result, _ = _run(params, "moon", t_final=0.01, log_period=1e-4)
    assert {"torque_hold", "pressure_hold"} <= set(closed_loop.systems)
    u = result["u_command"]
    assert u[0] == pytest.approx(operating_point(params, Scenario().a_r).u0)
    # piecewise constant over each 0.5 ms period (5 log samples)
    assert np.all(u[1:5] == u[1]) and np.all(u[6:10] == u[6]) and u[1] != u[6]


# -- errors and the registry -----------------------------------------------------------


def test_bad_arguments_raise():
    params, scenario = SgoParams(), Scenario()
    with pytest.raises(ValueError, match="controller"):
        build_landing(params, scenario, controller="lqr")
    with pytest.raises(ValueError, match="pam_law"):
        build_landing(params, scenario, pam_law="bang_bang")
    with pytest.raises(ValueError, match="plant"):
        build_landing(params, scenario, plant="reduced")
    with pytest.raises(ValueError, match="pam_law"):
        build_landing(params, scenario, controller="ffpid", pam_law="constant")
    assert {"pdtrc", "ofmpc", "ffpid"} <= set(LANDING_CONTROLLERS)
    with pytest.raises(ValueError, match="already registered"):
        class Again(ControllerConfig, phase="landing", name="pdtrc"):
            pass


def test_a_registered_controller_is_selectable_by_name():
    from pydrake.systems.primitives import ConstantVectorSource

    class HoldStill(ControllerConfig, phase="landing", name="test_hold_still"):
        def add(self, ci):
            tau = ci.builder.AddSystem(
                ConstantVectorSource([ci.params.rig.r * ci.operating_point.F_s]))
            u = ci.builder.AddSystem(ConstantVectorSource([ci.operating_point.u0]))
            return ControllerPorts(tau_command=tau.get_output_port(),
                                   pressure_command=u.get_output_port())

    try:
        _, result, m = _run(target="moon", t_final=0.05, controller="test_hold_still")
        assert np.all(result["tau"] == pytest.approx(0.08 * 367.5))
        assert m["max_compression"] > 0.0
    finally:
        del LANDING_CONTROLLERS["test_hold_still"]


# -- landing_metrics on a hand-made result ----------------------------------------------


def _synthetic(t, **signals):
    return SimulationResult(signals={"t": t, **signals}, units={},
                            info=dict(target="moon", wall_time_s=0.0, realtime_factor=1.0))


def test_landing_metrics_by_hand():
    params = SgoParams()
    F_s = 367.5
    t = np.linspace(0.0, 1.0, 1001)  # 1 ms samples
    a, h = 9.8 / 6, 0.3
    t_td = math.sqrt(2 * h / a)  # 0.6060 s, between samples
    x2 = np.where(t < t_td, h - a * t**2 / 2, -0.09 * np.sin(np.pi * (t - t_td) / 0.4))
    x2_dot = np.where(t < t_td, -a * t, -0.09 * np.pi / 0.4 * np.cos(np.pi * (t - t_td) / 0.4))
    x1, x1_dot = x2 + 0.03 * (t > 0.9), x2_dot.copy()
    F_p = F_s + np.where(t > t_td, 50.0 * np.exp(-(t - t_td) / 0.01), 0.0)
    u = np.where((t > 0.7) & (t <= 0.75), 6.0, 3.5)
    tau = np.where((t > 0.65) & (t <= 0.7), 250.0, 30.0)
    r = _synthetic(t, x1=x1, x1_dot=x1_dot, x2=x2, x2_dot=x2_dot, F_p=F_p,
                   F_g=np.maximum(0, -15000 * x2), u_command=u, tau_command=tau)
    assert find_touchdown(r) == pytest.approx(t_td, abs=1e-9)  # the parabola, exactly
    m = landing_metrics(r, params)
    assert m["touchdown_time"] == pytest.approx(t_td, abs=1e-9)
    assert m["touchdown_speed"] == pytest.approx(a * t_td, rel=1e-9)
    assert m["max_compression"] == pytest.approx(0.09, rel=1e-4)
    assert m["stroke_exceeded"] and m["max_compression"] > params.specs.stroke
    k = np.searchsorted(t, t_td)  # first sample after touchdown
    assert m["landing_force_error_max"] == pytest.approx(50 * math.exp(-(t[k] - t_td) / 0.01))
    late = t >= t_td + params.landing.T_d
    assert m["landing_force_error_max_after_Td"] == 0.0 or np.all(late == False)  # noqa: E712
    assert m["pressure_saturated_s"] == pytest.approx(0.05, abs=1.5e-3)
    assert m["torque_saturated_s"] == pytest.approx(0.05, abs=1.5e-3)
    assert m["peak_support_force"] == pytest.approx(15000 * 0.09, rel=1e-4)
    # x_p from x1 - x2 when x_p is not logged: 0.03 m over x_p0 after 0.9 s
    assert m["pam_length_max"] == pytest.approx(0.28) and m["pam_length_min"] == 0.25
    assert m["pam_left_valid_range"]
    # a run that starts on the support touched down at its first sample
    r2 = _synthetic(t[k:] - t[k], **{n: r[n][k:] for n in r.names if n != "t"})
    assert find_touchdown(r2) == 0.0
    with pytest.raises(ValueError, match="never touches down"):
        landing_metrics(_synthetic(t, **{**{n: r[n] for n in r.names if n != "t"},
                                         "x2": np.full(t.size, 0.5)}), params)


def test_landing_metrics_respect_a_given_touchdown_time_and_other_pam_ranges():
    params = SgoParams(pam=dataclasses.replace(PamParams(), valid_length_max=0.29))
    t = np.linspace(0, 0.2, 201)
    zeros = np.zeros_like(t)
    r = _synthetic(t, x1=zeros + 0.03, x1_dot=zeros, x2=zeros - 0.001, x2_dot=zeros,
                   F_p=zeros + 367.5, F_g=zeros, u_command=zeros + 3.5,
                   tau_command=zeros + 30.0)
    m = landing_metrics(r, params, touchdown_time=0.1)
    assert m["touchdown_time"] == 0.1 and not m["pam_left_valid_range"]
    assert m["landing_force_error_max"] < 1e-12
    assert math.isnan(m["landing_velocity_max_after_Td"])


def test_touchdown_state_by_hand():
    s = touchdown_state(SgoParams(), 0.38 * 9.8, 1.0)
    v = math.sqrt(2 * 0.38 * 9.8)
    assert (s.x1, s.x2, s.x2_dot, s.omega) == pytest.approx((0.0, 0.0, -v, -v / 0.08))
    assert s.tau == pytest.approx(0.08 * 45 * 9.8 * 0.62 + 0.05 / 0.08 * (-v))


def test_a_landing_run_can_start_at_rest_on_the_support_and_stays_there():
    from sgo_drake.diagrams.descent import build_descent
    from sgo_drake.scenarios import resolve_run

    config = resolve_run("landing-moon", t_final=0.3, overrides=["scenario.start=rest"])
    loop = build_landing(config.params, config.scenario)
    x2_star = -config.params.rig.M * config.scenario.a_r / config.params.support.k_l
    assert loop.initial_state.x2 == pytest.approx(x2_star)
    result = simulate(loop)
    assert np.max(np.abs(result["x2"] - x2_star)) < 1e-9  # an equilibrium: nothing moves
    assert np.max(np.abs(result["F_p"] - result["F_ref"])) < 1e-6
    with pytest.raises(ValueError, match="scenario.start = 'rest' is invalid for a descent"):
        build_descent(config.params, config.scenario)
    hang = dataclasses.replace(config.scenario, start="hang")
    with pytest.raises(ValueError, match="scenario.start = 'hang' is invalid for a landing"):
        build_landing(config.params, hang)
