"""run_study: same table on every engine, failed rows, resume after a kill, outputs."""

import csv
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from sgo_drake.studies import load_results, load_spec, run_study

ROOT = pathlib.Path(__file__).resolve().parents[2]

SMALL = """\
scenario: descent-moon
controller: pdtrc
set: {t_final: 0.2}
vary:
  rig.m_l: {uniform: [35.0, 55.0]}
  descent.k: {normal: [10.0, 2.0], bounds: [6.0, 14.0]}
samples: 5
seed: 3
metrics: [force_error_max, force_error_max_after_Tp]
time_limit_s: 60
"""

WALL = "wall_time_s"


def _table(out):
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop(WALL)
    return rows


def _spec_file(tmp_path, text=SMALL, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_same_table_from_one_and_two_workers_and_dask(tmp_path):
    spec = _spec_file(tmp_path)
    s1 = run_study(spec, tmp_path / "w1", workers=1, progress=False)
    run_study(spec, tmp_path / "w2", workers=2, progress=False)
    assert s1["status"] == {"ok": 5, "failed": 0, "diverged": 0, "timeout": 0}
    t1 = _table(tmp_path / "w1")
    assert [int(r["run"]) for r in t1] == list(range(5))
    assert t1 == _table(tmp_path / "w2")
    for name in ("study.yaml", "summary.json", "summary.md", "histograms.png"):
        assert (tmp_path / "w1" / name).is_file(), name
    assert (tmp_path / "w1" / "study.yaml").read_text() == SMALL
    summary = json.loads((tmp_path / "w1" / "summary.json").read_text())
    entry = summary["metrics"]["force_error_max"]
    assert entry["count"] == 5 and entry["min"] <= entry["p50"] <= entry["max"]
    try:
        import pandas as pd
    except ImportError:
        with pytest.raises(ImportError, match="studies"):
            load_results(tmp_path / "w1")
    else:
        frame = load_results(tmp_path / "w1")
        assert list(frame["run"]) == list(range(5))
        assert frame["force_error_max"].dtype.kind == "f"
        spec_obj = load_spec(spec)
        assert frame["rig.m_l"].tolist() == [spec_obj.values(i)["rig.m_l"]
                                             for i in range(5)]
        assert (frame["status"] == "ok").all() and (frame["message"] == "").all()
        pq = pd.read_parquet(tmp_path / "w1" / "results.parquet")
        assert pq["force_error_max"].tolist() == frame["force_error_max"].tolist()

    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        run_study(spec, tmp_path / "dask", scheduler=cluster.scheduler_address,
                  progress=False)
    assert _table(tmp_path / "dask") == t1
    run_study(spec, tmp_path / "dask-local", workers=2, scheduler="local", progress=False)
    assert _table(tmp_path / "dask-local") == t1


def test_load_results_without_pandas_names_the_extra(tmp_path, monkeypatch):
    run_study(_spec_file(tmp_path, SMALL.replace("samples: 5", "samples: 1")),
              tmp_path / "o", workers=1, progress=False)
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"sgo-drake\[studies\]"):
        load_results(tmp_path / "o")


def test_a_diverging_run_is_a_row_and_the_study_goes_on(tmp_path):
    text = """\
scenario: descent-moon
set: {t_final: 0.2, sensors.saturate_torque: false,
      simulator_config.integration_scheme: explicit_euler,
      simulator_config.use_error_control: false}
grid:
  descent.T_p: [0.05, 0.0005, 0.04]
metrics: [force_error_max]
"""
    summary = run_study(_spec_file(tmp_path, text), tmp_path / "out", workers=1,
                        progress=False)
    rows = _table(tmp_path / "out")
    assert [r["status"] for r in rows] == ["ok", "diverged", "ok"]
    assert "diverged" in rows[1]["message"] and rows[1]["force_error_max"] == ""
    assert summary["status"]["diverged"] == 1 and summary["metrics"][
        "force_error_max"]["count"] == 2


def test_a_run_past_its_time_limit_is_a_timeout_row(tmp_path):
    text = """\
scenario: descent-moon
set: {t_final: 0.3}
grid:
  simulator_config.max_step_size: [1.0e-7]
metrics: [force_error_max]
time_limit_s: 0.5
"""
    run_study(_spec_file(tmp_path, text), tmp_path / "out", workers=1, progress=False)
    (row,) = _table(tmp_path / "out")
    assert row["status"] == "timeout" and "wall-clock budget" in row["message"]


