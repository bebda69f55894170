"""The commands ``simulate``, ``compare``, ``linearize``, ``reproduce`` and ``draw`` of
the ``sgo-drake`` command line (registered by :func:`sgo_drake.cli.parser.make_parser`),
with the checks they make before a run (the run budget, the output location) and the
summary ``simulate`` prints. Heavy modules (pydrake, matplotlib) are imported inside the
functions, so ``sgo-drake --help`` starts fast."""

from __future__ import annotations

import json
import os
import sys

from sgo_drake.cli.errors import CommandFailed, instance_of


def json_safe(value):
    """The package's JSON convention (:func:`sgo_drake.output.json_value`): inf as "inf"."""
    from sgo_drake.output import json_value

    return json_value(value)


def _wall_clock_block(result) -> dict:
    """The run's machine-dependent numbers, for a separate ``wall_clock`` block."""
    from sgo_drake.analysis.metrics import wall_clock_metrics

    return {k: json_safe(v) for k, v in wall_clock_metrics(result).items()}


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


def cmd_simulate(args) -> int:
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
               "metrics": {k: json_safe(v) for k, v in metrics.items()},
               "wall_clock": _wall_clock_block(result),
               "run": {k: json_safe(v) for k, v in result.info.items()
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


def cmd_compare(args) -> int:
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
    table = {name: {k: json_safe(v) for k, v in m.items()} for name, m in metrics.items()}
    wall = {name: wall_clock_metrics(r) for name, r in results.items()}
    params = config.params
    args.stage = "write"
    with atomic_output_dir(args.out, args.force) as tmp:
        (tmp / "comparison.json").write_text(json.dumps(
            {"scenario": config.scenario_name, "phase": phase, "plant": config.plant,
             "disturbance": config.scenario.disturbance.kind,
             "t_final": config.scenario.t_final, "metrics": table,
             "wall_clock": {name: {k: json_safe(v) for k, v in w.items()}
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


def cmd_linearize(args) -> int:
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


def cmd_reproduce(args) -> int:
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


def cmd_draw(args) -> int:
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
        if instance_of(err, "sgo_drake.drawing", "GraphvizMissingError"):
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
