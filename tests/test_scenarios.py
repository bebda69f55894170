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


def test_compare_disturbance_is_the_scenarios_own_except_d2_for_the_descent():
    from sgo_drake.scenarios import compare_disturbance, resolve_run

    assert compare_disturbance("descent-moon") == "d2"
    assert compare_disturbance("descent-mars", "d1") == "d1"
    assert compare_disturbance("landing-moon") is None
    assert compare_disturbance("mission-mars") is None
    assert resolve_run("landing-moon", disturbance=compare_disturbance(
        "landing-moon")).scenario.disturbance.kind == "none"
    assert resolve_run("rejection-moon", disturbance=compare_disturbance(
        "rejection-moon")).scenario.disturbance.kind == "irregular"


def _rows(markdown):
    return {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")[2:]]
            for line in markdown.splitlines() if line.startswith("| ")}


def test_comparison_markdown_lists_the_phase_metrics_and_keeps_wall_clock_apart():
    from sgo_drake.scenarios import comparison_markdown

    nan = float("nan")
    landing = {"touchdown_time": 0.0, "landing_force_error_max": 119.8,
               "force_error_at_touchdown_instant": 473.4, "meets_specs_after_Td": True,
               "landing_force_error_max_after_Td": nan, "max_compression": 0.0395}
    metrics = {"pdtrc": dict(landing), "ofmpc": dict(landing, qp_failures=0)}
    wall = {"pdtrc": {"wall_time_s": 1.2, "realtime_factor": 0.8},
            "ofmpc": {"wall_time_s": 2.0, "realtime_factor": 0.5, "qp_slow_solves": 70}}
    md = comparison_markdown(default_run("landing-moon"), metrics, wall_clock=wall)
    results, clock = md.split("## wall clock (machine-dependent)")
    rows = _rows(results)
    assert rows["metric"] == ["PdTRC", "OF-MPC"]
    assert rows["landing_force_error_max"] == ["119.8", "119.8"]
    assert rows["force_error_at_touchdown_instant"] == ["473.4", "473.4"]
    assert rows["meets_specs_after_Td"] == ["yes", "yes"]
    assert rows["qp_failures"] == ["-", "0"]
    assert "force_error_max_after_Tp" not in rows  # a descent metric
    assert "landing_force_error_max_after_Td" not in rows  # nan for all: named in a note
    assert "landing_force_error_max_after_Td (the run ends before touchdown + T_d)" in results
    for name, cells in rows.items():
        assert any(c != "-" for c in cells), name
    assert not {"wall_time_s", "qp_slow_solves", "realtime_factor"} & set(rows)
    assert _rows(clock)["qp_slow_solves"] == ["-", "70"]
    descent = comparison_markdown(default_run("descent-moon"), {
        "pdtrc": {"force_error_max_after_Tp": 0.0128, "velocity_error_max_after_Tp": 7.6e-6}})
    assert "force_error_max_after_Tp" in _rows(descent)
    assert "landing_force_error_max" not in descent and "wall clock" not in descent


def test_run_keeps_machine_dependent_numbers_out_of_the_metrics():
    from sgo_drake.analysis.metrics import WALL_CLOCK_KEYS, wall_clock_metrics
    from sgo_drake.scenarios import resolve_run

    result, m = run(resolve_run("descent-moon", controller="ofmpc", t_final=0.03))
    assert not set(WALL_CLOCK_KEYS) & set(m)
    assert m["qp_failures"] == 0
    wall = wall_clock_metrics(result)
    assert {"wall_time_s", "realtime_factor", "qp_slow_solves", "qp_solve_time_max_s"} <= \
        set(wall)