def test_output_folder_rules(tmp_path):
    spec = _spec_file(tmp_path, SMALL.replace("samples: 5", "samples: 1"))
    out = tmp_path / "out"
    out.mkdir()
    (out / "other.txt").write_text("x")
    with pytest.raises(FileExistsError):
        run_study(spec, out, workers=1, progress=False)
    run_study(spec, out, workers=1, progress=False, force=True)
    assert not (out / "other.txt").exists()
    # resume with another spec is refused; with the same one nothing is rerun
    other = _spec_file(tmp_path, SMALL.replace("seed: 3", "seed: 4"), "other.yaml")
    with pytest.raises(ValueError, match="differs"):
        run_study(other, out, workers=1, resume=True, progress=False)
    before = (out / "results.csv").read_text()
    s = run_study(spec, out, workers=1, resume=True, progress=False)
    assert s["wall_clock"]["runs_this_session"] == 0
    assert (out / "results.csv").read_text() == before


def test_resume_after_sigkill_finishes_without_duplicates(tmp_path):
    text = SMALL.replace("samples: 5", "samples: 16")
    spec = _spec_file(tmp_path, text)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sgo_drake.cli", "study", str(spec), "--out", str(out),
           "--workers", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    results = out / "results.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if results.exists() and results.read_text().count("\n") >= 4:  # header + 3 rows
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = [r for r in csv.DictReader(open(results, newline=""))]
    assert 3 <= len(partial) < 16
    with open(results, "a") as fh:  # a half-written line, as a kill mid-write leaves
        fh.write("99,12.5,")
    done = {r["run"]: r for r in partial}
    rc = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=120)
    assert rc.returncode == 0, rc.stderr
    rows = list(csv.DictReader(open(results, newline="")))
    assert [int(r["run"]) for r in rows] == list(range(16))
    for r in rows:  # the rows finished before the kill were kept, not rerun
        if r["run"] in done:
            assert r[WALL] == done[r["run"]][WALL]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["wall_clock"]["runs_this_session"] == 16 - len(partial)
    # and a fresh study gives the same table
    run_study(spec, tmp_path / "fresh", workers=2, progress=False)
    assert _table(tmp_path / "fresh") == _table(out)


def test_issue_spec_runs_reduced(tmp_path):
    """The issue's mission spec with 2 samples and a shorter run (touchdown at 1.107 s)."""
    text = (ROOT / "studies" / "mission-moon-mc.yaml").read_text().replace("samples: 40", "samples: 2").replace(
        "set: {landing.T_d: 0.6}", "set: {landing.T_d: 0.1, t_final: 1.3}")
    assert "samples: 2" in text and "t_final: 1.3" in text
    summary = run_study(_spec_file(tmp_path, text), tmp_path / "out", workers=2,
                        progress=False)
    assert summary["status"]["ok"] == 2
    entry = summary["metrics"]["landing_force_error_max_after_Td"]
    assert entry["count"] == 2 and "spec_pass_rate" in entry and "<= 30 N" in entry["spec"]
    assert "pass_rate" in summary["metrics"]["meets_specs_after_Td"]


def test_cli_study_prints_counts(tmp_path):
    from sgo_drake.cli import main

    spec = _spec_file(tmp_path, SMALL.replace("samples: 5", "samples: 2"))
    r = subprocess.run([sys.executable, "-m", "sgo_drake.cli", "study", str(spec), "--out",
                        str(tmp_path / "o"), "--workers", "1"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "2 runs: 2 ok, 0 failed" in r.stdout
    assert main(["study", str(spec), "--out", str(tmp_path / "o")]) == 2  # not empty
    assert os.path.isdir(tmp_path / "o")


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_exits_130_and_keeps_the_rows(tmp_path, workers):
    text = SMALL.replace("samples: 5", "samples: 40")
    spec = _spec_file(tmp_path, text)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "sgo_drake.cli", "study", str(spec),
                             "--out", str(out), "--workers", workers, "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    results = out / "results.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (
            results.exists() and results.read_text().count("\n") >= 3):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    rows = list(csv.DictReader(open(results, newline="")))
    assert 2 <= len(rows) < 40
    assert len({r["run"] for r in rows}) == len(rows)
    assert not (out / "summary.json").exists()
