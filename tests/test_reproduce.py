"""`sgo-drake reproduce` and `sgo-drake draw`, end to end (in-process)."""

import csv
import json
import shutil

import pytest

from sgo_drake.cli import main
from sgo_drake.params import load_yaml
from sgo_drake.reproduction import FIGURES
from sgo_drake.scenarios import RunConfig

PNG = b"\x89PNG\r\n\x1a\n"

#: matplotlib's backend setting (unresolved) before any test of this module ran.
_BACKEND_BEFORE = dict.__getitem__(__import__("matplotlib").rcParams, "backend")


@pytest.fixture(scope="module")
def observer_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "observer"
    rc = main(["reproduce", "--only", "observer", "--out", str(out)])
    assert rc == 0
    return out


def test_reproduce_observer_writes_figure_summary_and_runs(observer_out):
    out = observer_out
    assert {p.name for p in out.iterdir()} == {"fig3_observer.png", "summary.md",
                                               "summary.json", "runs"}
    assert (out / "fig3_observer.png").read_bytes()[:8] == PNG
    runs = {p.name for p in (out / "runs").iterdir()}
    assert runs == {"descent-moon-pdtrc-d1", "descent-moon-pdtrc-d2"}
    for name in runs:
        folder = out / "runs" / name
        assert {p.name for p in folder.iterdir()} == {"signals.csv", "params.yaml"}
        with open(folder / "signals.csv") as fh:
            header = next(csv.reader(fh))
        assert "d_hat [N m]" in header and "observer_error [N m]" in header
        config = load_yaml(RunConfig, filename=folder / "params.yaml")
        assert config.scenario.disturbance.kind == name.rsplit("-", 1)[1]
        assert config.controller == "pdtrc" and config.plant == "reduced"


def test_reproduce_observer_claims_hold_with_our_numbers(observer_out):
    summary = json.loads((observer_out / "summary.json").read_text())
    rows = summary["claims"]
    assert len(rows) == 2
    by_kind = {("d1" if "(d1)" in r["claim"] else "d2"): r for r in rows}
    assert by_kind["d1"]["ours"] == pytest.approx(0.0296, abs=5e-4)
    assert by_kind["d2"]["ours"] == pytest.approx(0.0393, abs=5e-4)
    for r in rows:
        assert r["holds"] == "yes" and r["figure"] == "observer" and r["paper"] == "Fig. 3"
        assert "0.04" in r["claim"]
    assert set(summary["runs"]) == {"descent-moon-pdtrc-d1", "descent-moon-pdtrc-d2"}
    for run in summary["runs"].values():  # results only: no wall-clock numbers
        assert "wall_time_s" not in run and "realtime_factor" not in run
    md = (observer_out / "summary.md").read_text()
    assert "| claim |" in md and "| ours |" in md and "| holds |" in md
    assert md.count("| yes |") == 2 and "0.02961" in md and "0.03934" in md


def test_reproduce_leaves_pyplot_and_the_backend_alone(observer_out):
    import matplotlib
    import matplotlib.pyplot as plt

    assert dict.__getitem__(matplotlib.rcParams, "backend") == _BACKEND_BEFORE
    assert plt.get_fignums() == []


def test_reproduce_refuses_non_empty_out_without_force(observer_out, capsys):
    before = sorted(p.name for p in observer_out.iterdir())
    rc = main(["reproduce", "--only", "observer", "--out", str(observer_out)])
    assert rc == 2
    assert "--force" in capsys.readouterr().err
    assert sorted(p.name for p in observer_out.iterdir()) == before


def test_reproduce_failed_run_leaves_nothing(tmp_path, monkeypatch):
    import sgo_drake.reproduction as rep
    from sgo_drake.analysis.simulate import SimulationError

    def boom(key, run_dir, backend="compiled"):
        raise SimulationError("simulation failed at t = 0 s: test", 0.0)

    monkeypatch.setattr(rep, "_execute", boom)
    out = tmp_path / "rep"
    rc = main(["reproduce", "--only", "observer", "--jobs", "1", "--out", str(out)])
    assert rc == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_reproduce_names_every_paper_figure():
    assert list(FIGURES) == ["observer", "descent-d1", "descent-d2", "landing",
                             "buffer-test", "rejection"]
    assert len({f.filename for f in FIGURES.values()}) == len(FIGURES)


