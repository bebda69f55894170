"""Bad input and faults: every one gets one clear line and the right exit code.

CLI cases run in-process through ``sgo_drake.cli.main`` (fast); a few run as a real
subprocess to check the exit codes end to end, including Ctrl-C (SIGINT). Each case asserts
the exit code (or the exception type), that the message names the option or field and what
is allowed, and that stderr is exactly one line without a traceback.
"""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sgo_drake.cli import MESSAGE_LIMIT, main
from sgo_drake.params import (MAX_YAML_BYTES, ParameterTypeError, SgoParams, YamlInputError,
                              load_yaml)
from sgo_drake.scenarios import (apply_override, check_budget, default_run, dump_run_config,
                                 resolve_run)

BILLION_LAUGHS = "".join(
    ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n']
    + [f"{b}: &{b} [{', '.join(['*' + a] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi")])


def _cli(argv, capsys):
    """(exit code, stderr) of ``main(argv)``; argparse's SystemExit gives its code."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def _one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), repr(err)
    assert len(lines[0]) <= MESSAGE_LIMIT, len(lines[0])
    return lines[0]


def _check(argv, capsys, code, *fragments):
    rc, err = _cli(argv, capsys)
    line = _one_line(err)
    assert rc == code, (rc, line)
    for fragment in fragments:
        assert fragment in line, f"{fragment!r} not in {line!r}"
    return line


def _raises(make, exc, *fragments):
    with pytest.raises(exc) as info:
        make()
    text = str(info.value)
    assert "\n" not in text and len(text) < 2000, text
    for fragment in fragments:
        assert fragment in text, f"{fragment!r} not in {text!r}"
    return text


@pytest.fixture
def out(tmp_path):
    return str(tmp_path / "run")


def _write(tmp_path, name, content):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return str(path)


# --------------------------------------------------------------------------------------
# Usage errors (argparse): exit 2, one line naming the argument and the choices.

USAGE = [
    ("unknown-scenario", ["simulate", "descent-venus", "--out", "OUT"],
     ("argument scenario", "invalid choice", "descent-moon")),
    ("unknown-controller", ["simulate", "descent-moon", "--controller", "lqr", "--out", "OUT"],
     ("--controller", "pdtrc")),
    ("compare-unknown-controller", ["compare", "descent-moon", "--controllers", "nonexistent",
                                    "--out", "OUT"], ("--controllers", "ofmpc")),
    ("reproduce-unknown-figure", ["reproduce", "--only", "nope", "--out", "OUT"],
     ("--only", "observer")),
    ("unknown-option", ["simulate", "descent-moon", "--speed", "3", "--out", "OUT"],
     ("unrecognized", "--speed")),
    ("missing-out", ["simulate", "descent-moon"], ("--out", "required")),
    ("no-command", [], ("COMMAND", "required")),
    ("t-final-zero", ["simulate", "descent-moon", "--t-final", "0", "--out", "OUT"],
     ("--t-final", "'0'", "(0, inf) s")),
    ("t-final-negative", ["simulate", "descent-moon", "--t-final", "-1", "--out", "OUT"],
     ("--t-final", "'-1'", "(0, inf) s")),
    ("t-final-nan", ["simulate", "descent-moon", "--t-final", "nan", "--out", "OUT"],
     ("--t-final", "'nan'", "finite number in (0, inf) s")),
    ("t-final-inf", ["compare", "descent-moon", "--t-final", "inf", "--out", "OUT"],
     ("--t-final", "'inf'", "finite number")),
    ("t-final-text", ["simulate", "descent-moon", "--t-final", "abc", "--out", "OUT"],
     ("--t-final", "'abc'", "(0, inf) s")),
    ("max-depth-text", ["draw", "descent-moon", "--max-depth", "x", "--out", "OUT.svg"],
     ("--max-depth", "int")),
    ("jobs-text", ["reproduce", "--jobs", "two", "--out", "OUT"], ("--jobs", "int")),
    ("at-text", ["linearize", "descent-moon", "--at", "soon", "--out", "OUT"],
     ("--at", "float")),
]


def _argv(argv, tmp_path):
    return [a.replace("OUT", str(tmp_path / "out")) for a in argv]


@pytest.mark.parametrize("argv, fragments", [c[1:] for c in USAGE], ids=[c[0] for c in USAGE])
def test_usage_errors_exit_2_in_one_line(argv, fragments, capsys, tmp_path):
    line = _check(_argv(argv, tmp_path), capsys, 2, *fragments)
    assert line.startswith("sgo-drake") and ": error: " in line and "--help" in line
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------
# --set: exit 2 naming --set, the field and the allowed values.

SETS = [
    ("no-equals", ["rigm_l"], ("--set 'rigm_l'", "expected KEY=VALUE")),
    ("empty-key", ["=3"], ("--set '=3'", "expected KEY=VALUE")),
    ("bad-key-syntax", ["rig m_l=3"], ("--set 'rig m_l=3'", "dotted name")),
    ("quoted-key", ['"scenario_name"=descent-mars'], ("KEY must be a dotted name",)),
    ("newline-in-value", ["rig.m_l=50\nscenario_name: descent-mars"],
     ("VALUE must be one line",)),
    ("scenario-name", ["scenario_name=descent-mars"],
     ("scenario_name cannot be set; it is the SCENARIO argument",)),
    ("scenario-name-spaced", ["  scenario_name = descent-moon"],
     ("scenario_name cannot be set",)),
    ("scenario-name-nested", ["scenario_name.x=1"], ("scenario_name cannot be set",)),
    ("unknown-key", ["rig.mass=3"], ("params.rig.mass", "allowed keys of RigParams", "m_l")),
    ("unknown-section", ["rigg.m_l=3"], ("'rigg'", "allowed keys of RunConfig")),
    ("negative-mass", ["rig.m_l=-1"], ("--set 'rig.m_l=-1'", "RigParams.m_l = -1.0",
                                       "(0, inf) kg")),
    ("text-for-float", ["rig.m_l=abc"], ("params.rig.m_l = 'abc'", "expected float")),
    ("seed-too-large", ["sensors.noise_seed=99999999999"],
     ("SensorParams.noise_seed", "[0, 4294967295]")),
    ("start-time", ["simulator_config.start_time=1"],
     ("simulator_config.start_time = 1.0", "[0, 0] s")),
    ("realtime-rate", ["simulator_config.target_realtime_rate=-1"],
     ("target_realtime_rate = -1.0", "[0, inf)")),
    ("max-step-inf", ["simulator_config.max_step_size=.inf"],
     ("max_step_size = inf", "expected a finite float")),
    ("accuracy-zero", ["simulator_config.accuracy=0"], ("accuracy", "(0, 1]")),
    ("zero-inertia", ["rig.J_m=0", "rig.J_r=0", "rig.m_c=0", "rig.m_p=0"],
     ("RigParams.J_L", "(0, inf) kg m^2", "make J_r + J_m or m_c + m_p positive")),
    ("unclosed-flow", ["key=[unclosed"], ("--set 'key=[unclosed' is invalid",
                                          "not valid YAML", "flow sequence")),
    ("alias", ["rig.m_l=*a"], ("--set 'rig.m_l=*a'", "YAML aliases are not allowed")),
    ("tag", ["rig.m_l=!!python/object:os.system 3"], ("--set", "YAML tags are not allowed")),
    ("duplicate-key", ["rig={m_l: 1, m_l: 2}"], ("--set", "the key 'm_l' twice")),
    ("bad-choice", ["observer.gain_form=sideways"], ("gain_form", "literal")),
    ("t-final-set-zero", ["t_final=0"], ("Scenario.t_final = 0.0", "(0, inf) s")),
]


@pytest.mark.parametrize("sets, fragments", [c[1:] for c in SETS], ids=[c[0] for c in SETS])
def test_bad_set_exits_2_naming_set_and_the_field(sets, fragments, capsys, out):
    argv = ["simulate", "descent-moon", "--plant", "full", "--out", out]
    for assignment in sets:
        argv += ["--set", assignment]
    line = _check(argv, capsys, 2, "sgo-drake simulate: error: ", *fragments)
    assert "--set" in line or "RigParams" in line
    assert not Path(out).exists()


CONFLICTS = [
    ("controller", ["simulate", "descent-moon", "--controller", "pdtrc", "--set",
                    "controller=ofmpc"], ("--set 'controller=ofmpc' conflicts with "
                                          "--controller pdtrc", "give one of them")),
    ("t-final", ["simulate", "descent-moon", "--t-final", "0.5", "--set", "t_final=0.6"],
     ("conflicts with --t-final 0.5",)),
    ("disturbance", ["simulate", "descent-moon", "--disturbance", "d1", "--set",
                     "scenario.disturbance={kind: d2}"], ("conflicts with --disturbance d1",)),
    ("compare-controller", ["compare", "descent-moon", "--set", "controller=ofmpc"],
     ("--set controller has no effect on compare", "--controllers")),
]


@pytest.mark.parametrize("argv, fragments", [c[1:] for c in CONFLICTS],
                         ids=[c[0] for c in CONFLICTS])
def test_set_conflicting_with_an_option_is_refused(argv, fragments, capsys, out):
    _check(argv + ["--out", out], capsys, 2, *fragments)


def test_set_agreeing_with_an_option_is_fine():
    config = resolve_run("descent-moon", controller="ofmpc", overrides=["controller=ofmpc"])
    assert config.controller == "ofmpc"
    assert resolve_run("descent-moon", overrides=["controller=ffpid"]).controller == "ffpid"


# --------------------------------------------------------------------------------------
# --config files: exit 2 naming --config FILE (and the YAML line and column).

CONFIGS = [
    ("missing", None, ("cannot be read", "No such file")),
    ("folder", "DIR", ("is a folder, not a YAML file",)),
    ("empty", "", ("is empty", "mapping of RunConfig fields")),
    ("comments-only", "# nothing here\n", ("is empty",)),
    ("binary", bytes(range(128, 256)) * 4, ("is not UTF-8 text", "byte 0x80")),
    ("nul-bytes", b"rig: \x00\x01\x02\n", ("not valid YAML",)),
    ("list-top", "- 1\n- 2\n", ("RunConfig must be a mapping of fields", "[1, 2]")),
    ("scalar-top", "42\n", ("RunConfig must be a mapping of fields", "42")),
    ("wrong-type", "params:\n  rig:\n    m_l: abc\n", ("params.rig.m_l = 'abc'",
                                                      "expected float")),
    ("out-of-range", "params: {rig: {m_l: -3}}\n", ("RigParams.m_l = -3.0", "(0, inf) kg")),
    ("unknown-key", "foo: 1\n", ("unknown key 'foo'", "allowed keys of RunConfig")),
    ("private-key", "_template: {a: 1}\n", ("unknown key '_template'",)),
    ("null-section", "params: null\n", ("params = null", "mapping of SgoParams")),
    ("billion-laughs", BILLION_LAUGHS, ("YAML aliases are not allowed in parameter files",
                                        "line 1, column 4")),
    ("anchor", "params: &p {rig: {m_l: 40}}\n", ("YAML aliases are not allowed", "&p")),
    ("python-tag", "params: !!python/object:os.system {}\n",
     ("YAML tags are not allowed", "!!python/object:os.system", "line 1, column 9")),
    ("custom-tag", "params: !mine {}\n", ("YAML tags are not allowed", "!mine")),
    ("unclosed", "key: [unclosed\n", ("not valid YAML", "line 2, column 1",
                                      "flow sequence at line 1, column 6")),
    ("tab-indent", "params:\n\trig: {}\n", ("not valid YAML", "line 2, column 1")),
    ("duplicate-key", "params:\n  rig: {m_l: 40}\n  rig: {m_l: 50}\n",
     ("the key 'rig' twice", "line 3, column 3")),
    ("bad-date", "params: {rig: {m_l: 2001-13-45}}\n", ("cannot be loaded as YAML", "month")),
    ("too-deep", "a: " + "[" * 40 + "]" * 40 + "\n", ("nested more than 32 levels",)),
    ("too-many-nodes", "".join(f"k{i}: {i}\n" for i in range(12000)),
     ("more than 20000 YAML nodes",)),
    ("huge", "#" * (MAX_YAML_BYTES + 10) + "\n", ("larger than 1048576 bytes", "1 MiB")),
    ("other-scenario", "scenario_name: descent-moon\n",
     ("was written for scenario 'descent-moon', not 'descent-mars'",
      "run `sgo-drake simulate descent-moon --config",
      "remove scenario_name from the file to apply its parameters to descent-mars")),
    ("not-a-scenario", "scenario_name: descent-venus\n",
     ("scenario_name = 'descent-venus', which is not a scenario", "allowed values are")),
    ("target-mismatch", "scenario: {target: moon}\n",
     ("sets scenario.target = 'moon', but 'descent-mars' is a mars scenario",
      "sgo-drake simulate descent-moon --config", "remove scenario.target")),
]


@pytest.mark.parametrize("content, fragments", [c[1:] for c in CONFIGS],
                         ids=[c[0] for c in CONFIGS])
def test_bad_config_file_exits_2_naming_the_file(content, fragments, tmp_path, capsys, out):
    if content is None:
        path = str(tmp_path / "missing.yaml")
    elif content == "DIR":
        path = str(tmp_path)
    else:
        path = _write(tmp_path, "params.yaml", content)
    start = time.perf_counter()
    line = _check(["simulate", "descent-mars", "--config", path, "--out", out], capsys, 2,
                  f"sgo-drake simulate: error: --config {path}", *fragments)
    assert time.perf_counter() - start < 5.0, line
    assert not Path(out).exists()


def test_config_without_scenario_name_applies_to_the_scenario(tmp_path):
    path = _write(tmp_path, "p.yaml", "params: {rig: {m_l: 40}}\n")
    config = resolve_run("descent-mars", config_file=path)
    assert config.scenario_name == "descent-mars" and config.params.rig.m_l == 40
    assert config.scenario.target == "mars"


def test_config_of_the_same_scenario_keeps_its_own_target(tmp_path):
    """A file whose scenario_name matches is the scenario's, even with another target."""
    text = dump_run_config(resolve_run("descent-mars", overrides=["scenario.target=moon"]))
    config = resolve_run("descent-mars", config_file=_write(tmp_path, "p.yaml", text))
    assert config.scenario_name == "descent-mars" and config.scenario.target == "moon"


