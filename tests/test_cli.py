"""The sgo-drake command line, end to end (in-process and as the installed console script)."""

import csv
import json
import shutil
import subprocess
import sys

import pytest

from sgo_drake.cli import main
from sgo_drake.params import load_yaml
from sgo_drake.scenarios import RunConfig

FILES = {"signals.csv", "metrics.json", "params.yaml", "plot.png"}


def test_simulate_writes_the_four_files(tmp_path):
    out = tmp_path / "run"
    rc = main(["simulate", "descent-moon", "--controller", "pdtrc", "--disturbance", "d2",
               "--out", str(out), "--t-final", "0.2"])
    assert rc == 0
    assert {p.name for p in out.iterdir()} == FILES
    with open(out / "signals.csv") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    for col in ("t [s]", "omega [rad/s]", "omega_ref [rad/s]", "tau [N m]", "d [N m]",
                "d_hat [N m]", "F_p [N]", "F_ref [N]", "force_error [N]"):
        assert col in header
    assert len(rows) == 1 + 201  # 1 ms logging over 0.2 s, both ends included
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["metrics"]["force_error_max_after_Tp"] < 1.0
    # wall-clock numbers are not results: a block of their own, not among the metrics
    assert set(metrics["wall_clock"]) == {"wall_time_s", "realtime_factor", "compile_time_s"}
    assert metrics["wall_clock"]["wall_time_s"] > 0
    for key in ("wall_time_s", "realtime_factor", "compile_time_s"):
        assert key not in metrics["metrics"] and key not in metrics["run"]
    # the run block says which backend ran and which systems stayed Python
    assert metrics["run"]["backend"] == "compiled" and metrics["run"]["python_systems"] == {}
    config = load_yaml(RunConfig, filename=out / "params.yaml")
    assert config.scenario.disturbance.kind == "d2" and config.scenario.t_final == 0.2
    assert (out / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_params_yaml_reproduces_the_run(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", "descent-mars", "--disturbance", "d1", "--t-final", "0.1",
                 "--set", "descent.k=15", "--out", str(first)]) == 0
    assert main(["simulate", "descent-mars", "--config", str(first / "params.yaml"),
                 "--out", str(second)]) == 0
    a = json.loads((first / "metrics.json").read_text())["metrics"]
    b = json.loads((second / "metrics.json").read_text())["metrics"]
    assert a["force_error_max"] == b["force_error_max"]
    assert (first / "params.yaml").read_text() == (second / "params.yaml").read_text()


