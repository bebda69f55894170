"""Reproduce the paper's figure set (Yan et al. 2025, Figs. 3-12) with embedded defaults.

:func:`reproduce` runs every simulation a chosen set of figures needs (each distinct run
once, in parallel processes when more than one core is available), writes one PNG per
paper figure, ``summary.md`` / ``summary.json`` (each figure-level claim of the paper
beside our number and whether it holds) and, per run, ``runs/<scenario>-<controller>-
<disturbance>/`` with ``signals.csv`` and ``params.yaml``. :func:`draw_diagram` renders a
built closed loop's Graphviz description to SVG.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

#: (scenario, controller, disturbance or None for the scenario's own).
RunKey = tuple

THREE = ("pdtrc", "ffpid", "ofmpc")
TARGETS = {"moon": "Moon", "mars": "Mars"}


@dataclass(frozen=True)
class FigureSpec:
    """One paper figure: its file, the runs it needs, and its caption."""

    filename: str
    paper: str
    runs: tuple
    caption: str = ""


def _grid(scenarios, controllers, disturbance):
    return tuple((s, c, disturbance) for s in scenarios for c in controllers)


FIGURES = {
    "observer": FigureSpec(
        "fig3_observer.png", "Fig. 3",
        (("descent-moon", "pdtrc", "d1"), ("descent-moon", "pdtrc", "d2")),
        "PdT observer, d vs d_hat under d1 and d2 (Moon, PdTRC, reduced plant)"),
    "descent-d1": FigureSpec(
        "fig4_5_descent_d1.png", "Figs. 4-5",
        _grid(("descent-moon", "descent-mars"), THREE, "d1"),
        "descent under d1: force and velocity errors of PdTRC, FF-PID, OF-MPC"),
    "descent-d2": FigureSpec(
        "fig6_7_descent_d2.png", "Figs. 6-7",
        _grid(("descent-moon", "descent-mars"), THREE, "d2"),
        "descent under d2: force and velocity errors of PdTRC, FF-PID, OF-MPC"),
    "landing": FigureSpec(
        "fig8_9_landing.png", "Figs. 8-9",
        _grid(("mission-moon", "mission-mars"), ("pdtrc", "ofmpc"), None),
        "h = 1 m drop through touchdown (full rig): force error and velocities"),
    "buffer-test": FigureSpec(
        "fig11_buffer_test.png", "Fig. 11",
        _grid(("buffer-test-moon", "buffer-test-mars"), THREE, None),
        "tray buffer test with assumed experiment non-idealities: force error"),
    "rejection": FigureSpec(
        "fig12_rejection.png", "Fig. 12",
        _grid(("rejection-moon",), THREE, None) + (("descent-moon", "pdtrc", "irregular"),),
        "constant-force hold under an irregular 20 N peak force; observer panel from the "
        "Moon descent with the same disturbance"),
}


def run_config(key: RunKey):
    from sgo_drake.scenarios import resolve_run

    scenario, controller, disturbance = key
    return resolve_run(scenario, controller=controller, disturbance=disturbance)


def run_name(config) -> str:
    return f"{config.scenario_name}-{config.controller}-{config.scenario.disturbance.kind}"


def _execute(key: RunKey, run_dir: str):
    """Worker: run one configuration, write its files, return (result, metrics, wall)."""
    from sgo_drake.scenarios import dump_run_config, run

    start = time.perf_counter()
    config = run_config(key)
    result, metrics = run(config)
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    result.write_csv(out / "signals.csv")
    (out / "params.yaml").write_text(dump_run_config(config))
    return result, metrics, time.perf_counter() - start


class WorkerSimulationError(Exception):
    """A SimulationError carried back from a worker process (SimulationError itself does
    not survive pickling: its ``__init__`` needs ``t_reached``, which ``args`` lacks)."""

    def __init__(self, message: str, t_reached: float):
        super().__init__(message, t_reached)
        self.message, self.t_reached = message, t_reached


def _execute_in_worker(key: RunKey, run_dir: str):
    """:func:`_execute` for a process pool: simulation errors come back picklable."""
    from sgo_drake.analysis.simulate import SimulationError

    try:
        return _execute(key, run_dir)
    except SimulationError as err:
        raise WorkerSimulationError(str(err), err.t_reached) from None


# ----------------------------------------------------------------------------------------
# Claims


@dataclass
class Claim:
    figure: str
    paper: str
    claim: str
    metric: str
    ours: float
    holds: bool
    unit: str = ""
    note: str = ""

    def as_dict(self):
        ours = self.ours if (isinstance(self.ours, float) and math.isfinite(self.ours)) \
            else (None if isinstance(self.ours, float) else self.ours)
        return {"figure": self.figure, "paper": self.paper, "claim": self.claim,
                "metric": self.metric, "ours": ours, "unit": self.unit,
                "holds": "yes" if self.holds else "no", "note": self.note}


def _le(value, bound):
    return bool(math.isfinite(value) and value <= bound)


def _lt(value, bound):
    return bool(math.isfinite(value) and value < bound)


def figure_claims(name: str, metrics: dict, configs: dict) -> list:
    """The paper's claims of figure ``name``, checked against ``metrics`` (key -> dict)."""
    from sgo_drake.systems.disturbances import max_rate
    from sgo_drake.systems.pdt_observer import residual_radius

    spec = FIGURES[name]
    rows = []

    def add(claim, metric, key, bound_fn, unit="", note="", value=None):
        v = float(metrics[key][metric]) if value is None else float(value)
        rows.append(Claim(name, spec.paper, claim, f"{metric} ({'/'.join(k for k in key if k)})",
                          v, bound_fn(v), unit, note))

    if name == "observer":
        obs = configs[spec.runs[0]].params.observer
        for key in spec.runs:
            kind = key[2]
            pred = residual_radius(obs, max_rate(kind))
            add(f"|d_hat - d| <= 0.04 after T_o ({kind})", "observer_error_max_after_To", key,
                lambda v: _le(v, 0.04), "N m", f"R-6 bound predicts {pred:.4f}")
    elif name in ("descent-d1", "descent-d2"):
        kind = "d1" if name == "descent-d1" else "d2"
        for scen in ("descent-moon", "descent-mars"):
            target = TARGETS[scen.split("-")[1]]
            if kind == "d1":
                for c in THREE:
                    add(f"{target}, {c}: force error within 20 N", "force_error_max",
                        (scen, c, kind), lambda v: _le(v, 20.0), "N")
            p = metrics[(scen, "pdtrc", kind)]["force_error_max_after_Tp"]
            f = metrics[(scen, "ffpid", kind)]["force_error_max_after_Tp"]
            rows.append(Claim(name, spec.paper, f"{target}: PdTRC < FF-PID force error after T_p",
                              f"force_error_max_after_Tp (pdtrc / ffpid, {scen}, {kind})",
                              float(p), _lt(p, f), "N", f"FF-PID {f:.4g} N"))
            if kind == "d2":
                add(f"{target}, PdTRC: force error < 1 N after T_p", "force_error_max_after_Tp",
                    (scen, "pdtrc", kind), lambda v: _lt(v, 1.0), "N")
                add(f"{target}, PdTRC: velocity error < 3e-3 m/s after T_p",
                    "velocity_error_max_after_Tp", (scen, "pdtrc", kind),
                    lambda v: _lt(v, 3e-3), "m/s")
    elif name == "landing":
        for key in spec.runs:
            target = TARGETS[key[0].split("-")[1]]
            add(f"{target}, {key[1]}: max force error after touchdown <= 30 N",
                "landing_force_error_max", key, lambda v: _le(v, 30.0), "N")
    elif name == "buffer-test":
        for scen in ("buffer-test-moon", "buffer-test-mars"):
            target = TARGETS[scen.split("-")[2]]
            add(f"{target}, PdTRC: max force error <= 25 N", "landing_force_error_max",
                (scen, "pdtrc", None), lambda v: _le(v, 25.0), "N")
            add(f"{target}, OF-MPC: max force error > 30 N", "landing_force_error_max",
                (scen, "ofmpc", None), lambda v: bool(v > 30.0), "N")
    elif name == "rejection":
        add("PdTRC: force error within 3 N", "landing_force_error_max",
            ("rejection-moon", "pdtrc", None), lambda v: _le(v, 3.0), "N")
        for c in ("ffpid", "ofmpc"):
            m = metrics[("rejection-moon", c, None)]["landing_force_error_max"]
            rows.append(Claim(name, spec.paper, f"{c}: force error about 10 N (worse than PdTRC)",
                              "landing_force_error_max (rejection-moon/" + c + ")", float(m),
                              bool(m > metrics[("rejection-moon", "pdtrc", None)]
                                   ["landing_force_error_max"]), "N",
                              "holds = larger than PdTRC's"))
        key = ("descent-moon", "pdtrc", "irregular")
        r = configs[key].params.rig.r
        e = float(metrics[key]["observer_error_max_after_To"])
        rows.append(Claim(name, spec.paper, "observer error <= 2 N",
                          "observer_error_max_after_To / r (descent-moon/pdtrc/irregular)",
                          e / r, _le(e / r, 2.0), "N",
                          f"{e:.4g} N m at the drum over r = {r:g} m"))
    return rows