@pytest.mark.skipif(shutil.which("dot") is None,
                    reason="Graphviz `dot` is not installed (apt-get install graphviz)")
def test_draw_writes_svg_with_system_names(tmp_path):
    out = tmp_path / "diagram.svg"
    assert main(["draw", "descent-moon", "--controller", "pdtrc", "--out", str(out)]) == 0
    svg = out.read_text()
    assert svg.lstrip().startswith("<?xml") or "<svg" in svg[:500]
    for name in ("pdt_observer", "pdtrc", "reference", "drum_disturbance", "d_hat"):
        assert name in svg


def test_draw_without_graphviz_exits_2_with_install_hint(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(shutil, "which", lambda *a, **k: None)
    out = tmp_path / "diagram.svg"
    assert main(["draw", "descent-moon", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "apt-get install graphviz" in err[0]
    assert not out.exists()


def test_worker_simulation_errors_survive_pickling(monkeypatch):
    import pickle

    import sgo_drake.reproduction as rep
    from sgo_drake.analysis.simulate import SimulationError

    def boom(key, run_dir, backend="compiled"):
        raise SimulationError("the run diverged: tau became non-finite at t = 0.1 s", 0.1)

    monkeypatch.setattr(rep, "_execute", boom)
    with pytest.raises(rep.WorkerSimulationError) as info:
        rep._execute_in_worker(("descent-moon", "pdtrc", "d1"), "unused")
    back = pickle.loads(pickle.dumps(info.value))
    assert back.t_reached == 0.1 and "diverged" in back.message


def test_the_best_law_29_setting_is_the_recorded_landing_law_study_result():
    """reproduce's "best law (29) found" overrides are the committed study's best run."""
    import json
    from pathlib import Path

    from sgo_drake.reproduction import BEST_LAW_29, best_law_config, best_law_text

    record = Path(__file__).parent.parent / "studies/results/landing-law/summary.json"
    best = json.loads(record.read_text())["optimize"]
    assert best["objective"] == "landing_force_error_max"
    assert BEST_LAW_29 == best["best_values"]
    config = best_law_config(("mission-moon", "pdtrc", None))
    assert config.params.landing.gamma == BEST_LAW_29["landing.gamma"]
    assert config.params.support.k_l == BEST_LAW_29["support.k_l"]
    assert config.scenario_name == "mission-moon"
    text = best_law_text(101.23)
    assert text.startswith("best law (29) found (studies/landing-law.yaml")
    assert text.endswith(": 101.2 N here") and "gamma = 31.53" in text


def test_a_worker_sends_back_less_than_an_atomic_pipe_write_and_figures_read_the_files(
        tmp_path):
    """What a worker returns stays under PIPE_BUF (4096 bytes), so a worker stopped while
    it writes cannot leave half a message for the pool to wait on for ever (the 200 kB
    result did: interpreter exit hung after SIGTERM); the figure drawn in a worker from
    the runs' files is byte for byte the one drawn from the results in memory."""
    import pickle

    import sgo_drake.reproduction as rep

    spec = FIGURES["observer"]
    results, infos = {}, {}
    for key in spec.runs:
        results[key], _, _ = rep._execute(key, str(tmp_path / rep.run_name(
            rep.run_config(key))))
        back = rep._execute_in_worker(key, str(tmp_path / "again" / str(len(infos))))
        assert len(pickle.dumps(back)) < 4096
        metrics, infos[key], wall = back
        assert infos[key]["controller"] == key[1] and wall > 0
    rep._save_figure_file("observer", results, None, str(tmp_path / "memory.png"))
    rep._save_figure_from_runs("observer", {
        k: (str(tmp_path / rep.run_name(rep.run_config(k))), infos[k]) for k in spec.runs},
        str(tmp_path / "files.png"))
    assert (tmp_path / "memory.png").read_bytes() == (tmp_path / "files.png").read_bytes()