def test_bad_set_value_exits_2_naming_the_field(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", "descent-moon", "--set", "observer.delta_o=1.5", "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "ObserverParams.delta_o" in err and "1.5" in err
    assert not out.exists()


def test_unknown_set_key_lists_valid_keys(tmp_path, capsys):
    rc = main(["simulate", "descent-moon", "--set", "rig.mass=3", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "allowed keys of RigParams" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["simulate", "descent-venus", "--out", "x"],
    ["simulate", "descent-moon", "--controller", "lqr", "--out", "x"],
])
def test_unknown_choice_exits_2_listing_choices(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice" in err and "descent-moon" in err or "pdtrc" in err


def test_nonempty_output_folder_is_refused_unless_force(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc = main(["simulate", "descent-moon", "--t-final", "0.05", "--out", str(out)])
    assert rc == 2 and "--force" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"
    assert main(["simulate", "descent-moon", "--t-final", "0.05", "--out", str(out),
                 "--force"]) == 0
    assert {p.name for p in out.iterdir()} == FILES


def test_failed_run_writes_nothing(tmp_path, capsys):
    """Fixed-step explicit Euler at 1 ms with T_p = 0.5 ms (a loop pole near 4e4 1/s, far
    beyond the step's stability limit) and the torque limits off: the run blows up."""
    out = tmp_path / "run"
    rc = main(["simulate", "descent-moon", "--t-final", "0.5", "--disturbance", "d2",
               "--out", str(out), "--set", "descent.T_p=0.0005",
               "--set", "sensors.saturate_torque=false",
               "--set", "simulator_config.integration_scheme=explicit_euler",
               "--set", "simulator_config.use_error_control=false"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "diverged" in err or "failed" in err
    assert not out.exists()
    assert not list(tmp_path.iterdir())  # no temporary folder left behind


def test_console_script_help_explains_every_option():
    exe = shutil.which("sgo-drake") or [sys.executable, "-m", "sgo_drake.cli"]
    cmd = [exe] if isinstance(exe, str) else exe
    top = subprocess.run(cmd + ["--help"], capture_output=True, text=True, check=True).stdout
    assert "simulate" in top
    sim = subprocess.run(cmd + ["simulate", "--help"], capture_output=True, text=True,
                         check=True).stdout
    for option in ("--controller", "--disturbance", "--plant", "--t-final", "--out", "--set",
                   "--config", "--force"):
        assert option in sim


def test_compare_runs_three_controllers_and_writes_table(tmp_path):
    out = tmp_path / "cmp"
    rc = main(["compare", "descent-mars", "--disturbance", "d1", "--t-final", "0.15",
               "--out", str(out)])
    assert rc == 0
    assert {p.name for p in out.iterdir()} == {"comparison.png", "comparison.md",
                                               "comparison.json"}
    data = json.loads((out / "comparison.json").read_text())
    assert set(data["metrics"]) == {"pdtrc", "ffpid", "ofmpc"}
    assert data["metrics"]["ofmpc"]["qp_failures"] == 0
    assert "qp_failures" not in data["metrics"]["pdtrc"]
    # machine-dependent counters live in their own block and section
    for name in ("pdtrc", "ffpid", "ofmpc"):
        assert not {"qp_slow_solves", "wall_time_s", "realtime_factor",
                    "qp_solve_time_max_s"} & set(data["metrics"][name])
        assert data["wall_clock"][name]["wall_time_s"] > 0
    assert data["wall_clock"]["ofmpc"]["qp_slow_solves"] >= 0
    assert "qp_slow_solves" not in data["wall_clock"]["pdtrc"]
    table = (out / "comparison.md").read_text()
    assert "| force_error_max_after_Tp | N |" in table
    results, wall = table.split("## wall clock (machine-dependent)")
    assert "qp_slow_solves" not in results and "wall_time_s" not in results
    assert "| qp_slow_solves | - | - | - |" in wall and "| wall_time_s | s |" in wall
    assert "| PdTRC | FF-PID | OF-MPC |" in results


def test_compare_landing_is_phase_aware(tmp_path):
    """landing-moon: the scenario's own disturbance (none, not the descent's d2), the
    landing metrics in the table (no row of only dashes), the landing plot."""
    out = tmp_path / "cmp"
    assert main(["compare", "landing-moon", "--t-final", "0.3", "--out", str(out)]) == 0
    data = json.loads((out / "comparison.json").read_text())
    assert data["disturbance"] == "none" and data["phase"] == "landing"
    m = data["metrics"]["pdtrc"]
    assert m["force_error_at_touchdown_instant"] == pytest.approx(473.4, abs=0.5)
    assert m["landing_force_error_max"] < m["force_error_at_touchdown_instant"]
    table = (out / "comparison.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| ")][1:]
    assert rows
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")][2:]
        assert cells and any(c != "-" for c in cells), row
    for key in ("landing_force_error_max", "force_error_at_touchdown_instant",
                "max_compression", "touchdown_time", "meets_specs_after_Td",
                "settling_time_force"):
        assert f"| {key} |" in table
    assert "force_error_max_after_Tp" not in table and "T_p" not in table
    # t_final 0.3 s < T_d: the after-T_d metrics have no value and are named, not dashed
    assert "landing_force_error_max_after_Td (the run ends before touchdown + T_d)" in table
    assert (out / "comparison.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_help_says_the_disturbance_default_is_the_scenarios(capsys):
    with pytest.raises(SystemExit):
        main(["compare", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "default: the scenario's default: d2, the paper's Figs. 6-7, for descent" in text


def test_set_accepts_scientific_notation_without_a_dot():
    from sgo_drake.scenarios import resolve_run

    config = resolve_run("descent-moon", overrides=["sensors.sample_period=1e-4",
                                                    "simulator_config.accuracy=2E-7"])
    assert config.params.sensors.sample_period == 1e-4
    assert config.scenario.simulator_config.accuracy == 2e-7


@pytest.mark.parametrize("scenario", ["landing-mars", "mission-moon"])
def test_simulate_landing_and_mission_write_the_rig_signals(tmp_path, scenario):
    out = tmp_path / scenario
    t_final = "0.3" if scenario.startswith("landing") else "1.3"
    assert main(["simulate", scenario, "--t-final", t_final, "--out", str(out)]) == 0
    with open(out / "signals.csv") as fh:
        header = next(csv.reader(fh))
    for col in ("x1 [m]", "x1_dot [m/s]", "x2 [m]", "x2_dot [m/s]", "u [bar]", "F_p [N]",
                "F_s [N]", "F_g [N]", "phase [-]"):
        assert col in header
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    if scenario == "mission-moon":
        assert metrics["touchdown_time"] == pytest.approx(1.1066, abs=1e-3)
        # touchdown falls between log samples: no sample at the instant to report
        assert metrics["force_error_at_touchdown_instant"] is None
    else:  # a landing run starts at touchdown; PdTRC's law (29) gives u_max there
        assert metrics["force_error_at_touchdown_instant"] > 400.0
    assert metrics["stroke_exceeded"] is False


def test_landing_rejects_the_reduced_plant(tmp_path, capsys):
    rc = main(["simulate", "landing-moon", "--plant", "reduced", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "plant = 'reduced' is invalid for landing" in capsys.readouterr().err


def test_linearize_writes_matrices_margins_and_bode(tmp_path):
    import numpy as np

    out = tmp_path / "lin"
    assert main(["linearize", "descent-moon", "--controller", "pdtrc", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"closed_loop.npz", "loop.npz", "margins.json",
                                               "bode.png"}
    margins = json.loads((out / "margins.json").read_text())
    for key in ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s",
                "phase_crossover_rad_s", "peak_sensitivity", "bandwidth_rad_s"):
        assert key in margins
    assert margins["phase_margin_deg"] == pytest.approx(90.0, abs=0.5)  # L = K_bl/(Js + c_r)
    loop = np.load(out / "closed_loop.npz")
    for key in ("A", "B", "C", "D", "state_names", "input_names", "output_names"):
        assert key in loop.files


def test_linearize_margins_json_writes_inf_as_a_string_and_undefined_as_null(tmp_path):
    from sgo_drake.output import from_json_value

    out = tmp_path / "lin"
    assert main(["linearize", "descent-moon", "--out", str(out)]) == 0
    text = (out / "margins.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    margins = json.loads(text)
    assert margins["gain_margin_db"] == "inf"  # PdTRC descent: no phase crossover
    assert from_json_value(margins["gain_margin_db"]) == float("inf")
    assert margins["phase_crossover_rad_s"] is None  # undefined: no crossover to locate
    assert isinstance(margins["phase_margin_deg"], float)
    assert "inf/-inf" in margins["info"]["encoding"] and "null" in margins["info"]["encoding"]
    assert '"inf"' in margins["info"]["definitions"]["gain_margin_db"]


def test_linearize_mission_says_to_fix_the_phase(tmp_path, capsys):
    assert main(["linearize", "mission-moon", "--out", str(tmp_path / "x")]) == 2
    assert "phase fixed on an input" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_linearize_landing_at_its_rest_and_the_mission_with_its_phase_fixed(tmp_path):
    from sgo_drake.analysis.linear import LinearModel

    land, mission = tmp_path / "land", tmp_path / "mission"
    assert main(["linearize", "landing-moon", "--break", "pressure", "--out", str(land)]) == 0
    assert main(["linearize", "mission-moon", "--phase", "landing", "--break", "pressure",
                 "--out", str(mission)]) == 0
    a = json.loads((land / "margins.json").read_text())
    b = json.loads((mission / "margins.json").read_text())
    assert a["info"]["phase"] == "landing" and b["info"]["phase"] == "landing"
    assert a["phase_margin_deg"] == "inf"  # |L| < 1 everywhere: no gain crossover
    assert a["gain_crossover_rad_s"] is None
    assert a["gain_margin_db"] == pytest.approx(b["gain_margin_db"], rel=1e-9)
    closed = LinearModel.from_npz(land / "closed_loop.npz")
    assert closed.input_names == ["tau_in", "u_in", "d", "d_load"]
    assert "force_error" in closed.output_names
    assert any("boundary layer phi" in n for n in closed.notes)


def test_linearize_refuses_a_break_the_phase_does_not_have(tmp_path, capsys):
    assert main(["linearize", "descent-moon", "--break", "pressure",
                 "--out", str(tmp_path / "x")]) == 2
    assert "break_signal = 'pressure' is invalid: allowed values are tau, omega" in \
        capsys.readouterr().err
    assert main(["linearize", "landing-moon", "--phase", "descent",
                 "--out", str(tmp_path / "x")]) == 2
    assert "phase = 'descent' is invalid for the landing scenario" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