# --------------------------------------------------------------------------------------
# The run budget: refused before anything is built.

BUDGETS = [
    ("t-final-option", ["--t-final", "1e9"], ("--t-final: t_final = 1e+09 s is too long",
                                             "run budget of 600 s", "--allow-long")),
    ("t-final-set", ["--set", "t_final=1e9"], ("t_final (from --config or --set)",
                                               "too long", "--allow-long")),
    ("t-final-config", ["--config", "CONFIG"], ("t_final (from --config or --set)",
                                                "expected wall time about 1e+05 s")),
]


@pytest.mark.parametrize("extra, fragments", [c[1:] for c in BUDGETS],
                         ids=[c[0] for c in BUDGETS])
def test_t_final_over_the_budget_is_refused_at_once(extra, fragments, tmp_path, capsys, out):
    if "CONFIG" in extra:
        extra = ["--config", _write(tmp_path, "p.yaml", "scenario: {t_final: 1.0e+5}\n")]
    for command in ("simulate", "compare"):
        start = time.perf_counter()
        _check([command, "descent-moon", *extra, "--out", out], capsys, 2, *fragments)
        assert time.perf_counter() - start < 1.0


def test_allow_long_lifts_the_budget_check():
    config = resolve_run("descent-moon", t_final=1e4)
    _raises(lambda: check_budget(config), ValueError, "t_final = 10000 s is too long")
    check_budget(config, allow_long=True)


