"""The argument parser of the ``sgo-drake`` command line: :func:`make_parser`, with the
options shared by the commands. Built without pydrake, scipy or matplotlib (the tables of
names come from the Drake-free ``sgo_drake.catalog``), so ``sgo-drake --help`` starts
fast."""

from __future__ import annotations

import argparse
import math
import sys

from sgo_drake.cli.commands import (cmd_compare, cmd_draw, cmd_linearize, cmd_reproduce,
                                    cmd_simulate)
from sgo_drake.cli.errors import DEBUG_ENV, EXIT_USAGE, one_line

DISTURBANCES = ("none", "d1", "d2", "irregular")


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (exit 2), like every error."""

    def error(self, message):
        self.exit(EXIT_USAGE, one_line(f"{self.prog}: error: {message} (see "
                                       f"`{self.prog} --help`)") + "\n")


def _controller_names():
    from sgo_drake.catalog import CONTROLLER_NAMES  # no pydrake: --help starts fast

    return sorted(CONTROLLER_NAMES)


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
    sim.set_defaults(func=cmd_simulate)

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
    cmp_.set_defaults(func=cmd_compare)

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
    lin.set_defaults(func=cmd_linearize)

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
    rep.set_defaults(func=cmd_reproduce)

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
    drw.set_defaults(func=cmd_draw)

    from sgo_drake.visualization.cli import add_animate_parser  # no Meshcat until it runs

    add_animate_parser(sub)
    from sgo_drake.identification.parser import add_identify_parser

    add_identify_parser(sub)  # sgo-drake identify (issue 17): code in sgo_drake/identification
    from sgo_drake.studies.command import add_study_parser

    add_study_parser(sub)  # sgo-drake study: code in sgo_drake/studies
    for sub_parser in sub.choices.values():  # --debug after the command works too
        sub_parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                                help=argparse.SUPPRESS)
    return parser
