"""Linear analysis of the landing phase and of the mission with its phase fixed."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal
from pydrake.systems.analysis import Simulator

from sgo_drake.analysis.landing_linear import (
    DEFAULT_PAM_BOUNDARY_LAYER,
    LANDING_CLOSED_INPUTS,
    LANDING_CLOSED_OUTPUTS,
    analyse_phase_loop,
    build_landing_analysis_loop,
    landing_rest_point,
    linearize_phase,
)
from sgo_drake.analysis.linear import (
    DiscreteStateError,
    LinearizationError,
    close_loop,
    trim,
)
from sgo_drake.diagrams.plant import PlantState, set_plant_state
from sgo_drake.params import operating_point
from sgo_drake.scenarios import resolve_run
from sgo_drake.systems.pdt_landing_pam_controller import boundary_layer_slope


@pytest.fixture(scope="module", params=["moon", "mars"])
def landing(request):
    config = resolve_run(f"landing-{request.param}")
    return config.params, config.scenario


@pytest.fixture(scope="module")
def moon():
    config = resolve_run("landing-moon")
    return config.params, config.scenario


def hand_poles(params, phi):
    """-gamma and -k(phi) (sliding dynamics), the impedance pair, the observer's -G/eps_o."""
    ld = params.landing
    impedance = np.roots([1.0, ld.k_v, ld.k_p])
    return np.sort(np.concatenate([[-ld.gamma, -boundary_layer_slope(ld, phi)], impedance,
                                   [-params.observer.gain / params.observer.eps_o]]).real)


def test_trim_finds_the_rest_at_the_static_sag(landing):
    params, scenario = landing
    rig, op = params.rig, operating_point(params, scenario.a_r)
    rest = landing_rest_point(params, scenario)
    x2_star = -rig.M * scenario.a_r / params.support.k_l  # -4.9 mm Moon, -11.17 mm Mars
    assert rest.x2 == pytest.approx(x2_star, abs=1e-12)
    assert abs(rest.values["force_error"]) < 1e-9
    assert rest.values["F_p"] == pytest.approx(op.F_s, rel=1e-12)
    assert rest.values["u_command"] == pytest.approx(op.u0, rel=1e-12)
    assert rest.values["tau"] == pytest.approx(rig.r * op.F_s + rig.drum_weight_torque,
                                               rel=1e-12)
    assert abs(rest.values["slack"]) < 1e-12
    assert rest.max_derivative < 1e-8


def test_trim_reaches_the_rest_from_a_guess_at_touchdown(moon):
    params, scenario = moon
    loop = build_landing_analysis_loop(params, scenario, outputs=("force_error",))
    ctx = loop.create_context()
    op = operating_point(params, scenario.a_r)
    set_plant_state(loop.plant, ctx, PlantState(x1=0.0, omega=-0.1, x2=0.0, x2_dot=-0.05,
                                                u=op.u0, tau=0.0))
    eq = trim(loop.diagram, ctx)
    x2 = loop.plant.load.GetMyContextFromRoot(eq).get_continuous_state_vector()[0]
    assert x2 == pytest.approx(-params.rig.M * scenario.a_r / params.support.k_l, rel=1e-9)


@pytest.mark.parametrize("phi", [DEFAULT_PAM_BOUNDARY_LAYER, 1e-3])
def test_linearised_landing_loop_has_the_hand_derived_poles(landing, phi):
    params, scenario = landing
    model = linearize_phase(params, scenario, boundary_layer=phi)
    assert np.max(np.abs(model.poles().imag)) == 0.0
    np.testing.assert_allclose(np.sort(model.poles().real), hand_poles(params, phi), rtol=1e-6)
    assert any(f"phi = {phi:g} m/s" in note for note in model.notes)
    assert "equilibrium: Drake Linearize" in model.notes


def test_the_default_boundary_layer_is_used_and_said_where_the_law_has_none(moon):
    params, scenario = moon
    assert params.landing.boundary_layer == 0.0  # the paper's law
    model = linearize_phase(params, scenario)
    note = next(n for n in model.notes if n.startswith("PdT PAM law"))
    assert f"phi = {DEFAULT_PAM_BOUNDARY_LAYER:g} m/s" in note
    assert "the simulated law has phi = 0 m/s" in note
    own = dataclasses.replace(params, landing=dataclasses.replace(params.landing,
                                                                  boundary_layer=0.02))
    note = next(n for n in linearize_phase(own, scenario).notes if n.startswith("PdT PAM"))
    assert "phi = 0.02 m/s" in note and "simulated law" not in note