def test_allow_long_reaches_simulate(capsys, out):
    """700 s is over the budget: with --allow-long the run starts (simulate would refuse
    it otherwise) and the descent ends at touchdown, 1.107 s: a failed run, exit 1."""
    _check(["simulate", "descent-moon", "--t-final", "700", "--allow-long", "--out", out],
           capsys, 1, "the load reached the landing support at t = 1.107 s",
           "(no output written)")
    assert not Path(out).exists()


# --------------------------------------------------------------------------------------
# The output location: refused before the run, naming --out and the reason.


def test_out_under_a_file_is_refused(tmp_path, capsys):
    blocker = _write(tmp_path, "file", "x")
    for argv in (["simulate", "descent-moon", "--t-final", "0.01"],
                 ["linearize", "descent-moon"], ["reproduce", "--only", "observer"]):
        _check(argv + ["--out", blocker + "/run"], capsys, 2, f"--out {blocker}/run cannot be "
               "created", f"{blocker} is not a folder")
    _check(["draw", "descent-moon", "--out", blocker + "/d.svg"], capsys, 2,
           "--out", "is not a folder")


def test_out_in_proc_is_refused(capsys):
    _check(["simulate", "descent-moon", "--t-final", "0.01", "--out", "/proc/sgo-nope/run"],
           capsys, 2, "--out /proc/sgo-nope/run is not writable", "cannot create an entry in")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="root writes into read-only folders")
