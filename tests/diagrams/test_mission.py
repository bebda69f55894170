"""The drop mission: descent from rest at h, the touchdown witness, and the landing."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from sgo_drake.analysis.landing_metrics import landing_metrics
from sgo_drake.analysis.simulate import copy_simulator_config, simulate
from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.landing import build_landing
from sgo_drake.diagrams.mission import build_mission, touchdown_time
from sgo_drake.diagrams.signals import SIGNAL_UNITS
from sgo_drake.params import Scenario, SgoParams, operating_point

AFTER = 0.7  # s simulated after touchdown (T_d = 0.6 s plus margin)


def t_touch(target, h=1.0):
    return math.sqrt(2 * h / Scenario(target=target).a_r)  # 1.1066 s Moon, 0.7328 s Mars


def _mission(target="moon", controller="pdtrc", t_after=AFTER, **kw):
    params = SgoParams()
    scenario = Scenario(target=target, t_final=t_touch(target) + t_after)
    closed_loop = build_mission(params, scenario, controller=controller, **kw)
    result = simulate(closed_loop)  # sets the context accuracy the witness needs
    return closed_loop, result, landing_metrics(result, params)


@pytest.fixture(scope="module")
def moon_pdtrc():
    return _mission("moon")


def _check_single_switch_at_touchdown(result, m, target):
    T = t_touch(target)
    phase = result["phase"]
    assert set(np.unique(phase)) == {0.0, 1.0}
    assert np.count_nonzero(np.diff(phase)) == 1 and phase[0] == 0.0 and phase[-1] == 1.0
    first = result.t[np.argmax(phase > 0.5)]  # first logged sample in the landing phase
    assert T < first <= T + 1e-3 + 1e-12
    assert m["touchdown_time"] == pytest.approx(T, abs=1e-3)
    v_td = math.sqrt(2 * Scenario(target=target).a_r * 1.0)
    assert m["touchdown_speed"] == pytest.approx(v_td, rel=5e-3)


def _check_routing(result, u0):
    """The routed commands are the descent law's before the switch, the landing law's after,
    at every logged sample."""
    descent = result["phase"] < 0.5
    landing = ~descent
    assert np.array_equal(result["tau_command"][descent], result["tau_descent"][descent])
    assert np.array_equal(result["tau_command"][landing], result["tau_landing"][landing])
    assert np.all(result["u_command"][descent] == u0)
    assert np.array_equal(result["u_command"][landing], result["u_landing"][landing])
    assert np.array_equal(result["u"], result["u_command"])  # ideal pressure (T_u = 0)
    # and the two laws really differ once landed (a discrete law's first landing command
    # shows one log sample later: a publish at t sees the state before t's update)
    k = np.argmax(landing) + 1
    assert abs(result["tau_landing"][k] - result["tau_descent"][k]) > 1.0


def test_moon_mission_switches_once_at_touchdown(moon_pdtrc):
    """Measured: touchdown 1.1065667 s (sqrt(2 h / a_r) = 1.1065667 s, 3e-9 s apart),
    1.80739 m/s."""
    closed_loop, result, m = moon_pdtrc
    assert isinstance(closed_loop, ClosedLoop) and closed_loop.phase == "mission"
    _check_single_switch_at_touchdown(result, m, "moon")
    assert m["touchdown_time"] == pytest.approx(t_touch("moon"), abs=1e-6)
    for name in closed_loop.signal_names:
        assert name in SIGNAL_UNITS, f"{name} has no unit"


def test_moon_mission_phase_and_active_controller_agree(moon_pdtrc):
    _, result, _ = moon_pdtrc
    _check_routing(result, operating_point(SgoParams(), Scenario().a_r).u0)


def test_moon_mission_descends_at_a_r_and_lands_like_the_landing_run(moon_pdtrc):
    params = SgoParams()
    _, result, m = moon_pdtrc
    descent = (result.t > params.descent.T_p) & (result["phase"] < 0.5)
    assert np.max(np.abs(result["F_p"][descent] - result["F_ref"][descent])) < 1e-3
    landing = build_landing(params, Scenario(target="moon", t_final=AFTER))
    m_land = landing_metrics(simulate(landing), params)
    for key in ("max_compression", "landing_force_error_max",
                "landing_force_error_max_after_Td", "landing_velocity_max_after_Td"):
        assert m[key] == pytest.approx(m_land[key], rel=0.02, abs=1e-4), key
    assert m["meets_specs_after_Td"] and not m["pam_left_valid_range"]


def test_witness_isolates_touchdown_with_the_default_simulator_config():
    """RK3, accuracy 1e-6, max step 1e-3 (the Scenario default): the supervisor's switch
    time is the x2 = 0 crossing of the free-fall parabola to about 3e-9 s."""
    params = SgoParams()
    scenario = Scenario(target="moon", t_final=1.2)
    closed_loop = build_mission(params, scenario)
    config = copy_simulator_config(scenario.simulator_config)
    assert (config.integration_scheme, config.accuracy, config.max_step_size) == (
        "runge_kutta3", 1e-6, 1e-3)
    context = closed_loop.create_context()
    simulator = Simulator(closed_loop.diagram, context)
    ApplySimulatorConfig(config, simulator)
    context.SetAccuracy(config.accuracy)  # as simulate() does
    simulator.Initialize()
    assert touchdown_time(closed_loop, context) is None
    simulator.AdvanceTo(t_touch("moon") + 2e-4)
    t_switch = touchdown_time(closed_loop, context)
    log = closed_loop.logger.FindLog(context)
    t = log.sample_times()
    names = closed_loop.signal_names
    x2 = log.data()[names.index("x2")]
    v2 = log.data()[names.index("x2_dot")]
    k = np.nonzero(x2 > 0)[0][-1]  # last sample above the support; constant a_r before it
    acc = (v2[k] - v2[k - 1]) / (t[k] - t[k - 1])
    s = np.roots([0.5 * acc, v2[k], x2[k]])
    crossing = t[k] + np.min(s[(s > 0) & (s < 1e-3)])
    assert abs(t_switch - crossing) < 1e-6
    assert abs(t_switch - t_touch("moon")) < 1e-6


@pytest.mark.parametrize("target", ["mars"])
def test_mars_mission_switches_at_its_touchdown_and_meets_the_objectives(target):
    closed_loop, result, m = _mission(target)
    _check_single_switch_at_touchdown(result, m, target)
    _check_routing(result, operating_point(SgoParams(), Scenario(target=target).a_r).u0)
    assert m["max_compression"] < 0.08 and m["meets_specs_after_Td"]


@pytest.mark.parametrize("controller", ["ofmpc", "ffpid"])
def test_baseline_missions_switch_once_and_route_their_own_laws(controller):
    """Measured (Moon): peak landing force error OF-MPC 19.2 N, FF-PID 37.0 N."""
    closed_loop, result, m = _mission("moon", controller)
    _check_single_switch_at_touchdown(result, m, "moon")
    _check_routing(result, operating_point(SgoParams(), Scenario().a_r).u0)
    assert m["meets_specs_after_Td"] and m["max_compression"] < 0.08
    if controller == "ofmpc":  # gated: the landing QP is solved after touchdown only
        descent = result["phase"] < 0.5
        assert np.all(result["qp_solve_time_landing"][descent] == 0.0)
        assert np.all(result["qp_solve_time_landing"][~descent][1:] > 0.0)
        assert result["qp_failures_landing"][-1] == 0
        assert m["landing_force_error_max"] <= 30.0


def test_separate_observers_give_the_same_landing():
    """share_observer=False: the descent PdTRC keeps its descent-form observer and the
    landing has its own load-cell one (both warm at touchdown)."""
    closed_loop, result, m = _mission("moon", share_observer=False, t_after=0.1)
    assert {"descent_observer", "landing_observer"} <= set(closed_loop.systems)
    assert closed_loop.systems["descent_observer"].form == "descent"
    assert closed_loop.systems["landing_observer"].form == "load_cell"
    assert m["max_compression"] == pytest.approx(0.0395, rel=0.02)
    assert np.all(np.isfinite(result["d_hat_landing"]))


def test_bad_arguments_raise():
    params, scenario = SgoParams(), Scenario()
    with pytest.raises(ValueError, match="plant"):
        build_mission(params, scenario, plant="reduced")
    with pytest.raises(ValueError, match="controller"):
        build_mission(params, scenario, controller="lqr")
    with pytest.raises(ValueError, match="pam_law"):
        build_mission(params, scenario, pam_law="bang_bang")
