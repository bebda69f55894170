"""ClosedLoop: one builder for simulation and analysis (rebuild, taps on the descent, the
nominal model it records, state transfer between rebuilds)."""

import dataclasses

import numpy as np
import pytest

from sgo_drake.analysis.linear import analysis_loop, snapshot
from sgo_drake.analysis.simulate import simulate
from sgo_drake.diagrams.descent import DESCENT_TAP_POINTS, build_descent
from sgo_drake.diagrams.landing import build_landing
from sgo_drake.diagrams.taps import Taps
from sgo_drake.params import Scenario, SgoParams


@pytest.fixture(scope="module")
def setup():
    return SgoParams(), Scenario(target="moon", t_final=0.3)


def test_a_loop_records_its_nominal_model_and_rebuilds_with_the_same_arguments(setup):
    params, moon = setup
    plain = build_descent(params, moon, "ffpid", "full")
    assert plain.nominal is params and plain.builder is build_descent
    other = dataclasses.replace(params, rig=dataclasses.replace(params.rig, m_l=50.0))
    loop = build_descent(params, moon, "ffpid", "full", nominal=other)
    assert loop.nominal is other and loop.params is params
    again = loop.rebuild()
    assert again.diagram is not loop.diagram
    assert (again.nominal, again.controller, again.plant.variant) == (other, "ffpid", "full")
    assert again.diagram.get_name() == loop.diagram.get_name()
    tapped = loop.rebuild(taps=Taps(("d",), ("force_error",)))
    assert tapped.diagram.get_name() == loop.diagram.get_name() + "_taps"
    assert tapped.nominal is other


@pytest.mark.parametrize("controller", ["pdtrc", "ffpid"])
def test_descent_taps_at_zero_change_nothing(setup, controller):
    params, moon = setup
    taps = Taps(inputs=("d", "d_load", "n_force", "n_omega", "tau_in"),
                outputs=("force_error", "omega_error", "tau"))
    plain = build_descent(params, moon, controller)
    tapped = build_descent(params, moon, controller, taps=taps)
    assert tapped.diagram.GetInputPort("u").size() == 5
    assert tapped.diagram.GetOutputPort("y").size() == 4  # plus the guard
    assert sorted(taps.offered) == sorted(DESCENT_TAP_POINTS.values())
    a, b = (simulate(loop, backend="python") for loop in (plain, tapped))
    for name in ("x1", "omega", "tau", "F_p"):
        np.testing.assert_array_equal(a[name], b[name])


def test_a_descent_injection_adds_at_its_tap_point(setup):
    params, moon = setup
    loop = build_descent(params, moon, "pdtrc", taps=Taps(("tau_in", "n_omega"),
                                                          ("tau", "tau_command")))
    ctx = loop.create_context()
    loop.diagram.GetInputPort("u").FixValue(ctx, [0.5, 0.0])
    tau, tau_command, _ = loop.diagram.GetOutputPort("y").Eval(ctx)
    drum = loop.plant.motor_drum
    at_drum = drum.GetInputPort("tau").Eval(drum.GetMyContextFromRoot(ctx))[0]
    assert tau == at_drum == pytest.approx(tau_command + 0.5, abs=1e-12)
    # n_omega reaches what the controller measures, not the rig's speed
    loop.diagram.GetInputPort("u").FixValue(ctx, [0.0, 0.01])
    assert loop.signal("omega_meas", ctx) == pytest.approx(loop.signal("omega", ctx) + 0.01)


def test_the_applied_torque_side_is_the_tap_s_choice(setup):
    params, moon = setup
    for side, offset in (("plant", 0.5), ("controller", 0.0)):
        loop = build_descent(params, moon, "pdtrc",
                             taps=Taps(("tau_in",), ("tau",), applied_torque=side))
        ctx = loop.create_context()
        loop.diagram.GetInputPort("u").FixValue(ctx, [0.5])
        obs = loop.systems["observer"]
        applied = obs.GetInputPort("tau_applied").Eval(obs.GetMyContextFromRoot(ctx))[0]
        tau_command = loop.signal("tau_command", ctx)
        assert applied == pytest.approx(tau_command + offset, abs=1e-12)
    with pytest.raises(ValueError, match="applied_torque = 'drum' is invalid: allowed values "
                                         "are plant, controller"):
        Taps(applied_torque="drum")


def test_state_transfers_between_rebuilds_only(setup):
    params, moon = setup
    loop = build_descent(params, moon, "ffpid", "full")
    ctx = snapshot(loop, 0.1)
    tapped = analysis_loop(loop, ["d"], ["force_error"])
    dst = tapped.diagram.CreateDefaultContext()
    loop.transfer_state(ctx, tapped, dst)
    assert dst.get_time() == ctx.get_time() == pytest.approx(0.1)
    np.testing.assert_array_equal(dst.get_continuous_state_vector().CopyToVector(),
                                  ctx.get_continuous_state_vector().CopyToVector())
    landing = build_landing(params, moon)
    with pytest.raises(ValueError, match="cannot transfer the state: this loop has no "
                                         "subsystem"):
        loop.transfer_state(ctx, landing, landing.diagram.CreateDefaultContext())
    with pytest.raises(ValueError, match="analysis_loop takes a descent loop; this one is a "
                                         "'landing' loop"):
        analysis_loop(landing)


def test_fix_inputs_false_leaves_the_taps_input_to_an_outer_diagram(setup):
    params, moon = setup
    loop = build_descent(params, moon, "pdtrc", taps=Taps(("d",), ("force_error",)))
    ctx = loop.diagram.CreateDefaultContext()
    loop.initialize(ctx, fix_inputs=False)
    assert not loop.diagram.GetInputPort("u").HasValue(ctx)
    loop.initialize(ctx)
    assert list(loop.diagram.GetInputPort("u").Eval(ctx)) == [0.0]


@pytest.mark.parametrize("phase", ["descent", "landing", "mission"])
def test_a_loop_records_its_operating_point_and_tap_points(setup, phase):
    from sgo_drake.diagrams.mission import build_mission
    from sgo_drake.params import operating_point

    params, moon = setup
    other = dataclasses.replace(params, rig=dataclasses.replace(params.rig, m_l=50.0))
    build = {"descent": build_descent, "landing": build_landing, "mission": build_mission}[phase]
    plant = "reduced" if phase == "descent" else "full"
    loop = build(params, moon, "pdtrc", plant, nominal=other)
    assert loop.operating_point == operating_point(other, moon.a_r)  # the controllers' model
    assert loop.operating_point != operating_point(params, moon.a_r)
    taps = Taps(inputs=tuple(loop.tap_points.values()), outputs=("force_error",))
    tapped = loop.rebuild(taps=taps)
    assert sorted(taps.offered) == sorted(loop.tap_points.values())
    assert sorted(set(taps.points)) == sorted(loop.tap_points)
    assert tapped.diagram.GetInputPort("u").size() == len(loop.tap_points)