def test_out_in_a_read_only_folder_is_refused(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        _check(["simulate", "descent-moon", "--t-final", "0.01", "--out",
                str(locked / "run")], capsys, 2, "is not writable", "Permission denied")
    finally:
        locked.chmod(0o755)
    assert not list(locked.iterdir())


# --------------------------------------------------------------------------------------
# linearize --at, draw and reproduce options.

OPTIONS = [
    ("at-negative", ["linearize", "descent-moon", "--at", "-1"],
     ("--at (t_operating) = -1.0 s is invalid", "allowed range is [0, 1.1] s")),
    ("at-beyond", ["linearize", "descent-moon", "--at", "100"],
     ("--at", "allowed range is [0, 1.1] s", "t_final = 1.1 s")),
    ("at-nan", ["linearize", "descent-moon", "--at", "nan"], ("--at", "= nan s", "[0, 1.1]")),
    ("at-past-touchdown", ["linearize", "mission-moon", "--phase", "descent", "--at", "1.5"],
     ("--at", "[0, 1.107] s", "touchdown")),
    ("at-for-landing", ["linearize", "landing-moon", "--at", "0.1"],
     ("--at", "invalid for the landing analysis", "leave --at out")),
    ("mission-without-phase", ["linearize", "mission-moon"], ("--phase", "descent",
                                                              "landing")),
    ("draw-negative-depth", ["draw", "descent-moon", "--max-depth", "-5", "--out", "OUT.svg"],
     ("--max-depth = -5 is invalid", "[0, inf)")),
    ("draw-extension", ["draw", "descent-moon", "--out", "OUT.txt"],
     ("--out", ".svg, .png, .pdf")),
    ("reproduce-no-jobs", ["reproduce", "--jobs", "0"], ("--jobs = 0", "[1, inf)")),
]


@pytest.mark.parametrize("argv, fragments", [c[1:] for c in OPTIONS],
                         ids=[c[0] for c in OPTIONS])
def test_bad_option_values_exit_2(argv, fragments, capsys, tmp_path):
    argv = argv if "--out" in argv else argv + ["--out", "OUT"]
    _check(_argv(argv, tmp_path), capsys, 2, *fragments)
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------------------
# Run failures, interrupts and internal errors.


def test_strict_law_is_stopped_by_the_watchdog_within_10_s(capsys, out):
    """eq. 20 chatters (steps of ~4e-8 s): on the compiled backend the pace alone would let
    it run for minutes, so the tiny-step rule stops it."""
    start = time.perf_counter()
    _check(["simulate", "descent-moon", "--set", "descent.law=strict", "--out", out], capsys,
           1, "sgo-drake simulate: error: the run stalled: 100000 integrator steps in a row "
           "shorter than 1e-07 s", "(no output written)")
    assert time.perf_counter() - start < 10.0
    assert not Path(out).exists()


def test_internal_error_is_one_line_and_exit_1(monkeypatch, capsys, out):
    import sgo_drake.scenarios

    def boom(*args, **kwargs):
        raise RuntimeError("boom\n  second line")

    monkeypatch.setattr(sgo_drake.scenarios, "run", boom)
    line = _check(["simulate", "descent-moon", "--out", out], capsys, 1)
    assert line == ("sgo-drake simulate: error: internal error: RuntimeError: boom second "
                    "line (run with --debug for the traceback)")


@pytest.mark.parametrize("how", ["flag", "flag-after-command", "env"])
def test_debug_prints_the_traceback_then_the_line(how, monkeypatch, capsys, out):
    import sgo_drake.scenarios

    def boom(*args, **kwargs):
        raise KeyError("missing")

    monkeypatch.setattr(sgo_drake.scenarios, "run", boom)
    argv = ["simulate", "descent-moon", "--out", out]
    if how == "flag":
        argv = ["--debug"] + argv
    elif how == "flag-after-command":
        argv = argv[:2] + ["--debug"] + argv[2:]
    else:
        monkeypatch.setenv("SGO_DRAKE_DEBUG", "1")
    rc, err = _cli(argv, capsys)
    assert rc == 1
    assert err.startswith("Traceback") and "KeyError: 'missing'" in err
    assert err.splitlines()[-1].startswith("sgo-drake simulate: error: internal error: "
                                           "KeyError")


def test_keyboard_interrupt_exits_130_in_one_line(monkeypatch, capsys, out):
    import sgo_drake.scenarios

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sgo_drake.scenarios, "run", interrupted)
    line = _check(["simulate", "descent-moon", "--out", out], capsys, 130)
    assert line == "sgo-drake simulate: interrupted (no output written)"


