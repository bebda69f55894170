"""Optimise mode: spec checks before any run, the best row, determinism over workers."""

import csv
import json
import pathlib

import pytest

from sgo_drake.studies import load_spec, run_study
from sgo_drake.studies.spec import SpecError

ROOT = pathlib.Path(__file__).resolve().parents[2]

OPT = """\
scenario: descent-moon
controller: pdtrc
set: {t_final: 0.1, scenario.disturbance.kind: d2}
optimize:
  objective: force_error_max
  direction: minimize
  bounds: {descent.k: [2.0, 40.0], descent.eta_bl: [0.02, 1.0]}
  budget: 9
  method: differential_evolution
seed: 1
metrics: [force_error_max_after_Tp]
"""


def test_optimize_spec_validates():
    spec = load_spec(OPT, text=True)
    assert spec.varied == ["descent.k", "descent.eta_bl"]
    assert spec.metrics == ("force_error_max", "force_error_max_after_Tp")
    assert spec.n_runs == 9
    load_spec(ROOT / "studies" / "optimize-descent.yaml")


@pytest.mark.parametrize("old, new, message", [
    ("objective: force_error_max", "objective: max_compression",
     "optimize.objective"),
    ("descent.k: [2.0, 40.0]", "descent.k: [-1.0, 40.0]", "optimize.bounds.descent.k"),
    ("descent.eta_bl: [0.02, 1.0]", "descent.eta_bl: [0.0, 1.0]",
     "optimize.bounds.descent.eta_bl"),
    ("descent.k: [2.0, 40.0]", "descent.k: [40.0, 2.0]", "optimize.bounds.descent.k"),
    ("budget: 9", "budget: 0", "optimize.budget"),
    ("descent.k: [2.0, 40.0]", "sensors.noise_seed: [0.0, 10.0]",
     "optimize.bounds.sensors.noise_seed"),
    ("descent.k: [2.0, 40.0]", "descent.nope: [0.0, 10.0]", "optimize.bounds.descent.nope"),
    ("direction: minimize", "direction: sideways", "optimize.direction"),
    ("method: differential_evolution", "method: nelder-mead", "optimize.method"),
    ("seed: 1", "seed: 1\nvary: {rig.m_l: {uniform: [35.0, 55.0]}}", "optimize"),
    ("seed: 1", "seed: 1\nsamples: 3", "optimize"),
])
def test_bad_optimize_specs_are_refused_naming_the_entry(old, new, message):
    assert old in OPT
    with pytest.raises(SpecError) as err:
        load_spec(OPT.replace(old, new), text=True)
    assert str(err.value).startswith(message), str(err.value)


def _rows(out):
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def test_tiny_optimisation_best_row_and_same_table_with_1_and_2_workers(tmp_path):
    spec_file = tmp_path / "opt.yaml"
    spec_file.write_text(OPT)
    s1 = run_study(spec_file, tmp_path / "w1", workers=1, progress=False)
    s2 = run_study(spec_file, tmp_path / "w2", workers=2, progress=False)
    rows1, rows2 = _rows(tmp_path / "w1"), _rows(tmp_path / "w2")
    assert rows1 == rows2
    assert [int(r["run"]) for r in rows1] == list(range(9))
    assert all(r["status"] == "ok" for r in rows1)
    values = [float(r["force_error_max"]) for r in rows1]
    assert len(set(values)) > 1
    o = s1["optimize"]
    assert o["evaluations"] == 9 and o["budget"] == 9
    assert o["best_objective"] == min(values)
    best = rows1[o["best_run"]]
    assert float(best["force_error_max"]) == min(values)
    assert o["best_values"] == {"descent.k": float(best["descent.k"]),
                                "descent.eta_bl": float(best["descent.eta_bl"])}
    assert s2["optimize"]["best_run"] == o["best_run"]
    saved = json.loads((tmp_path / "w1" / "summary.json").read_text())
    assert saved["optimize"]["best_run"] == o["best_run"]
    assert "Best: run" in (tmp_path / "w1" / "summary.md").read_text()
    with pytest.raises(SpecError, match="--resume is not supported for optimize"):
        run_study(spec_file, tmp_path / "w1", workers=1, resume=True, progress=False)


def test_failed_runs_get_the_penalty():
    from sgo_drake.studies.runner import PENALTY, objective_value

    spec = load_spec(OPT, text=True)
    assert objective_value(spec, {"status": "diverged", "force_error_max": None}) == PENALTY
    assert objective_value(spec, {"status": "ok", "force_error_max": "nan"}) == PENALTY
    assert objective_value(spec, {"status": "ok", "force_error_max": "0.5"}) == 0.5
    spec = load_spec(OPT.replace("direction: minimize", "direction: maximize"), text=True)
    assert objective_value(spec, {"status": "ok", "force_error_max": "0.5"}) == -0.5
