"""``sgo-drake identify``: fit the rig's parameters to a log; write YAML, report and plot.

::

    sgo-drake identify LOG.csv --model {drum,pam,rig} --out DIR [--fix NAME=VALUE ...]
                       [--start FILE.yaml] [--allow-undetermined] [--force]
    sgo-drake identify --make-log LOG.csv [--kind both|chirp|steps|rest] [--seed N]
                       [--noise SCALE] [--t-final S] [--start FILE.yaml] [--force]

Writes into ``--out`` (atomically): ``identified.yaml`` (a partial RunConfig, only the
identified fields; ``sgo-drake simulate SCENARIO --config identified.yaml`` takes it),
``report.md``, ``report.json`` and ``fit.png``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from sgo_drake.identification.core import (DRUM_PARAMETERS, PAM_PARAMETERS, UNITS,
                                           IdentificationError, identify)


def parse_fix(items) -> dict:
    """``["k21=318456", ...]`` -> ``{"k21": 318456.0}``; ValueError naming a bad item."""
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not sep or not name or not math.isfinite(v):
            raise IdentificationError(f"--fix {item!r} is invalid: expected NAME=NUMBER")
        if name not in PAM_PARAMETERS + DRUM_PARAMETERS:
            raise IdentificationError(f"--fix {name}: not an identifiable parameter "
                                      f"(allowed: {', '.join(PAM_PARAMETERS + DRUM_PARAMETERS)})")
        out[name] = v
    return out


def load_start(path):
    """SgoParams from ``--start`` (a RunConfig YAML: params.yaml or identified.yaml)."""
    from sgo_drake.params import SgoParams, load_yaml
    from sgo_drake.scenarios import RunConfig

    if path is None:
        return SgoParams()
    return load_yaml(RunConfig, filename=path, source=f"--start {path}").params


def identified_yaml(fits, params) -> str:
    """A partial RunConfig: ``params: {pam: {...}, rig: {...}}`` with only fitted fields."""
    lines = ["# sgo-drake identify: the identified fields only (a partial RunConfig);",
             "# use with: sgo-drake simulate SCENARIO --config identified.yaml", "params:"]
    for f in fits:
        if f.model == "pam":
            lines.append("  pam:")
            for n in PAM_PARAMETERS:
                if n in f.estimates or n in f.fixed:
                    lines.append(f"    {n}: {getattr(params.pam, n)!r}")
        else:
            lines.append("  rig:")
            lines.append(f"    # J_L = {params.rig.J_L!r} kg m^2, written as the J_m giving it")
            lines.append(f"    J_m: {params.rig.J_m!r}")
            lines.append(f"    c_r: {params.rig.c_r!r}")
    return "\n".join(lines) + "\n"


def report_json(fits, log_path=None) -> dict:
    return {"log": None if log_path is None else str(log_path),
            "fits": [f.to_json() for f in fits]}


def report_markdown(fits, log_path=None) -> str:
    out = ["# Identification report", ""]
    if log_path is not None:
        out += [f"Log: `{log_path}`", ""]
    for f in fits:
        out += [f"## {f.model}", "",
                f"{f.n_samples} {'samples' if f.model == 'pam' else 'windows'}; residual RMS "
                f"of {f.signal}: {f.residual_rms:.4g} {f.signal_unit}", "",
                "| parameter | start | estimate | std. error | 95 % interval | unit |",
                "|---|---|---|---|---|---|"]
        for n in f.names:
            lo, hi = f.ci95[n]
            out.append(f"| {n} | {f.start[n]:.6g} | {f.estimates[n]:.6g} | "
                       f"{f.std_errors[n]:.3g} | [{lo:.6g}, {hi:.6g}] | {UNITS.get(n, '')} |")
        for n, v in f.fixed.items():
            out.append(f"| {n} | {f.start[n]:.6g} | {v:.6g} (fixed) | - | - | {UNITS.get(n, '')} |")
        for n, why in f.undetermined.items():
            out.append(f"| {n} | {f.start[n]:.6g} | not determined (kept) | - | - | "
                       f"{UNITS.get(n, '')} |")
        out.append("")
        if f.undetermined:
            out += ["Not determined (kept at the start value; the other estimates are "
                    "conditional on it):", ""]
            out += [f"- {n}: {why}" for n, why in f.undetermined.items()]
            out.append("")
        if len(f.names) > 1:
            out += ["Correlations:", "", "| | " + " | ".join(f.names) + " |",
                    "|---" * (len(f.names) + 1) + "|"]
            for i, n in enumerate(f.names):
                out.append(f"| {n} | " + " | ".join(f"{f.correlation[i, j]:+.3f}"
                                                     for j in range(len(f.names))) + " |")
            out.append("")
    return "\n".join(out)


def fit_figure(fits):
    """Measured vs model, and the residual, per fit (a bare Figure, no pyplot)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.2 * len(fits)), layout="constrained")
    axes = fig.subplots(len(fits), 2, squeeze=False)
    for row, f in zip(axes, fits):
        ax, axr = row
        order = np.argsort(f.t)
        ax.plot(f.t[order], f.measured[order], ".", ms=1.5, color="0.5", label="measured")
        ax.plot(f.t[order], f.predicted[order], "-", lw=0.8, color="C0", label="model")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{f.signal} [{f.signal_unit}]")
        ax.set_title(f"{f.model}: measured vs identified model")
        ax.legend(loc="best", fontsize=8)
        axr.plot(f.t[order], (f.measured - f.predicted)[order], ".", ms=1.5, color="C3")
        axr.set_xlabel("t [s]")
        axr.set_ylabel(f"residual [{f.signal_unit}]")
        axr.set_title(f"residual RMS {f.residual_rms:.3g} {f.signal_unit}")
    return fig