def test_os_error_while_writing_is_a_failed_run(monkeypatch, capsys, tmp_path):
    import contextlib

    import sgo_drake.output

    @contextlib.contextmanager
    def full_disk(out_dir, force=False):
        raise OSError(28, "No space left on device", str(out_dir))
        yield  # pragma: no cover

    monkeypatch.setattr(sgo_drake.output, "atomic_output_dir", full_disk)
    out = str(tmp_path / "run")
    _check(["simulate", "descent-moon", "--t-final", "0.01", "--out", out], capsys, 1,
           "No space left on device", out, "(no output written)")


def test_a_huge_message_is_cut_to_the_limit(monkeypatch, capsys, out):
    import sgo_drake.scenarios

    def verbose(*args, **kwargs):
        raise ValueError("x\n" * 5000)

    monkeypatch.setattr(sgo_drake.scenarios, "run", verbose)
    line = _check(["simulate", "descent-moon", "--out", out], capsys, 2)
    assert len(line) == MESSAGE_LIMIT and line.endswith("...")


# --------------------------------------------------------------------------------------
# The Python API: exceptions of the right type naming the field and what is allowed.

API = [
    ("resolve-unknown-scenario", lambda: resolve_run("descent-venus"), ValueError,
     ("scenario = 'descent-venus'", "allowed values are", "descent-moon")),
    ("resolve-overrides-str", lambda: resolve_run("descent-moon", overrides="rig.m_l=3"),
     ParameterTypeError, ("overrides", "expected a list of KEY=VALUE")),
    ("resolve-bad-controller", lambda: resolve_run("landing-moon", controller="nope"),
     ValueError, ("controller = 'nope'", "allowed values are")),
    ("resolve-plant-for-landing", lambda: resolve_run("landing-moon", plant="reduced"),
     ValueError, ("plant = 'reduced' is invalid for landing", "full")),
    ("override-not-str", lambda: apply_override(default_run("descent-moon"), 3),
     ParameterTypeError, ("--set 3", "expected a KEY=VALUE str")),
    ("override-scenario-name",
     lambda: apply_override(default_run("descent-moon"), "scenario_name=x"), ValueError,
     ("scenario_name cannot be set",)),
    ("override-alias", lambda: apply_override(default_run("descent-moon"), "rig.m_l=*x"),
     YamlInputError, ("YAML aliases are not allowed",)),
    ("load-data-not-str", lambda: load_yaml(SgoParams, data=b"rig: {}"), TypeError,
     ("expected a str",)),
    ("load-both-sources", lambda: load_yaml(SgoParams, data="a: 1", filename="x.yaml"),
     ValueError, ("exactly one of data= or filename=",)),
    ("load-billion-laughs", lambda: load_yaml(SgoParams, data=BILLION_LAUGHS), YamlInputError,
     ("YAML aliases are not allowed in parameter files",)),
    ("load-too-large", lambda: load_yaml(SgoParams, data="#" * (MAX_YAML_BYTES + 1)),
     YamlInputError, ("larger than",)),
    ("load-syntax", lambda: load_yaml(SgoParams, data="rig: {m_l: 3\n"), YamlInputError,
     ("not valid YAML", "line")),
    ("load-type", lambda: load_yaml(SgoParams, data="rig: {m_l: [1]}"), ValueError,
     ("rig.m_l", "expected float")),
]


