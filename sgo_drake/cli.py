"""The ``sgo-drake`` command line.

Exit codes: 0 success; 1 the run failed (the simulation diverged, stalled or ran past its
budget, writing the output failed, or an internal error); 2 bad usage or input (options,
parameters, parameter files, an output location that cannot be written); 130 interrupted
(Ctrl-C). Every failure is one line on stderr, ``sgo-drake <command>: error: ...``, saying
what to do; nothing is written for a failed run. ``--debug`` (before the command) or
``SGO_DRAKE_DEBUG=1`` also prints the traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

DISTURBANCES = ("none", "d1", "d2", "irregular")

#: Environment variable that turns on ``--debug`` (any value but "", 0, false, no, off).
DEBUG_ENV = "SGO_DRAKE_DEBUG"

#: Longest error line [characters]; longer messages are cut with "...".
MESSAGE_LIMIT = 500

#: Exit codes.
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130

#: The commands (named in an interrupt's line even before the arguments are parsed).
_COMMANDS = ("simulate", "compare", "linearize", "reproduce", "draw", "animate", "identify",
             "study")


class CommandFailed(Exception):
    """Ends a command with ``code`` and a one-line message (``main`` prints it)."""

    def __init__(self, message: str, code: int = EXIT_FAILED):
        super().__init__(message)
        self.code = code


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (exit 2), like every error."""

    def error(self, message):
        self.exit(EXIT_USAGE, _one_line(f"{self.prog}: error: {message} (see "
                                        f"`{self.prog} --help`)") + "\n")


def _one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """``text`` on one line (runs of whitespace, newlines included, become one space), cut
    to ``limit`` characters with "..."."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _debug_from_env() -> bool:
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no", "off")


def _instance_of(err, module: str, name: str) -> bool:
    """``isinstance(err, module.name)`` if that module is loaded (never imports it: the
    error may come from importing it)."""
    cls = getattr(sys.modules.get(module), name, None)
    return isinstance(cls, type) and isinstance(err, cls)


def _os_text(err: OSError) -> str:
    if err.strerror:
        name = f": {err.filename}" if err.filename is not None else ""
        return f"{err.strerror}{name}"
    return str(err)


def _failure(err: BaseException, stage: str) -> tuple:
    """(exit code, message after ``sgo-drake <command>: ``) of an exception of a command.

    ``stage`` is where the command was: ``input`` (reading options, parameters and files,
    checking the output location), ``run`` (building, simulating, analysing) or ``write``
    (writing the output). Bad input exits 2 wherever it is found; an OSError exits 2 while
    reading the input and 1 once the run has started (a full disk, a folder removed
    meanwhile: the run failed, not the input); a TypeError or KeyError is bad input while
    reading it and an internal error later.
    """
    if isinstance(err, CommandFailed):
        return err.code, f"error: {err}"
    if _instance_of(err, "sgo_drake.analysis.simulate", "SimulationError") or \
            _instance_of(err, "sgo_drake.analysis.watchdog", "WatchdogStop"):
        return EXIT_FAILED, f"error: {err} (no output written)"
    if _instance_of(err, "sgo_drake.drawing", "GraphvizMissingError"):
        return EXIT_USAGE, f"error: {err}"
    if isinstance(err, OSError):
        if stage == "input":
            return EXIT_USAGE, f"error: {_os_text(err)}"
        return EXIT_FAILED, f"error: {_os_text(err)} (no output written)"
    if isinstance(err, ValueError) or _instance_of(err, "yaml", "YAMLError"):
        return EXIT_USAGE, f"error: {err}"
    if isinstance(err, (TypeError, KeyError)) and stage == "input":
        return EXIT_USAGE, f"error: {err}"
    return EXIT_FAILED, (f"error: internal error: {type(err).__name__}: {err} (run with "
                         "--debug for the traceback)")


def _controller_names():
    from sgo_drake.catalog import CONTROLLER_NAMES  # no pydrake: --help starts fast

    return sorted(CONTROLLER_NAMES)


def _json_safe(value):
    """The package's JSON convention (:func:`sgo_drake.output.json_value`): inf as "inf"."""
    from sgo_drake.output import json_value

    return json_value(value)