def write_outputs(out_dir, fits, params, log_path=None, force=False) -> None:
    """identified.yaml, report.md, report.json, fit.png, atomically into ``out_dir``."""
    from sgo_drake.output import atomic_output_dir

    with atomic_output_dir(out_dir, force) as tmp:
        tmp = Path(tmp)
        (tmp / "identified.yaml").write_text(identified_yaml(fits, params))
        (tmp / "report.md").write_text(report_markdown(fits, log_path))
        (tmp / "report.json").write_text(json.dumps(report_json(fits, log_path), indent=2) + "\n")
        fit_figure(fits).savefig(tmp / "fit.png", dpi=110)


# --------------------------------------------------------------------------------------
# The command


def run_identify_command(args) -> int:
    start = load_start(args.start)
    if args.make_log is not None:
        from sgo_drake.identification.excitation import excitation_log

        out = Path(args.make_log)
        if out.exists() and not args.force:
            raise IdentificationError(f"--make-log {out} exists: give --force to replace it")
        args.stage = "run"
        log = excitation_log(start, args.kind, args.seed, args.noise, t_final=args.t_final)
        args.stage = "write"
        tmp = out.with_name(f".{out.name}.tmp")
        log.write_csv(tmp)
        tmp.replace(out)
        print(f"wrote {out} ({len(log.signals['t'])} samples, columns "
              f"{', '.join(log.signals)})")
        return 0
    if args.log is None or args.out is None:
        raise IdentificationError("identify needs LOG.csv and --out DIR (or --make-log FILE)")
    from sgo_drake.output import check_output_dir

    check_output_dir(args.out, args.force)
    fix = parse_fix(args.fix)
    args.stage = "run"
    fits, params = identify(args.log, args.model, start, fix, args.allow_undetermined)
    args.stage = "write"
    write_outputs(args.out, fits, params, args.log, args.force)
    for f in fits:
        for n in f.names:
            lo, hi = f.ci95[n]
            print(f"{f.model} {n} = {f.estimates[n]:.6g} +/- {f.std_errors[n]:.3g} "
                  f"(95 %: [{lo:.6g}, {hi:.6g}]) {UNITS.get(n, '')}")
        for n in f.undetermined:
            print(f"{f.model} {n}: not determined (kept at {f.start[n]:.6g})")
        print(f"{f.model} residual RMS {f.residual_rms:.4g} {f.signal_unit}")
    print(f"wrote {args.out}: identified.yaml, report.md, report.json, fit.png")
    return 0
