"""The ``sgo-drake identify`` sub-parser: light (no numpy), the command's code
(:mod:`sgo_drake.identification.command`) loads when it runs."""

from __future__ import annotations

from sgo_drake.identification.names import MODELS


def add_identify_parser(sub) -> None:
    """Add the ``identify`` sub-parser to ``sub`` (from ``sgo_drake.cli.make_parser``)."""
    p = sub.add_parser(
        "identify", help="fit the PAM map and/or the drum to a measured log",
        description="Least-squares identification from a CSV log (header 'name [unit]' as "
                    "in signals.csv). --model pam needs t, u, F_p, x_p (or x1, x2) and "
                    "x_p_dot (or x1_dot, x2_dot); --model drum needs t, omega, tau, F_p; "
                    "--model rig both. Writes into --out identified.yaml (only the "
                    "identified fields; sgo-drake simulate SCENARIO --config takes it), "
                    "report.md, report.json (estimates, standard errors, 95 % intervals, "
                    "correlations, residual RMS) and fit.png. With --make-log FILE it "
                    "instead simulates an excitation log of the open-loop rig (torque chirp, "
                    "pressure steps, seeded sensor noise) into FILE.")
    p.add_argument("log", nargs="?", metavar="LOG.csv", help="the measured log")
    p.add_argument("--model", choices=MODELS, default="pam",
                   help="pam: the force map f1..b12 (eq. 10); drum: J_L, c_r (eq. 8); rig: both "
                        "(default pam)")
    p.add_argument("--out", metavar="DIR", help="output folder (identify)")
    p.add_argument("--fix", nargs="+", default=[], metavar="NAME=VALUE",
                   help="hold parameters at these values instead of fitting them")
    p.add_argument("--start", metavar="FILE.yaml", default=None,
                   help="start/known parameters: a RunConfig YAML (params.yaml); default the "
                        "package defaults")
    p.add_argument("--allow-undetermined", action="store_true",
                   help="keep parameters the log does not determine at their start values "
                        "and report them as not determined (default: an error)")
    p.add_argument("--make-log", metavar="LOG.csv", default=None,
                   help="write an excitation log of the simulated rig (the --start "
                        "parameters) instead of identifying")
    p.add_argument("--kind", choices=("both", "chirp", "steps", "rest"), default="both",
                   help="--make-log excitation: torque chirp and pressure steps (default), "
                        "only one, or none")
    p.add_argument("--seed", type=int, default=0, help="--make-log noise and step seed")
    p.add_argument("--noise", type=float, default=1.0, metavar="SCALE",
                   help="--make-log sensor noise, times the default standard deviations")
    p.add_argument("--t-final", type=float, default=10.0, metavar="S",
                   help="--make-log duration (default 10 s)")
    p.add_argument("--force", action="store_true", help="replace the output if it exists")
    p.set_defaults(func=_run_identify_command)


def _run_identify_command(args) -> int:
    from sgo_drake.identification.command import run_identify_command

    return run_identify_command(args)