@pytest.mark.parametrize("make, exc, fragments", [c[1:] for c in API],
                         ids=[c[0] for c in API])
def test_api_refuses_bad_input(make, exc, fragments):
    _raises(make, exc, *fragments)


def test_yaml_input_errors_are_value_errors():
    assert issubclass(YamlInputError, ValueError)
    err = _raises(lambda: load_yaml(SgoParams, filename="/nonexistent/p.yaml"),
                  YamlInputError, "/nonexistent/p.yaml: cannot be read")
    assert err.startswith("/nonexistent/p.yaml")


@pytest.fixture(scope="module")
def closed_loop():
    from sgo_drake.scenarios import build

    return build(resolve_run("descent-moon", t_final=0.01))


@pytest.mark.parametrize("t_final, exc, fragments", [
    (math.nan, ValueError, ("t_final = nan is invalid", "(0, inf) s")),
    (math.inf, ValueError, ("t_final = inf is invalid",)),
    (-1.0, ValueError, ("t_final = -1.0 is invalid",)),
    (0, ValueError, ("t_final = 0 is invalid",)),
    (True, ValueError, ("t_final = True is invalid",)),
    ("1", ValueError, ("t_final = '1' is invalid",)),
    (1e9, ValueError, ("t_final = 1e+09 s is too long", "--allow-long")),
], ids=["nan", "inf", "negative", "zero", "bool", "str", "over-budget"])
def test_simulate_refuses_a_bad_t_final(closed_loop, t_final, exc, fragments):
    from sgo_drake.analysis.simulate import simulate

    _raises(lambda: simulate(closed_loop, t_final=t_final), exc, *fragments)