def test_mission_with_its_phase_fixed_at_landing_linearises_to_the_landing_loop(moon):
    params, scenario = moon
    mission = resolve_run("mission-moon").scenario
    alone = linearize_phase(params, scenario)
    fixed = linearize_phase(params, mission, diagram="mission")
    np.testing.assert_allclose(np.sort(fixed.poles().real), np.sort(alone.poles().real),
                               rtol=1e-9)
    w = np.array([3.0, 30.0, 300.0])
    np.testing.assert_allclose(fixed.frequency_response(w), alone.frequency_response(w),
                               rtol=1e-9)
    assert any("phase fixed at 'landing'" in n for n in fixed.notes)


def test_linear_landing_model_predicts_the_nonlinear_step_response(moon):
    """A 1 N upward force on the load at rest: the nonlinear loop (same boundary layer)
    against the step response of the linear model."""
    params, scenario = moon
    step, t_end = 1.0, 1.0
    loop = build_landing_analysis_loop(params, scenario, inputs=("d_load",),
                                       outputs=("force_error",))
    ctx = loop.create_context()
    loop.diagram.GetInputPort("u").FixValue(ctx, [step])
    sim = Simulator(loop.diagram, ctx)
    sim.get_mutable_integrator().set_target_accuracy(1e-9)
    sim.AdvanceTo(t_end)
    log = loop.logger.FindLog(ctx)
    t = np.array(log.sample_times())
    F = log.data()[loop.signal_names.index("F_p")] - operating_point(params, scenario.a_r).F_s
    model = linearize_phase(params, scenario, inputs=("d_load",), outputs=("force_error",))
    _, y, _ = scipy.signal.lsim((model.A, model.B, model.C, model.D), np.full(t.size, step), t)
    assert np.max(np.abs(F - y)) < 0.01 * np.max(np.abs(y))
    # statics of s2_dot = -k s2 + d/M: s2 = d/(M k), x2 - x2_star = s2/gamma, and the rest
    # of the force balance falls on the PAM: dF_p = -d (1 - k_l / (M k gamma)) = -0.1249 d
    k = boundary_layer_slope(params.landing, DEFAULT_PAM_BOUNDARY_LAYER)
    dc = -(1.0 - params.support.k_l / (params.rig.M * k * params.landing.gamma))
    assert F[-1] == pytest.approx(dc * step, rel=0.01)


@pytest.mark.parametrize("break_signal", ["pressure", "tau"])
def test_closing_the_broken_loop_gives_back_the_closed_loop_poles(moon, break_signal):
    params, scenario = moon
    open_model = linearize_phase(params, scenario, inputs=[break_signal],
                                 outputs=[f"{break_signal}_return"], break_signal=break_signal)
    closed = close_loop(open_model, break_signal, f"{break_signal}_return")
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(closed.A).real),
                               hand_poles(params, DEFAULT_PAM_BOUNDARY_LAYER), rtol=1e-6)
    if break_signal == "pressure":  # cut open, the pressure is held: the constant-u0 law
        held = linearize_phase(params, scenario, pam_law="constant")
        np.testing.assert_allclose(np.sort_complex(open_model.poles()),
                                   np.sort_complex(held.poles()), rtol=1e-9)
    else:
        assert not np.allclose(np.sort_complex(open_model.poles()),
                               np.sort_complex(closed.poles()))


def test_loop_analysis_of_the_landing_pam_and_motor_loops(moon):
    params, scenario = moon
    pam = analyse_phase_loop(params, scenario, break_signal="pressure")
    motor = analyse_phase_loop(params, scenario, break_signal="tau")
    # |L| < 1 at every frequency through the PAM: no gain crossover, a finite gain margin
    assert math.isinf(pam.margins["phase_margin_deg"])
    assert 20.0 < pam.margins["gain_margin_db"] < 60.0
    assert motor.margins["phase_margin_deg"] > 45.0
    assert set(pam.closed_model.input_names) == set(LANDING_CLOSED_INPUTS)
    assert pam.closed_model.output_names == list(LANDING_CLOSED_OUTPUTS)
    assert pam.disturbance == "d_load"
    # the same closed loop whatever the cut
    np.testing.assert_allclose(pam.d_to_force_error, motor.d_to_force_error, rtol=1e-9)