def _wall_clock_block(result) -> dict:
    """The run's machine-dependent numbers, for a separate ``wall_clock`` block."""
    from sgo_drake.analysis.metrics import wall_clock_metrics

    return {k: _json_safe(v) for k, v in wall_clock_metrics(result).items()}


def _t_final_type(text: str) -> float:
    """argparse type of ``--t-final``: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed range is a finite "
                                         "number in (0, inf) s")
    return value


def _check_budget(config, args) -> None:
    """Refuse, before anything is built, a t_final that cannot fit the run budget."""
    from sgo_drake.scenarios import check_budget

    try:
        check_budget(config, getattr(args, "allow_long", False))
    except ValueError as err:
        origin = ("--t-final" if getattr(args, "t_final", None) is not None else
                  "t_final (from --config or --set)")
        raise ValueError(f"{origin}: {err}") from None


def _probe_output(out, directory: bool = True) -> None:
    """Refuse (ValueError naming ``--out``) an output location that cannot be written.

    The final write creates missing parent folders and a hidden temporary entry in the
    parent (``sgo_drake.output``); this creates and removes such an entry (a folder, or a
    file for ``directory=False``, with ``os.mkdir``/``os.open(O_CREAT | O_EXCL)``) in
    the nearest existing ancestor of ``out``, before anything runs.
    """
    import secrets
    from pathlib import Path

    shown = str(out)
    try:
        target = Path(out).resolve()
    except (OSError, RuntimeError) as err:  # a symlink loop
        raise ValueError(f"--out {shown} is invalid: {err}") from None
    parent = target.parent
    while not os.path.lexists(parent) and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"--out {shown} cannot be created: {parent} is not a folder")
    as_folder = directory or parent != target.parent  # the write makes folders here
    probe = parent / f".{target.name or 'out'}.probe-{secrets.token_hex(4)}"
    try:
        if as_folder:
            os.mkdir(probe, 0o777)
        else:
            os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as err:
        raise ValueError(f"--out {shown} is not writable: cannot create an entry in "
                         f"{parent}: {err.strerror or err}") from None
    try:
        os.rmdir(probe) if as_folder else os.unlink(probe)
    except OSError:
        pass


def _live_view(args, config):
    """``--meshcat``: (a Meshcat on 127.0.0.1 posing the rig while the run goes, the config),
    the run paced at ``simulator_config.target_realtime_rate`` (1 if it is 0, so it can be
    watched; params.yaml records the rate used)."""
    if not args.meshcat:
        return None, config
    from dataclasses import replace

    from sgo_drake.params import copy_simulator_config
    from sgo_drake.visualization.rig import start_meshcat

    cfg = config.scenario.simulator_config
    if cfg.target_realtime_rate == 0:
        cfg = copy_simulator_config(cfg)
        cfg.target_realtime_rate = 1.0
        config = replace(config, scenario=replace(config.scenario, simulator_config=cfg))
    meshcat = start_meshcat()
    print(f"sgo-drake simulate: Meshcat live view at {meshcat.web_url()} (paced at "
          f"{cfg.target_realtime_rate:g}x real time)", file=sys.stderr, flush=True)
    return meshcat, config


def _cmd_simulate(args) -> int:
    from sgo_drake.analysis.metrics import WALL_CLOCK_KEYS
    from sgo_drake.output import atomic_output_dir, check_output_dir
    from sgo_drake.scenarios import SCENARIOS, dump_run_config, resolve_run, run

    config = resolve_run(args.scenario, controller=args.controller, plant=args.plant,
                         disturbance=args.disturbance, t_final=args.t_final,
                         config_file=args.config, overrides=args.set or (),
                         pam_law=args.pam_law, command="simulate")
    _check_budget(config, args)
    _probe_output(args.out)
    check_output_dir(args.out, args.force)
    meshcat, config = _live_view(args, config)
    args.stage = "run"
    result, metrics = run(config, allow_long=args.allow_long, progress=args.progress,
                          meshcat=meshcat, backend=args.backend)
    summary = {"scenario": config.scenario_name, "controller": config.controller,
               "plant": config.plant, "target": config.scenario.target,
               "disturbance": config.scenario.disturbance.kind,
               "t_final": config.scenario.t_final,
               "metrics": {k: _json_safe(v) for k, v in metrics.items()},
               "wall_clock": _wall_clock_block(result),
               "run": {k: _json_safe(v) for k, v in result.info.items()
                       if k not in WALL_CLOCK_KEYS}}
    from sgo_drake.plotting import descent_figure, landing_figure, save_figure

    args.stage = "write"
    with atomic_output_dir(args.out, args.force) as tmp:
        result.write_csv(tmp / "signals.csv")
        (tmp / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
        (tmp / "params.yaml").write_text(dump_run_config(config))
        title = (f"{config.scenario_name}, {config.controller}, {config.plant} plant, "
                 f"disturbance {config.scenario.disturbance.kind}")
        if SCENARIOS[config.scenario_name].phase == "descent":
            fig = descent_figure(result, title, config.params.descent.T_p,
                                 T_o=config.params.observer.T_o)
        else:
            fig = landing_figure(result, title, metrics.get("touchdown_time"),
                                 config.params.landing.T_d)
        save_figure(fig, tmp / "plot.png")
    _print_summary(summary, args.out)
    return 0


def _sets(args, dotted_key: str) -> bool:
    """Whether a ``--set`` of ``args`` sets the parameter ``dotted_key``, in any spelling."""
    from sgo_drake.scenarios import override_sets

    return any(override_sets(a, dotted_key) for a in args.set or ())


def _cmd_compare(args) -> int:
    from sgo_drake.output import atomic_output_dir, check_output_dir
    from sgo_drake.scenarios import SCENARIOS, compare, compare_disturbance, resolve_run

    if _sets(args, "controller"):
        raise ValueError("--set controller has no effect on compare, which runs each of "
                         "--controllers: give the controllers with --controllers")
    disturbance = args.disturbance
    if disturbance is None and not args.config and \
            not _sets(args, "scenario.disturbance.kind"):
        disturbance = compare_disturbance(args.scenario)  # d2 for the descent
    config = resolve_run(args.scenario, plant=args.plant, disturbance=disturbance,
                         t_final=args.t_final, config_file=args.config,
                         overrides=args.set or (), command="compare")
    _check_budget(config, args)
    _probe_output(args.out)
    check_output_dir(args.out, args.force)
    args.stage = "run"
    results, metrics = compare(config, args.controllers, allow_long=args.allow_long,
                               progress=args.progress, backend=args.backend)
    from sgo_drake.analysis.metrics import wall_clock_metrics
    from sgo_drake.plotting import comparison_figure, save_figure
    from sgo_drake.scenarios import comparison_markdown

    phase = SCENARIOS[config.scenario_name].phase
    table = {name: {k: _json_safe(v) for k, v in m.items()} for name, m in metrics.items()}
    wall = {name: wall_clock_metrics(r) for name, r in results.items()}
    params = config.params
    args.stage = "write"
    with atomic_output_dir(args.out, args.force) as tmp:
        (tmp / "comparison.json").write_text(json.dumps(
            {"scenario": config.scenario_name, "phase": phase, "plant": config.plant,
             "disturbance": config.scenario.disturbance.kind,
             "t_final": config.scenario.t_final, "metrics": table,
             "wall_clock": {name: {k: _json_safe(v) for k, v in w.items()}
                            for name, w in wall.items()}}, indent=2) + "\n")
        markdown = comparison_markdown(config, metrics, wall_clock=wall)
        (tmp / "comparison.md").write_text(markdown)
        title = (f"{config.scenario_name}, {config.plant} plant, disturbance "
                 f"{config.scenario.disturbance.kind}")
        fig = comparison_figure(results, title, params.descent.T_p, T_o=params.observer.T_o,
                                T_d=params.landing.T_d, phase=phase)
        save_figure(fig, tmp / "comparison.png")
    print(markdown, end="")
    print(f"wrote {args.out}/comparison.png, comparison.md, comparison.json")
    return 0


def _cmd_linearize(args) -> int:
    from dataclasses import replace

    from sgo_drake.analysis.frequency import MARGIN_KEYS, write_loop_analysis
    from sgo_drake.output import atomic_output_dir, check_output_dir
    from sgo_drake.scenarios import linearize, resolve_run

    config = resolve_run(args.scenario, controller=args.controller, plant=args.plant,
                         config_file=args.config, overrides=args.set or (),
                         pam_law=args.pam_law, command="linearize")
    if not _sets(args, "scenario.disturbance.kind"):  # the loop is analysed undisturbed
        scenario = config.scenario
        config = replace(config, scenario=replace(
            scenario, disturbance=replace(scenario.disturbance, kind="none")))
    _probe_output(args.out)
    check_output_dir(args.out, args.force)
    args.stage = "run"
    analysis, info = linearize(config, break_signal=args.break_signal,
                               t_operating=args.at, phase=args.phase)
    title = (f"{config.scenario_name} ({info['phase']}), {config.controller}, "
             f"{config.plant} plant: loop broken at {args.break_signal}")
    args.stage = "write"
    with atomic_output_dir(args.out, args.force) as tmp:
        write_loop_analysis(analysis, tmp, info, title)
    print(f"{config.scenario_name} ({info['phase']}) | controller {config.controller} | plant "
          f"{config.plant} | loop broken at {args.break_signal} | {info['operating_point']}")
    for key in MARGIN_KEYS:
        print(f"  {key:24s} {analysis.margins[key]}")
    print(f"wrote {args.out}/closed_loop.npz, loop.npz, margins.json, bode.png")
    return 0


def _cmd_reproduce(args) -> int:
    from sgo_drake.output import check_output_dir
    from sgo_drake.reproduction import reproduce

    _probe_output(args.out)
    check_output_dir(args.out, args.force)  # reproduce takes over this reservation
    args.stage = "run"  # reproduce checks its options before any simulation (exit 2)
    claims = reproduce(args.out, only=args.only, jobs=args.jobs, force=args.force,
                       backend=args.backend)
    held = sum(c.holds for c in claims)
    for c in claims:
        print(f"  [{'yes' if c.holds else 'no '}] {c.paper}: {c.claim}: {c.ours:.4g} {c.unit}")
        if c.best_law_29:
            print(f"        {c.best_law_29}")
    print(f"{held} of {len(claims)} claims hold; wrote {args.out}/summary.md, summary.json, "
          "the figures and runs/")
    return 0


def _cmd_draw(args) -> int:
    from sgo_drake.drawing import check_max_depth, draw_diagram, output_format
    from sgo_drake.output import check_output_file
    from sgo_drake.scenarios import resolve_run

    output_format(args.out)
    check_max_depth(args.max_depth)
    check_output_file(args.out, args.force)
    _probe_output(args.out, directory=False)
    config = resolve_run(args.scenario, controller=args.controller, command="draw")
    args.stage = "run"
    try:
        out = draw_diagram(config, args.out, max_depth=args.max_depth, force=args.force)
    except RuntimeError as err:
        if _instance_of(err, "sgo_drake.drawing", "GraphvizMissingError"):
            raise
        raise CommandFailed(f"{err} (no output written)") from err  # dot failed
    print(f"wrote {out}")
    return 0


def _print_summary(summary: dict, out) -> None:
    m = summary["metrics"]
    print(f"{summary['scenario']} | controller {summary['controller']} | plant "
          f"{summary['plant']} | disturbance {summary['disturbance']} | "
          f"{summary['t_final']:g} s simulated")
    for key in ("force_error_max", "force_error_max_after_Tp", "velocity_error_max_after_Tp",
                "observer_error_max_after_To", "settling_time_force", "torque_saturated_s",
                "touchdown_time", "touchdown_speed", "max_compression",
                "landing_force_error_max", "force_error_at_touchdown_instant",
                "landing_force_error_max_after_Td", "landing_velocity_max_after_Td",
                "meets_specs_after_Td", "pressure_saturated_s", "pam_left_valid_range",
                "stroke_exceeded", "qp_failures", "qp_failures_landing"):
        if key in m and m[key] is not None:
            print(f"  {key:32s} {_summary_text(m[key])}")
    wall = summary.get("wall_clock") or {}
    if wall:
        print("  wall clock (machine-dependent):")
        for key, value in wall.items():
            if value is not None:
                print(f"    {key:30s} {_summary_text(value)}")
    print(f"wrote {out}/signals.csv, metrics.json, params.yaml, plot.png")


def _summary_text(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float)):
        return f"{value:.6g}"
    return str(value)


def _add_run_options(sub_parser) -> None:
    """--out, --force, --set and --config, shared by simulate, compare and linearize."""
    sub_parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    sub_parser.add_argument("--force", action="store_true",
                            help="replace --out if it exists and is not empty")
    sub_parser.add_argument(
        "--set", action="append", metavar="KEY=VALUE",
        help="override one parameter, e.g. rig.m_l=50, descent.k=10, "
             "observer.gain_form=tangent, t_final=0.5, sensors.sample_period=2e-4, "
             "simulator_config.integration_scheme=radau3 (repeatable)")
    sub_parser.add_argument("--config", metavar="FILE.yaml",
                            help="a params.yaml of an earlier run of this SCENARIO (applied "
                                 "before the options and --set; a file written for another "
                                 "scenario is refused; without scenario_name its parameters "
                                 "apply to SCENARIO); at most 1 MiB, no YAML aliases, "
                                 "anchors or tags")


def _add_allow_long(sub_parser) -> None:
    sub_parser.add_argument("--allow-long", action="store_true",
                            help="run a t_final whose expected wall time exceeds the run "
                                 "budget (600 s at 1 simulated s per wall s); the watchdog "
                                 "still stops a diverged or stalled run")
    sub_parser.add_argument("--progress", action=argparse.BooleanOptionalAction,
                            default=None,
                            help="a progress line on stderr for runs longer than about 2 s "
                                 "(default: only when stderr is a terminal)")


def _version_text() -> str:
    """sgo-drake's version and the installed Drake's, read without importing pydrake."""
    from importlib import metadata

    from sgo_drake import __version__

    try:
        drake = metadata.version("drake")
    except metadata.PackageNotFoundError:
        drake = "not installed"
    return f"sgo-drake {__version__} (drake {drake}, Python {sys.version.split()[0]})"


def _add_backend(sub_parser) -> None:
    from sgo_drake.catalog import BACKENDS

    sub_parser.add_argument(
        "--backend", choices=BACKENDS, default="compiled",
        help="compiled (default): the loop's continuous laws fused into C++ "
             "SymbolicVectorSystems, derived from the same LeafSystems; python: the "
             "diagram as built. Same integrator, same signals; metrics.json's run block "
             "says which ran")


def make_parser() -> argparse.ArgumentParser:
    from sgo_drake.catalog import SCENARIOS  # no pydrake: --help starts fast

    parser = _Parser(
        prog="sgo-drake",
        description="Simulate and analyse suspension-based gravity offloading rigs "
                    "(Yan et al., Aerospace 2025) on Drake. Exit codes: 0 done, 1 the run "
                    "failed, 2 bad usage or input, 130 interrupted.")
    parser.add_argument("--version", action="version", version=_version_text())
    parser.add_argument("--debug", action="store_true",
                        help=f"print the traceback of an error too (also {DEBUG_ENV}=1); "
                             "give it before the command")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    sim = sub.add_parser(
        "simulate", help="simulate one scenario and write signals, metrics, params, plot",
        description="Simulate one scenario with one controller. Writes into --out: "
                    "signals.csv (one column per signal, units in brackets), metrics.json, "
                    "params.yaml (every resolved parameter; reload with --config) and "
                    "plot.png. Scenarios: " + "; ".join(
                        f"{k}: {v.description}" for k, v in SCENARIOS.items()))
    sim.add_argument("scenario", choices=sorted(SCENARIOS), help="scenario name")
    sim.add_argument("--controller", choices=_controller_names(), default=None,
                     help="motor controller (default: pdtrc, the paper's PdT robust control)")
    sim.add_argument("--disturbance", choices=DISTURBANCES, default=None,
                     help="d1, d2: drum torque (N m) of paper Section 4.1; irregular: seeded "
                          "band-limited force on the load (20 N peak); default none")
    sim.add_argument("--plant", choices=("reduced", "full"), default=None,
                     help="reduced: the paper's eq. 7 (rigid PAM); full: the two-DOF rig with "
                          "PAM and landing support (default: reduced for descent, full for "
                          "landing and mission, which need it)")
    sim.add_argument("--t-final", type=_t_final_type, default=None, metavar="S",
                     help="simulated time in seconds, > 0 (default: the scenario's)")
    sim.add_argument("--pam-law", choices=("pdt", "force_tracking", "constant"), default=None,
                     help="landing PAM law with pdtrc: pdt (eq. 29, default), force_tracking "
                          "(invert the force map for F_s), constant (u0)")
    _add_run_options(sim)
    _add_allow_long(sim)
    sim.add_argument("--meshcat", action="store_true",
                     help="show the rig live in Meshcat (a local server on 127.0.0.1; the URL "
                          "is printed) while the run goes, paced at real time unless "
                          "simulator_config.target_realtime_rate says otherwise")
    _add_backend(sim)
    sim.set_defaults(func=_cmd_simulate)

    cmp_ = sub.add_parser(
        "compare", help="run PdTRC and the baselines on one scenario, side by side",
        description="Run several controllers on one scenario. Writes into --out: "
                    "comparison.png, comparison.md and comparison.json. Descent scenarios: "
                    "force and velocity errors against the paper's claims, descent metrics "
                    "(after T_p, T_o). Landing scenarios: F_p - F_s and the load velocity "
                    "zoomed on the landing, landing metrics (after touchdown, after T_d). "
                    "Mission scenarios: both plots, landing metrics. Wall-clock numbers "
                    "(wall time, real-time factor, QP solves slower than the period) are "
                    "kept apart: a 'wall clock (machine-dependent)' section and block.")
    cmp_.add_argument("scenario", choices=sorted(SCENARIOS), help="scenario name")
    cmp_.add_argument("--controllers", nargs="+", choices=_controller_names(),
                      default=["pdtrc", "ffpid", "ofmpc"], metavar="C",
                      help="controllers to compare (default: pdtrc ffpid ofmpc)")
    cmp_.add_argument("--disturbance", choices=DISTURBANCES, default=None,
                      help="disturbance (default: the scenario's default: d2, the paper's "
                           "Figs. 6-7, for descent scenarios; the scenario's own for landing "
                           "and mission scenarios: none, irregular for rejection-moon; with "
                           "--config, the file's)")
    cmp_.add_argument("--plant", choices=("reduced", "full"), default=None,
                      help="plant model (default: reduced, the paper's eq. 7, for descent; "
                           "full for landing and mission, which need it)")
    cmp_.add_argument("--t-final", type=_t_final_type, default=None, metavar="S",
                      help="simulated time in seconds, > 0 (default: the scenario's)")
    _add_run_options(cmp_)
    _add_allow_long(cmp_)
    _add_backend(cmp_)
    cmp_.set_defaults(func=_cmd_compare)

    lin = sub.add_parser(
        "linearize", help="linearise a closed loop: matrices, loop transfer, margins, Bode",
        description="Linearise a closed loop with Drake's Linearize. Descent scenarios: at a "
                    "snapshot of the trajectory (--at; the reference ramps), PdTRC inside "
                    "its boundary layer. Landing scenarios: at the rest point at the static "
                    "sag (trim), the PdT PAM law with a boundary layer. Mission scenarios: "
                    "give --phase descent or landing (the supervisor's phase is fixed on an "
                    "input). The loop is opened at --break: the exported input is the signal "
                    "on the plant side of the cut, which also feeds the controllers' applied-"
                    "signal inputs (tau_applied of the observer, FF-PID's anti-windup, the "
                    "MPC's estimator; pressure_applied); every other path stays closed. "
                    "Writes closed_loop.npz, loop.npz (arrays A, B, C, D, state_names, "
                    "input_names, output_names), margins.json and bode.png. Sampled "
                    "controllers are refused: set sensors.sample_period=0 (the descent "
                    "OF-MPC is analysed through its unconstrained linear law; the landing "
                    "OF-MPC is refused).")
    lin.add_argument("scenario", choices=sorted(SCENARIOS), help="scenario name")
    lin.add_argument("--controller", choices=_controller_names(), default=None,
                     help="controller (default pdtrc)")
    lin.add_argument("--plant", choices=("reduced", "full"), default=None,
                     help="plant model (default reduced)")
    lin.add_argument("--break", dest="break_signal",
                     choices=("tau", "omega", "pressure", "force"), default="tau",
                     help="signal at which the loop is opened (default tau, the motor torque; "
                          "descent: tau, omega; landing and mission: tau, pressure, force)")
    lin.add_argument("--phase", choices=("descent", "landing"), default=None,
                     help="mission scenarios: the phase to linearise, fixed on the "
                          "supervisor's input")
    lin.add_argument("--pam-law", choices=("pdt", "force_tracking", "constant"), default=None,
                     help="landing PAM law of pdtrc (default pdt, eq. 29)")
    lin.add_argument("--at", type=float, default=None, metavar="S",
                     help="descent snapshot time of the operating point, in [0, t_final] "
                          "and before touchdown (default 0.2 s; not for the landing)")
    _add_run_options(lin)
    lin.set_defaults(func=_cmd_linearize)

    rep = sub.add_parser(
        "reproduce", help="run the paper's figure set and check its claims",
        description="Run the paper's figures (Figs. 3-12) with the embedded defaults. Writes "
                    "into --out one PNG per figure, summary.md and summary.json (each claim "
                    "of the paper, our number, whether it holds) and runs/<scenario>-"
                    "<controller>-<disturbance>/ with signals.csv and params.yaml.")
    from sgo_drake.reproduction import FIGURES, default_jobs

    rep.add_argument("--out", default="out/reproduce", metavar="DIR",
                     help="output folder (default out/reproduce)")
    rep.add_argument("--only", nargs="+", choices=list(FIGURES), metavar="NAME",
                     help="figures to make: " + ", ".join(FIGURES) + " (default all)")
    rep.add_argument("--jobs", type=int, default=default_jobs(), metavar="N",
                     help="parallel processes (default min(2, cores))")
    rep.add_argument("--force", action="store_true",
                     help="replace --out if it exists and is not empty")
    _add_backend(rep)
    rep.set_defaults(func=_cmd_reproduce)

    drw = sub.add_parser(
        "draw", help="draw a scenario's built diagram as SVG, PNG or PDF (needs Graphviz)",
        description="Build the scenario's closed loop and render Drake's Graphviz "
                    "description of it with `dot`, in the format of --out's extension "
                    "(.svg: dot -Tsvg, .png: -Tpng, .pdf: -Tpdf). An existing file needs "
                    "--force.")
    drw.add_argument("scenario", choices=sorted(SCENARIOS), help="scenario name")
    drw.add_argument("--controller", choices=_controller_names(), default=None,
                     help="controller (default pdtrc)")
    drw.add_argument("--max-depth", type=int, default=1, metavar="N",
                     help="subdiagram levels to expand, >= 0 (default 1: the rig and the "
                          "signal logger as one block each; 2 opens them)")
    drw.add_argument("--out", required=True, metavar="FILE.{svg,png,pdf}",
                     help="output file; its extension picks the format")
    drw.add_argument("--force", action="store_true",
                     help="replace --out if it exists")
    drw.set_defaults(func=_cmd_draw)

    from sgo_drake.visualization.cli import add_animate_parser  # no Meshcat until it runs

    add_animate_parser(sub)
    from sgo_drake.identification.command import add_identify_parser

    add_identify_parser(sub)  # sgo-drake identify (issue 17): code in sgo_drake/identification
    from sgo_drake.studies.command import add_study_parser

    add_study_parser(sub)  # sgo-drake study: code in sgo_drake/studies
    for sub_parser in sub.choices.values():  # --debug after the command works too
        sub_parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                                help=argparse.SUPPRESS)
    return parser


def main(argv=None) -> int:
    """Run the command line ``argv``; return the exit code (see the module docstring).

    Every exception of a command becomes one line on stderr and an exit code
    (:func:`_failure`); KeyboardInterrupt (Ctrl-C) exits 130, SIGTERM/SIGHUP 128 + signum
    (``sgo_drake.output.Interrupted``), usage errors 2 (argparse's SystemExit).
    """
    # no matplotlib.use(): the figures are drawn without pyplot (sgo_drake.plotting)
    command, args, debug = None, None, _debug_from_env()
    words = sys.argv[1:] if argv is None else list(argv)
    command = next((w for w in words if isinstance(w, str) and w in _COMMANDS), None)
    try:
        parser = make_parser()
        args = parser.parse_args(argv)
        command, debug = args.command, debug or args.debug
        args.stage = "input"
        with _signals_as_exceptions(), _warnings_as_lines(command):
            return args.func(args)
    except KeyboardInterrupt:
        return _report(command, debug, EXIT_INTERRUPTED, "interrupted (no output written)")
    except SystemExit as err:
        if not _instance_of(err, "sgo_drake.output", "Interrupted"):
            raise  # argparse: --help, --version, a usage error (already one line)
        return _report(command, debug, err.code, f"{err} (no output written)")
    except Exception as err:
        code, message = _failure(err, getattr(args, "stage", "input"))
        return _report(command, debug, code, message)
    except BaseException as err:  # the watchdog's WatchdogStop, if it ever escaped
        if not _instance_of(err, "sgo_drake.analysis.watchdog", "WatchdogStop"):
            raise
        code, message = _failure(err, "run")
        return _report(command, debug, code, message)
    finally:
        _release_reservations()


def _report(command, debug: bool, code: int, message: str) -> int:
    """Print ``message`` as the one error line (after the traceback with ``debug``)."""
    if debug:
        import traceback

        traceback.print_exc()
    prefix = f"sgo-drake {command}" if command else "sgo-drake"
    print(_one_line(f"{prefix}: {message}"), file=sys.stderr, flush=True)
    return code


def _warnings_as_lines(command):
    """Within the command, a warning (e.g. the compiled backend's fallback to the Python
    diagram) is one line on stderr; ``catch_warnings`` restores the caller's handler."""
    import contextlib
    import warnings

    @contextlib.contextmanager
    def scope():
        with warnings.catch_warnings():
            def show(message, category, filename, lineno, file=None, line=None):
                print(_one_line(f"sgo-drake {command}: warning: {message}"),
                      file=sys.stderr, flush=True)
            warnings.showwarning = show
            yield

    return scope()


def _signals_as_exceptions():
    """``sgo_drake.output.signals_as_exceptions()`` (SIGTERM/SIGHUP raise, so the
    temporary output is removed), or a no-op where it does not exist."""
    import contextlib

    from sgo_drake import output

    handler = getattr(output, "signals_as_exceptions", None)
    return handler() if handler is not None else contextlib.nullcontext()


def _release_reservations() -> None:
    """Release the output folders a command reserved and did not use (a failed run)."""
    release = getattr(sys.modules.get("sgo_drake.output"), "release_reservations", None)
    if release is not None:
        try:
            release()
        except Exception:  # noqa: BLE001 - never mask the command's own exit code
            pass


if __name__ == "__main__":
    sys.exit(main())
