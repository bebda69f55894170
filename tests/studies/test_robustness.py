"""Robustness studies: the controllers' model (controller_model) and the Pareto front."""

import math

import pytest

from sgo_drake.scenarios import resolve_run, run
from sgo_drake.studies.report import pareto_front
from sgo_drake.studies.runner import execute_run, make_task
from sgo_drake.studies.spec import SpecError, load_spec

SPEC = """
scenario: landing-moon
controller: pdtrc
controller_model: {model}
set: {{t_final: 0.3}}
grid: {{rig.m_l: [54.0]}}
metrics: [landing_force_error_max, max_compression]
"""


def test_a_nominal_model_keeps_the_controllers_on_the_fixed_rig_while_the_rig_varies():
    rows = {}
    for model in ("drawn", "nominal"):
        spec = load_spec(SPEC.format(model=model), text=True)
        task = make_task(spec, 0)
        assert (task["nominal_overrides"] is None) == (model == "drawn")
        rows[model] = execute_run(task)
        assert rows[model]["status"] == "ok", rows[model]["message"]
    # the same 54 kg rig; controllers designed for it (drawn) or for the default 45 kg
    true_rig = resolve_run("landing-moon", overrides=["t_final=0.3", "rig.m_l=54.0"])
    nominal = resolve_run("landing-moon", overrides=["t_final=0.3"]).params
    assert nominal.rig.m_l == 45.0
    _, by_hand = run(true_rig, nominal=nominal, progress=False)
    _, informed = run(true_rig, progress=False)
    assert rows["nominal"]["landing_force_error_max"] == by_hand["landing_force_error_max"]
    assert rows["drawn"]["landing_force_error_max"] == informed["landing_force_error_max"]
    assert not math.isclose(by_hand["landing_force_error_max"],
                            informed["landing_force_error_max"], rel_tol=1e-3)


def test_a_bad_controller_model_or_pareto_entry_is_refused_naming_it():
    with pytest.raises(SpecError, match="controller_model = 'guess' is invalid: allowed "
                                        "values are drawn, nominal"):
        load_spec(SPEC.format(model="guess"), text=True, validate=False)
    bad = SPEC.format(model="drawn") + "pareto: [landing_force_error_max, touchdown_speed]\n"
    with pytest.raises(SpecError, match="pareto = .* is invalid: expected two different"):
        load_spec(bad, text=True, validate=False)


def test_the_pareto_front_keeps_the_runs_no_other_beats_in_both_metrics():
    spec = load_spec(SPEC.format(model="drawn")
                     + "pareto: [landing_force_error_max, max_compression]\n",
                     text=True, validate=False)
    points = [(0, 10.0, 0.05), (1, 20.0, 0.01), (2, 15.0, 0.06), (3, 5.0, 0.09),
              (4, 20.0, 0.01), (5, 1.0, 0.2)]
    rows = [{"run": str(i), "rig.m_l": "54.0", "landing_force_error_max": repr(a),
             "max_compression": repr(b), "status": "ok", "message": ""}
            for i, a, b in points]
    rows.append({"run": "6", "rig.m_l": "54.0", "landing_force_error_max": "",
                 "max_compression": "", "status": "failed", "message": "x"})
    front = pareto_front(spec, rows)
    # run 2 is beaten by run 0 in both; run 4 equals run 1 (neither beats the other: both
    # stay); the failed run is not a point
    assert front["points"] == 6
    assert [p["run"] for p in front["front"]] == [5, 3, 0, 1, 4]
    assert front["front"][0]["values"] == {"rig.m_l": 54.0}