def test_a_loop_through_cancelling_uses_is_reported_as_zero(moon):
    """The measured force enters the impedance law (r F_p) and the load-cell observer
    (d_ap) so that the two cancel: no feedback passes the load cell with pdtrc."""
    params, scenario = moon
    force = analyse_phase_loop(params, scenario, break_signal="force")
    assert np.all(force.L == 0.0)
    assert math.isinf(force.margins["gain_margin_db"])
    assert any("no feedback passes 'force'" in n for n in force.loop_model.notes)
    pid = analyse_phase_loop(params, scenario, "ffpid", break_signal="force")
    assert pid.margins["gain_crossover_rad_s"] > 100.0  # the force PID does feed it back


def test_bad_requests_are_refused_before_anything_runs(moon):
    params, scenario = moon
    with pytest.raises(ValueError, match="boundary_layer = 0.0 is invalid"):
        linearize_phase(params, scenario, boundary_layer=0.0)
    with pytest.raises(DiscreteStateError, match="landing OF-MPC"):
        linearize_phase(params, scenario, "ofmpc")
    with pytest.raises(ValueError, match="break_signal = 'omega' is invalid"):
        linearize_phase(params, scenario, break_signal="omega")
    with pytest.raises(ValueError, match="input 'n_omega' is invalid"):
        linearize_phase(params, scenario, inputs=("n_omega",))
    sampled = dataclasses.replace(params, sensors=dataclasses.replace(params.sensors,
                                                                      sample_period=1e-4))
    with pytest.raises(DiscreteStateError, match="ZeroOrderHold"):
        landing_rest_point(sampled, scenario)
    mission = resolve_run("mission-moon").scenario
    with pytest.raises(LinearizationError, match="give the snapshot time t="):
        linearize_phase(params, mission, phase="descent", diagram="mission")


def test_mission_descent_phase_is_linearised_at_a_snapshot(moon):
    params, _ = moon
    mission = resolve_run("mission-moon").scenario
    model = linearize_phase(params, mission, inputs=("d",), outputs=("force_error",),
                            phase="descent", diagram="mission", t=0.2)
    assert model.operating_point["t"] == pytest.approx(0.2)
    assert any("first-order Taylor model" in n for n in model.notes)
    poles = model.poles()
    observer = -params.observer.gain / params.observer.eps_o
    assert np.min(np.abs(poles - observer)) < 1e-6 * abs(observer)
    assert np.min(np.abs(poles)) < 1e-9  # the drum position: the law controls speed only
    assert np.all(poles.real[np.abs(poles) > 1e-9] < 0)


def test_the_landing_analysis_rebuilds_the_loop_it_is_given(moon):
    """landing_analysis_loop wraps a built landing (or fixed-phase mission) loop: the same
    builder, noise off, the PdT PAM law smoothed, the taps exported; a descent loop and a
    mission that detects touchdown are refused with what to do."""
    from sgo_drake.analysis.landing_linear import landing_analysis_loop
    from sgo_drake.diagrams.descent import build_descent
    from sgo_drake.diagrams.landing import build_landing
    from sgo_drake.diagrams.mission import build_mission

    params, scenario = moon
    noisy = dataclasses.replace(params, sensors=dataclasses.replace(params.sensors,
                                                                    force_noise_std=0.5))
    loop = build_landing(noisy, scenario, start="rest")
    tapped = landing_analysis_loop(loop, ["d_load"], ["force_error"])
    assert tapped.builder is build_landing and tapped.build_args["start"] == "rest"
    assert tapped.params.sensors.force_noise_std == 0.0
    assert params.landing.boundary_layer == 0.0  # the paper's law, smoothed for Linearize:
    assert tapped.nominal.landing.boundary_layer == pytest.approx(0.01)
    assert tapped.taps.output_names == ["force_error", "guard"]
    assert any("noise left out" in n for n in tapped.notes)
    with pytest.raises(ValueError, match="takes a landing or mission loop; this one is a "
                                         "'descent' loop"):
        landing_analysis_loop(build_descent(params, scenario))
    with pytest.raises(DiscreteStateError, match="fixed_phase="):
        landing_analysis_loop(build_mission(params, scenario))