# ----------------------------------------------------------------------------------------
# Figures


def _plot_figure(name: str, results: dict, configs: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = FIGURES[name]
    any_config = configs[spec.runs[0]]
    T_p, T_o = any_config.params.descent.T_p, any_config.params.observer.T_o

    def finish(fig, axes):
        for ax in axes.flat:
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="upper right", fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        fig.suptitle(textwrap.fill(f"{spec.paper}: {spec.caption}", 100), fontsize=10)
        return fig

    if name == "observer":
        fig, axes = plt.subplots(2, 2, figsize=(10, 5.5), sharex=True, constrained_layout=True,
                                 squeeze=False)
        for j, key in enumerate(spec.runs):
            r = results[key]
            axes[0, j].plot(r.t, r["d_total"], lw=1.2, label="d")
            axes[0, j].plot(r.t, r["d_hat"], lw=1.0, ls="--", label="d_hat")
            axes[0, j].set_title(f"{key[2]}, Moon, PdTRC", fontsize=9)
            axes[1, j].plot(r.t, r["observer_error"], lw=1.0)
            for s in (1, -1):
                axes[1, j].axhline(0.04 * s, color="r", lw=0.6, ls=":")
            axes[1, j].axvline(T_o, color="k", lw=0.6, ls=":")
            axes[1, j].set_ylim(-0.1, 0.1)
        axes[0, 0].set_ylabel("disturbance [N m]")
        axes[1, 0].set_ylabel("d_hat - d [N m]")
        return finish(fig, axes)
    if name in ("descent-d1", "descent-d2"):
        kind = "d1" if name == "descent-d1" else "d2"
        fig, axes = plt.subplots(2, 2, figsize=(10, 5.5), sharex="col", constrained_layout=True,
                                 squeeze=False)
        for j, scen in enumerate(("descent-moon", "descent-mars")):
            for c in THREE:
                r = results[(scen, c, kind)]
                axes[0, j].plot(r.t, r["force_error"], lw=1.0, label=c)
                axes[1, j].plot(r.t, r["velocity_error"], lw=1.0, label=c)
            axes[0, j].set_title(f"{TARGETS[scen.split('-')[1]]}, {kind}", fontsize=9)
            for i in range(2):
                axes[i, j].axvline(T_p, color="k", lw=0.6, ls=":")
        axes[0, 0].set_ylabel("F - F_r [N]")
        axes[1, 0].set_ylabel("velocity error [m/s]")
        return finish(fig, axes)
    if name == "landing":
        fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex="col", constrained_layout=True,
                                 squeeze=False)
        for j, scen in enumerate(("mission-moon", "mission-mars")):
            for c in ("pdtrc", "ofmpc"):
                r = results[(scen, c, None)]
                axes[0, j].plot(r.t, r["F_p"] - r["F_s"], lw=1.0, label=c)
                axes[1, j].plot(r.t, r["x1_dot"], lw=1.0, label=c)
                axes[2, j].plot(r.t, r["x2_dot"], lw=1.0, label=c)
            axes[0, j].set_title(f"{TARGETS[scen.split('-')[1]]}, drop from h = 1 m", fontsize=9)
        axes[0, 0].set_ylabel("F_p - F_s [N]")
        axes[1, 0].set_ylabel("x1_dot (drum side) [m/s]")
        axes[2, 0].set_ylabel("x2_dot (load) [m/s]")
        return finish(fig, axes)
    if name == "buffer-test":
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), constrained_layout=True, squeeze=False)
        for j, scen in enumerate(("buffer-test-moon", "buffer-test-mars")):
            for c in THREE:
                r = results[(scen, c, None)]
                axes[0, j].plot(r.t, r["F_p"] - r["F_s"], lw=1.0, label=c)
            axes[0, j].set_title(f"{TARGETS[scen.split('-')[2]]}, F_s = "
                                 f"{float(results[(scen, 'pdtrc', None)]['F_s'][0]):.2f} N",
                                 fontsize=9)
        axes[0, 0].set_ylabel("F_p - F_s [N]")
        return finish(fig, axes)
    if name == "rejection":
        fig, axes = plt.subplots(2, 1, figsize=(8, 6), constrained_layout=True, squeeze=False)
        for c in THREE:
            r = results[("rejection-moon", c, None)]
            axes[0, 0].plot(r.t, r["F_p"] - r["F_s"], lw=1.0, label=c)
        axes[0, 0].set_ylabel("F_p - F_s [N]")
        axes[0, 0].set_title("rejection-moon, irregular force on the load", fontsize=9)
        r = results[("descent-moon", "pdtrc", "irregular")]
        axes[1, 0].plot(r.t, r["d_total"], lw=1.2, label="d (drum-torque equivalent)")
        axes[1, 0].plot(r.t, r["d_hat"], lw=1.0, ls="--", label="d_hat")
        axes[1, 0].set_ylabel("disturbance [N m]")
        axes[1, 0].set_title("observer: descent-moon, PdTRC, irregular", fontsize=9)
        return finish(fig, axes)
    raise ValueError(f"figure {name!r} is unknown")


