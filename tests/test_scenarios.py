"""Named scenarios: the paper's experiment analogues (Section 5) resolve and run."""

import pytest

from sgo_drake.scenarios import SCENARIOS, default_run, run


def test_every_scenario_resolves_with_a_valid_default_config():
    for name, spec in SCENARIOS.items():
        config = default_run(name)
        assert config.scenario.target == spec.target
        assert config.plant == ("reduced" if spec.phase == "descent" else "full")


def test_buffer_test_carries_the_experiment_non_idealities():
    config = default_run("buffer-test-mars")
    assert config.params.pam.pressure_time_constant == 0.03
    assert config.params.sensors.sample_period == 2e-4
    assert config.params.sensors.acceleration_source == "filtered"
    assert config.params.rig.M * (config.params.rig.g - config.scenario.a_r) == \
        pytest.approx(273.42)


@pytest.mark.slow
def test_buffer_test_moon_with_pdtrc_meets_the_objectives_after_Td():
    """Measured: peak |F_p - F_s| 196 N at the impact (the paper's <= 25 N does not hold for
    law 29 with a 30 ms valve), 0.9 N and 2.6 mm/s after T_d, 40 mm compression."""
    config = default_run("buffer-test-moon")
    _, m = run(config)
    assert m["meets_specs_after_Td"] is True
    assert not m["stroke_exceeded"]
    assert m["landing_force_error_max"] > 30.0  # documents the gap to the paper's claim


@pytest.mark.slow
def test_rejection_hold_attenuates_the_irregular_force():
    """The load rests on the support; a 20 N peak irregular force pushes it. Measured with
    PdTRC: |F_p - F_s| <= 4.4 N after T_d, the load moving at up to 7.7 mm/s."""
    config = default_run("rejection-moon")
    assert config.scenario.disturbance.kind == "irregular" and config.scenario.h == 0.0
    result, m = run(config)
    assert max(abs(result["d_load"])) == pytest.approx(20.0, rel=0.02)
    assert m["landing_force_error_max_after_Td"] < 0.5 * 20.0
