"""Analysis taps in the landing and mission builders."""

import numpy as np
import pytest

from sgo_drake.analysis.simulate import simulate
from sgo_drake.diagrams.landing import build_landing
from sgo_drake.diagrams.mission import build_mission
from sgo_drake.diagrams.taps import Taps
from sgo_drake.scenarios import resolve_run


@pytest.fixture(scope="module")
def moon():
    config = resolve_run("landing-moon")
    return config.params, config.scenario


def test_without_taps_nothing_is_exported(moon):
    params, scenario = moon
    loop = build_landing(params, scenario)
    assert loop.diagram.num_input_ports() == 0 and loop.diagram.num_output_ports() == 0
    assert loop.taps is None


def test_taps_export_u_and_y_and_zero_injections_change_nothing(moon):
    params, scenario = moon
    taps = Taps(inputs=("d_load", "u_in"), outputs=("force_error", "slack"))
    tapped = build_landing(params, scenario, taps=taps, start="rest")
    assert tapped.diagram.GetInputPort("u").size() == 2
    assert tapped.diagram.GetOutputPort("y").size() == 3  # plus the guard
    assert taps.output_names == ["force_error", "slack", "guard"]
    ctx = tapped.create_context()
    tapped.diagram.GetInputPort("u").FixValue(ctx, [0.0, 0.0])
    y = tapped.diagram.GetOutputPort("y").Eval(ctx)
    assert y[0] == pytest.approx(0.0, abs=1e-9)  # F_p = F_s at the rest
    assert y[1] == 0.0
    plain = build_landing(params, scenario, start="rest")
    # bit for bit on the Python diagrams; the compiled backend fuses each loop's laws into
    # one expression, whose sums Drake orders its own way: equal to rounding there
    a, b = (simulate(loop, t_final=0.05, backend="python") for loop in (plain, tapped))
    np.testing.assert_array_equal(a["F_p"], b["F_p"])
    a, b = (simulate(loop, t_final=0.05, backend="compiled") for loop in (plain, tapped))
    np.testing.assert_allclose(a["F_p"], b["F_p"], rtol=0.0, atol=1e-8)  # N


def test_an_injection_adds_at_its_tap_point(moon):
    params, scenario = moon
    taps = Taps(inputs=("u_in",), outputs=("u",))
    loop = build_landing(params, scenario, taps=taps, start="rest")
    ctx = loop.create_context()
    loop.diagram.GetInputPort("u").FixValue(ctx, [0.25])
    u_rig = loop.diagram.GetOutputPort("y").Eval(ctx)[0]
    sub = loop.plant.pam.GetMyContextFromRoot(ctx)
    assert u_rig == pytest.approx(loop.plant.pam.GetInputPort("pressure_command").Eval(sub)[0])
    law = loop.systems["pam_controller"]
    law_u = law.GetOutputPort("pressure_command").Eval(
        law.GetMyContextFromRoot(ctx))[0]
    assert u_rig == pytest.approx(law_u + 0.25, abs=1e-12)


def test_a_cut_exports_the_plant_side_and_probes_the_return(moon):
    params, scenario = moon
    taps = Taps(outputs=("tau_return",), break_signal="tau")
    loop = build_landing(params, scenario, taps=taps, start="rest")
    assert taps.inputs == ["tau"]
    ctx = loop.create_context()
    loop.diagram.GetInputPort("u").FixValue(ctx, [123.0])
    drum = loop.plant.motor_drum
    tau_rig = drum.GetInputPort("tau").Eval(drum.GetMyContextFromRoot(ctx))[0]
    assert tau_rig == 123.0
    r, F_s = params.rig.r, params.rig.M * (params.rig.g - scenario.a_r)
    tau_return = loop.diagram.GetOutputPort("y").Eval(ctx)[0]
    assert tau_return == pytest.approx(r * F_s + params.rig.drum_weight_torque, rel=1e-9)


def test_unknown_names_are_refused_with_the_allowed_ones(moon):
    params, scenario = moon
    with pytest.raises(ValueError, match="taps input 'n_omega' is invalid: this diagram's "
                                         "injection points are d, d_load, n_force, tau_in"):
        build_landing(params, scenario, taps=Taps(inputs=("n_omega",)))
    with pytest.raises(ValueError, match="taps output 'nope' is invalid: allowed outputs"):
        build_landing(params, scenario, taps=Taps(outputs=("nope",)))
    with pytest.raises(ValueError, match="break_signal = 'omega' is invalid: this "
                                         "diagram's break points are d, d_load, force"):
        build_landing(params, scenario, taps=Taps(break_signal="omega"))
    with pytest.raises(ValueError, match="twice"):
        Taps(inputs=("d", "d"))


def test_mission_with_a_fixed_phase_simulates_without_switching():
    config = resolve_run("mission-moon", t_final=0.3)
    fixed = build_mission(config.params, config.scenario, fixed_phase="landing")
    assert fixed.diagram.GetInputPort("phase_command").size() == 1
    result = simulate(fixed, t_final=0.05)
    assert np.all(result["phase"] == 1.0)  # landing laws from the start, no witness
    with pytest.raises(ValueError, match="fixed_phase = 'flying' is invalid"):
        build_mission(config.params, config.scenario, fixed_phase="flying")