# ----------------------------------------------------------------------------------------
# The whole set


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def summary_markdown(claims: list, wall_time: float, n_runs: int, jobs: int) -> str:
    lines = ["# sgo-drake reproduce: the paper's claims against our runs", "",
             f"{n_runs} runs, {jobs} process(es), wall time {wall_time:.1f} s.", "",
             "| figure | paper | claim | metric | ours | unit | holds | note |",
             "|---|---|---|---|---|---|---|---|"]
    for c in claims:
        cells = [c.figure, c.paper, c.claim, c.metric, _fmt(c.ours), c.unit,
                 "yes" if c.holds else "no", c.note]
        lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in cells) + " |")
    held = sum(c.holds for c in claims)
    lines += ["", f"{held} of {len(claims)} claims hold."]
    return "\n".join(lines) + "\n"


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item"):
        return _json_safe(value.item())
    return value


def default_jobs() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def reproduce(out_dir, only=None, jobs: int | None = None, force: bool = False,
              progress=sys.stderr) -> list:
    """Run the figures ``only`` (default all) into ``out_dir`` atomically; return the claims.

    Raises FileExistsError (non-empty ``out_dir`` without ``force``), ValueError (bad
    names) before any simulation, SimulationError if a run fails (nothing is written).
    """
    from sgo_drake.output import atomic_output_dir, check_output_dir
    from sgo_drake.plotting import save_figure

    names = list(FIGURES) if not only else list(dict.fromkeys(only))
    bad = [n for n in names if n not in FIGURES]
    if bad:
        raise ValueError(f"figure {bad[0]!r} is invalid: allowed values are "
                         f"{', '.join(FIGURES)}")
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"--jobs = {jobs} is invalid: allowed range is [1, inf)")
    check_output_dir(out_dir, force)
    keys = list(dict.fromkeys(k for n in names for k in FIGURES[n].runs))
    configs = {k: run_config(k) for k in keys}  # validates before any simulation
    start = time.perf_counter()
    results, metrics = {}, {}
    with atomic_output_dir(out_dir, force) as tmp:
        dirs = {k: str(tmp / "runs" / run_name(configs[k])) for k in keys}
        total = len(keys)

        def report(n, key, wall):
            c = configs[key]
            print(f"sgo-drake reproduce: run {n} of {total}: {run_name(c)} "
                  f"({c.scenario.t_final:g} s simulated, {wall:.1f} s wall)",
                  file=progress, flush=True)

        if jobs > 1 and total > 1 and (os.cpu_count() or 1) > 1:
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(max_workers=min(jobs, total),
                                                        mp_context=ctx) as pool:
                futures = {pool.submit(_execute_in_worker, k, dirs[k]): k for k in keys}
                try:
                    for n, fut in enumerate(concurrent.futures.as_completed(futures), 1):
                        key = futures[fut]
                        results[key], metrics[key], wall = fut.result()
                        report(n, key, wall)
                except WorkerSimulationError as err:
                    for f in futures:
                        f.cancel()
                    from sgo_drake.analysis.simulate import SimulationError

                    raise SimulationError(f"{run_name(configs[key])}: {err.message}",
                                          err.t_reached) from None
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
        else:
            for n, key in enumerate(keys, 1):
                results[key], metrics[key], wall = _execute(key, dirs[key])
                report(n, key, wall)
        claims = []
        for name in names:
            claims += figure_claims(name, metrics, configs)
            save_figure(_plot_figure(name, results, configs), tmp / FIGURES[name].filename)
        wall_time = time.perf_counter() - start
        (tmp / "summary.md").write_text(summary_markdown(claims, wall_time, total, jobs))
        (tmp / "summary.json").write_text(json.dumps({
            "figures": {n: {"file": FIGURES[n].filename, "paper": FIGURES[n].paper,
                            "runs": [run_name(configs[k]) for k in FIGURES[n].runs]}
                        for n in names},
            "claims": [c.as_dict() for c in claims],
            "runs": {run_name(configs[k]): {kk: _json_safe(v) for kk, v in metrics[k].items()}
                     for k in keys},
            "wall_time_s": wall_time, "jobs": jobs}, indent=2) + "\n")
    return claims


# ----------------------------------------------------------------------------------------
# Drawing


class GraphvizMissingError(RuntimeError):
    """Graphviz's ``dot`` is not on PATH."""


GRAPHVIZ_HINT = ("Graphviz's `dot` program was not found on PATH: install Graphviz "
                 "(`apt-get install graphviz`, `brew install graphviz`, or your package "
                 "manager) and retry")


def draw_diagram(config, out_file, max_depth: int = 1) -> Path:
    """Render the built closed loop of ``config`` to SVG at ``out_file`` (atomically)."""
    from sgo_drake.scenarios import build

    dot = shutil.which("dot")
    if dot is None:
        raise GraphvizMissingError(GRAPHVIZ_HINT)
    closed_loop = build(config)
    text = closed_loop.diagram.GetGraphvizString(max_depth=max_depth)
    proc = subprocess.run([dot, "-Tsvg"], input=text.encode(), capture_output=True,
                          check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"dot -Tsvg failed: {proc.stderr.decode(errors='replace').strip()}")
    out = Path(out_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.tmp-", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(proc.stdout)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
