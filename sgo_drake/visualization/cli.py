"""``sgo-drake animate RUN_DIR --out rig.html [--force] [--fps N]``: the sub-parser and the
command. ``sgo_drake.cli.make_parser`` registers it with :func:`add_animate_parser`; this
module (and Meshcat) is imported only when the command runs."""

from __future__ import annotations

import argparse


def _fps_type(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number: {text!r}") from None
    if not 1.0 <= value <= 1000.0:
        raise argparse.ArgumentTypeError(f"{text} is out of range: expected 1..1000 frames "
                                         "per second")
    return value


def add_animate_parser(sub) -> None:
    """Add the ``animate`` sub-parser to the sub-parsers ``sub`` of sgo-drake's parser."""
    ani = sub.add_parser(
        "animate", help="a Meshcat 3-D animation of a finished run, as a self-contained HTML",
        description="Read RUN_DIR (a folder written by 'sgo-drake simulate --out': "
                    "signals.csv and params.yaml) and write a self-contained HTML page with "
                    "a Meshcat animation of the rig (opens from disk, no server). Heights "
                    "above the support are drawn 1:1; the support compression and the PAM "
                    "length deviation are magnified x5 (labelled on the page). The load is "
                    "green while |F_p - F_s| < 30 N and red above (|F_p - F_ref| in a "
                    "descent-only run); an orange lamp shows touchdown. An existing --out "
                    "needs --force.")
    ani.add_argument("run_dir", metavar="RUN_DIR", help="run folder with signals.csv")
    ani.add_argument("--out", required=True, metavar="FILE.html", help="output HTML file")
    ani.add_argument("--force", action="store_true", help="replace --out if it exists")
    ani.add_argument("--fps", type=_fps_type, default=64.0, metavar="N",
                     help="animation frames per simulated second, played in real time "
                          "(default 64)")
    ani.set_defaults(func=cmd_animate)


def cmd_animate(args) -> int:
    from sgo_drake.output import check_output_file
    from sgo_drake.visualization.rig import run_from_folder, write_animation_html

    check_output_file(args.out, args.force)
    run = run_from_folder(args.run_dir)
    args.stage = "write"
    path, table = write_animation_html(run, args.out, force=args.force, fps=args.fps)
    print(f"wrote {path} ({len(table)} frames, t = {table['t'][0]:g}..{table['t'][-1]:.4g} "
          f"s, {table.phase_kind} run; open it in a browser, no server needed)")
    return 0
