"""The progress line of long runs: printed through the simulator's monitor, quiet unless
stderr is a terminal or it is asked for."""

from __future__ import annotations

import io

import pytest

from sgo_drake import Scenario, SgoParams, build_descent, simulate
from sgo_drake.analysis.progress import ProgressLine, wants_progress
from sgo_drake.analysis.watchdog import Watchdog


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_auto_progress_follows_whether_the_stream_is_a_terminal():
    assert wants_progress(None, _Tty()) is True
    assert wants_progress(None, io.StringIO()) is False
    assert wants_progress(True, io.StringIO()) is True
    assert wants_progress(False, _Tty()) is False


def test_progress_line_is_silent_before_its_delay():
    buf = io.StringIO()
    line = ProgressLine(1.0, stream=buf, delay_s=3600.0)
    line(0.5)
    line.finish()
    assert buf.getvalue() == ""


def test_simulate_reports_progress_through_the_monitor_up_to_t_final():
    buf = io.StringIO()
    params, scenario = SgoParams(), Scenario(target="moon", t_final=0.05)
    loop = build_descent(params, scenario, controller="pdtrc", plant="reduced")
    line = ProgressLine(0.05, label="test", stream=buf, delay_s=0.0, interval_s=0.0)
    result = simulate(loop, progress=line)
    lines = buf.getvalue().splitlines()
    # one per check of the watchdog (interval 0), which is every CHECK_EVERY steps
    assert len(lines) >= result.info["integrator_steps"] // Watchdog.CHECK_EVERY > 3
    assert all(x.startswith("test: simulated ") for x in lines)
    assert lines[-1].startswith("test: simulated 0.05 of 0.05 s (100 %)")
    assert "\r" not in buf.getvalue()  # not a terminal: whole lines, no rewriting


def test_on_a_terminal_the_line_is_rewritten_in_place_and_ended():
    buf = _Tty()
    line = ProgressLine(2.0, stream=buf, delay_s=0.0, interval_s=0.0)
    line(0.5)
    line(1.0)
    line.finish()
    text = buf.getvalue()
    assert text.count("\r\x1b[K") == 2 and text.endswith("\n")
    assert "simulated 1 of 2 s (50 %)" in text


@pytest.mark.parametrize("progress", [None, False])
def test_a_run_is_quiet_by_default_when_stderr_is_captured(progress, capsys):
    loop = build_descent(SgoParams(), Scenario(target="moon", t_final=0.02), "pdtrc",
                         "reduced")
    simulate(loop, progress=progress)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("flag, shown", [("--progress", True), ("--no-progress", False),
                                         (None, False)])
def test_the_cli_progress_flag_reaches_the_simulation(flag, shown, tmp_path, capsys,
                                                      monkeypatch):
    import sgo_drake.analysis.simulate as simulate_module
    from sgo_drake.cli import main

    class Immediate(ProgressLine):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**kwargs, "delay_s": 0.0, "interval_s": 0.0})

    monkeypatch.setattr(simulate_module, "ProgressLine", Immediate)
    argv = ["simulate", "descent-moon", "--t-final", "0.05", "--out", str(tmp_path / "r")]
    assert main(argv + ([flag] if flag else [])) == 0
    err = capsys.readouterr().err
    assert ("sgo-drake (descent): simulated 0.05 of 0.05 s (100 %)" in err) is shown, err
