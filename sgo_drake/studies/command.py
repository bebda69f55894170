"""``sgo-drake study SPEC.yaml --out DIR``: the command (registered by ``cli.make_parser``)."""

from __future__ import annotations

import sys


def _workers(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed range is an integer "
                                         "in [1, inf)")
    return value


def add_study_parser(sub) -> None:
    p = sub.add_parser(
        "study", help="run a Monte Carlo or grid study of one scenario from a YAML spec",
        description="Run every run of a study spec (scenario, controller, fixed set:, "
                    "vary: distributions with samples:, grid: or both crossed, seed, "
                    "metrics, time_limit_s, controller_model, pareto, or optimize:) and "
                    "write DIR/results.csv row by row, then results.parquet (with "
                    "pyarrow), summary.json, summary.md and the figures (histograms, "
                    "metric vs parameter, pass/fail map, worst runs, Pareto front). Failed, diverged and timed-out runs are rows too. "
                    "Exit 0 when the study completed, 2 for a bad spec, 130 on Ctrl-C "
                    "(rows written so far stay: --resume continues).")
    p.add_argument("spec", metavar="SPEC.yaml", help="study spec file")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--workers", type=_workers, default=None, metavar="N",
                   help="local worker processes (default: the CPU count; 1 runs in this "
                        "process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask distributed scheduler, e.g. tcp://host:8786 "
                        "(needs the dask extra)")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in DIR: finished runs are not run again")
    p.add_argument("--force", action="store_true",
                   help="replace DIR if it exists and is not empty (without --resume)")
    prog = p.add_mutually_exclusive_group()
    prog.add_argument("--progress", dest="progress", action="store_true", default=None,
                      help="print progress on stderr (default: only on a terminal)")
    prog.add_argument("--no-progress", dest="progress", action="store_false")
    p.set_defaults(func=cmd_study)


def cmd_study(args) -> int:
    from sgo_drake.studies.runner import run_study
    from sgo_drake.studies.spec import load_spec

    if args.resume and args.force:
        raise ValueError("--resume and --force are exclusive: --resume keeps DIR, --force "
                         "replaces it")
    from sgo_drake.output import check_output_dir

    load_spec(args.spec)  # exit 2 for a bad spec, before anything is reserved
    # exit 2 for an unusable --out (reserved here; run_study takes the reservation over);
    # --resume reuses a non-empty DIR
    from pathlib import Path

    check_output_dir(args.out, args.force or (
        args.resume and (Path(args.out) / "study.yaml").is_file()))
    args.stage = "run"
    try:
        summary = run_study(args.spec, args.out, workers=args.workers,
                            scheduler=args.scheduler, resume=args.resume,
                            force=args.force, progress=args.progress)
    except (KeyboardInterrupt, SystemExit) as err:  # Ctrl-C, or SIGTERM/SIGHUP (Interrupted)
        code = 130 if isinstance(err, KeyboardInterrupt) else getattr(err, "code", None)
        if not isinstance(code, int) or isinstance(err, SystemExit) and code < 128:
            raise
        print(f"sgo-drake study: interrupted; the rows written so far stay in "
              f"{args.out}/results.csv: run again with --resume to continue",
              file=sys.stderr, flush=True)
        return code
    s = summary["status"]
    print(f"sgo-drake study: {summary['runs']} runs: {s['ok']} ok, {s['failed']} failed, "
          f"{s['diverged']} diverged, {s['timeout']} timeout; wrote {args.out}/results.csv, "
          "summary.json, summary.md and the figures (histograms.png, metric_vs_parameter.png, "
          "pass_fail_map.png, worst_runs.png, pareto.png if asked; summary.json names any "
          "not drawn)")
    return 0