@pytest.mark.parametrize("field, value", [
    ("wall_time_s", 0.0), ("stall_s", -1.0), ("max_steps", 0), ("min_step_size", math.nan),
    ("assumed_realtime_rate", math.inf), ("wall_time_s", "600"), ("stall_s", True),
])
def test_run_budget_refuses_bad_fields(field, value):
    from sgo_drake.analysis.watchdog import RunBudget

    _raises(lambda: RunBudget(**{field: value}), ValueError, f"RunBudget.{field} = ",
            "allowed range is")


def test_simulate_refuses_a_non_budget(closed_loop):
    from sgo_drake.analysis.simulate import simulate

    _raises(lambda: simulate(closed_loop, budget={"wall_time_s": 1}), TypeError,
            "budget = ", "expected a RunBudget")


# --------------------------------------------------------------------------------------
# End to end through a real process: exit codes, stderr, and Ctrl-C.


def _run(argv, **kwargs):
    return subprocess.run([sys.executable, "-m", "sgo_drake.cli", *argv], capture_output=True,
                          text=True, timeout=60, **kwargs)


@pytest.mark.parametrize("argv, code, fragment", [
    (["simulate", "descent-venus", "--out", "x"], 2, "invalid choice: 'descent-venus'"),
    (["simulate", "descent-moon", "--set", "rig.m_l=-1", "--out", "x"], 2, "RigParams.m_l"),
    (["simulate", "descent-moon", "--t-final", "1e9", "--out", "x"], 2, "too long"),
], ids=["usage", "bad-set", "budget"])
def test_exit_codes_end_to_end(argv, code, fragment, tmp_path):
    proc = _run(argv, cwd=tmp_path)
    assert proc.returncode == code, proc.stderr
    assert fragment in _one_line(proc.stderr)
    assert not (tmp_path / "x").exists()


@pytest.mark.skipif(os.name != "posix", reason="SIGINT to a child process")
def test_sigint_exits_130_and_leaves_nothing(tmp_path):
    """A landing run (descent-moon would end at touchdown, 1.1 s) of 500 s, interrupted."""
    out = tmp_path / "D"
    proc = subprocess.Popen([sys.executable, "-m", "sgo_drake.cli", "simulate", "landing-moon",
                             "--t-final", "500", "--allow-long", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(3.0)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert _one_line(err) == "sgo-drake simulate: interrupted (no output written)"
    assert not out.exists()
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".D.tmp-")]
