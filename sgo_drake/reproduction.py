"""Reproduce the paper's figure set (Yan et al. 2025, Figs. 3-12) with embedded defaults.

:func:`reproduce` runs every simulation a chosen set of figures needs (each distinct run
once, in parallel processes when more than one core is available), writes one PNG per
paper figure, ``summary.md`` / ``summary.json`` (each figure-level claim of the paper
beside our number and whether it holds) and, per run, ``runs/<scenario>-<controller>-
<disturbance>/`` with ``signals.csv`` and ``params.yaml``.

The module is not called ``reproduce``: importing a submodule binds its name on the
package, which would hide the function ``sgo_drake.reproduce``. Drawing diagrams lives in
:mod:`sgo_drake.drawing`.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import math
import os
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

from sgo_drake.workers import spawn_pool, stop_pool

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
        "PdT observer under d1 and d2 (Moon, PdTRC, reduced plant): d vs d_hat, and "
        "d_hat - d against the 0.04 N m claim after T_o and the R-6 bound"),
    "descent-d1": FigureSpec(
        "fig4_5_descent_d1.png", "Figs. 4-5",
        _grid(("descent-moon", "descent-mars"), THREE, "d1"),
        "descent under d1 (reduced plant), PdTRC, FF-PID, OF-MPC: F - F_r, and |F - F_r|, "
        "|v - v_r| on log axes against the 20 N claim"),
    "descent-d2": FigureSpec(
        "fig6_7_descent_d2.png", "Figs. 6-7",
        _grid(("descent-moon", "descent-mars"), THREE, "d2"),
        "descent under d2 (reduced plant), PdTRC, FF-PID, OF-MPC: F - F_r, and |F - F_r|, "
        "|v - v_r| on log axes against the claims 20 N, 1 N and 3e-3 m/s after T_p"),
    "landing": FigureSpec(
        "fig8_9_landing.png", "Figs. 8-9",
        _grid(("mission-moon", "mission-mars"), ("pdtrc", "ofmpc"), None),
        "h = 1 m drop through touchdown (full rig), PdTRC and OF-MPC, zoomed on the landing: "
        "F_p - F_s against the 30 N claim, drum-side and load velocities"),
    "buffer-test": FigureSpec(
        "fig11_buffer_test.png", "Fig. 11",
        _grid(("buffer-test-moon", "buffer-test-mars"), THREE, None),
        "tray buffer test with assumed experiment non-idealities: F_p - F_s against the "
        "claims PdTRC <= 25 N and OF-MPC > 30 N"),
    "rejection": FigureSpec(
        "fig12_rejection.png", "Fig. 12",
        _grid(("rejection-moon",), THREE, None) + (("descent-moon", "pdtrc", "irregular"),),
        "constant-force hold under the irregular 20 N peak load force d_load: F_p - F_s "
        "against the 3 N claim (FF-PID, OF-MPC zoomed); observer error from the Moon "
        "descent with the same force against 2 N"),
}


#: The best law (29) setting ``studies/landing-law.yaml`` found: landing-moon, 480 runs of
#: differential evolution (seed 7) over the landing parameters the paper leaves open,
#: 2026-12-16; its record is ``studies/results/landing-law/summary.json`` (a test keeps
#: the two equal). reproduce runs it beside every failing PdTRC landing claim.
BEST_LAW_29 = {"landing.gamma": 31.526496230651375, "landing.eta_L": 0.440188165456315,
               "landing.T_d": 1.1541513204902853, "landing.k_p": 3060.4004759317095,
               "landing.k_v": 99.2889193216072, "support.k_l": 14434.612732805865,
               "support.c_l": 2004.5654661450524}
BEST_LAW_29_SOURCE = "studies/landing-law.yaml, 480 runs on landing-moon"

#: The PdTRC landing runs whose claims get a "best law (29) found" line when they fail.
LANDING_CLAIM_RUNS = (("mission-moon", "pdtrc", None), ("mission-mars", "pdtrc", None),
                      ("buffer-test-moon", "pdtrc", None), ("buffer-test-mars", "pdtrc", None),
                      ("rejection-moon", "pdtrc", None))


def best_law_config(key: RunKey):
    """Run ``key`` with :data:`BEST_LAW_29` on top of its defaults."""
    from sgo_drake.scenarios import apply_override

    config = run_config(key)
    for name, value in BEST_LAW_29.items():
        config = apply_override(config, f"{name}={value!r}")
    return config


def _best_law_metric(key: RunKey, backend: str = "compiled") -> float:
    """Worker: landing_force_error_max of ``key`` with the best law (29) found (nan if
    the run fails: the line then says so)."""
    from sgo_drake.analysis.simulate import SimulationError
    from sgo_drake.scenarios import run

    try:
        _, metrics = run(best_law_config(key), backend=backend, progress=False)
    except SimulationError:
        return math.nan
    return float(metrics["landing_force_error_max"])


def best_law_text(value: float) -> str:
    """The claim line's text for the best law (29) found, measured at ``value`` [N]."""
    settings = ", ".join(f"{k.rsplit('.', 1)[1]} = {v:.4g}" for k, v in BEST_LAW_29.items())
    here = "the run failed" if not math.isfinite(value) else f"{value:.4g} N here"
    return f"best law (29) found ({BEST_LAW_29_SOURCE}): {settings}: {here}"


def run_config(key: RunKey):
    from sgo_drake.scenarios import resolve_run

    scenario, controller, disturbance = key
    return resolve_run(scenario, controller=controller, disturbance=disturbance)


def run_name(config) -> str:
    return f"{config.scenario_name}-{config.controller}-{config.scenario.disturbance.kind}"


def _execute(key: RunKey, run_dir: str, backend: str = "compiled"):
    """Worker: run one configuration, write its files, return (result, metrics, wall)."""
    from sgo_drake.scenarios import dump_run_config, run

    start = time.perf_counter()
    config = run_config(key)
    result, metrics = run(config, backend=backend)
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


def _execute_in_worker(key: RunKey, run_dir: str, backend: str = "compiled"):
    """:func:`_execute` for a process pool; returns (metrics, info, wall), a few hundred
    bytes: the signals stay in ``run_dir``/signals.csv. Everything a worker sends back
    must stay under the pipe's atomic write size (PIPE_BUF, 4 KiB): a worker stopped while
    it writes a larger message (a 200 kB result) leaves half of it in the pipe, the pool's
    manager thread waits for the rest for ever and the interpreter's exit, which joins that
    thread, hangs. Simulation errors come back picklable."""
    from sgo_drake.analysis.simulate import SimulationError

    try:
        result, metrics, wall = _execute(key, run_dir, backend)
    except SimulationError as err:
        raise WorkerSimulationError(str(err), err.t_reached) from None
    return metrics, result.info, wall


def _save_figure_file(name: str, results: dict, configs: dict | None, path: str) -> None:
    """Worker (or main process): draw figure ``name`` from its runs and write ``path``.
    ``configs`` None: resolved here from the run keys (a RunConfig does not pickle: it
    holds Drake's SimulatorConfig)."""
    from sgo_drake.plotting import save_figure

    if configs is None:
        configs = {k: run_config(k) for k in FIGURES[name].runs}
    save_figure(_plot_figure(name, results, configs), path)


def _save_figure_from_runs(name: str, runs: dict, path: str) -> None:
    """Worker: :func:`_save_figure_file` from the runs' files, ``runs`` = {key: (run dir,
    info)}, so that the task sent to the worker stays small (see
    :func:`_execute_in_worker`)."""
    from sgo_drake.analysis.simulate import SimulationResult

    results = {k: SimulationResult.read_csv(Path(d) / "signals.csv", info)
               for k, (d, info) in runs.items()}
    _save_figure_file(name, results, None, path)


@contextlib.contextmanager
def _stopped_on_error(pool):
    """Stop ``pool`` (if any) when the block raises, before the exception goes on."""
    try:
        yield
    except BaseException:
        if pool is not None:
            stop_pool(pool)
        raise


def _warm_up() -> None:
    """Worker: import what the runs and figures need while the parent checks the runs."""
    import importlib

    for module in ("sgo_drake.scenarios", "sgo_drake.analysis.simulate", "sgo_drake.plotting"):
        importlib.import_module(module)


def _run_parallel(keys, dirs: dict, pool, workers: int, configs: dict, metrics: dict,
                  report, backend: str = "compiled", figures=(),
                  best_law: dict | None = None) -> None:
    """Run ``keys`` in ``workers`` spawned processes, filling ``metrics``, then draw
    ``figures`` ((name, path) pairs) from the runs' files and fill ``best_law`` (key -> the
    best law (29)'s landing_force_error_max of that run) in the same processes.

    On any exception (a failed run, KeyboardInterrupt, :class:`Interrupted`) the pool
    (``pool``, from :func:`~sgo_drake.workers.spawn_pool`) is stopped
    (:func:`~sgo_drake.workers.stop_pool`) before the exception goes on, so the caller can
    remove the temporary output knowing no worker still writes into it.
    """
    try:
        # as many tasks in flight as workers, the rest queued here: a figure whose runs are
        # done goes before the runs still waiting, the best-law runs (no result needed)
        # fill the end
        runs = list(keys)
        laws = list(best_law or {})
        waiting = list(figures)
        ready_figures = []
        infos = {}  # key -> the run's info, once it is done
        in_flight = {}  # future -> ("run", key) | ("figure", name) | ("law", key)

        def refill():
            while len(in_flight) < workers and (ready_figures or runs or laws):
                if ready_figures:
                    name, path = ready_figures.pop(0)
                    fut = pool.submit(_save_figure_from_runs, name, {
                        k: (dirs[k], infos[k]) for k in FIGURES[name].runs}, path)
                    in_flight[fut] = ("figure", name)
                elif runs:
                    key = runs.pop(0)
                    in_flight[pool.submit(_execute_in_worker, key, dirs[key], backend)] = \
                        ("run", key)
                else:
                    key = laws.pop(0)
                    in_flight[pool.submit(_best_law_metric, key, backend)] = ("law", key)

        refill()
        n = 0
        while in_flight:
            done, _ = concurrent.futures.wait(in_flight,
                                              return_when=concurrent.futures.FIRST_COMPLETED)
            for fut in done:
                kind, what = in_flight.pop(fut)
                if kind == "run":
                    try:
                        metrics[what], infos[what], wall = fut.result()
                    except WorkerSimulationError as err:
                        from sgo_drake.analysis.simulate import SimulationError

                        raise SimulationError(f"{run_name(configs[what])}: {err.message}",
                                              err.t_reached) from None
                    n += 1
                    report(n, what, wall)
                    for f in [f for f in waiting
                              if all(k in infos for k in FIGURES[f[0]].runs)]:
                        waiting.remove(f)
                        ready_figures.append(f)
                elif kind == "law":
                    best_law[what] = fut.result()
                else:
                    fut.result()
            refill()
    except BaseException:  # before the caller's atomic_dir removes the temporary output
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)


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
    key: tuple = ()  # the run the claim reads
    best_law_29: str = ""  # a failing PdTRC landing claim: the best law (29) found

    def as_dict(self):
        ours = _json_safe(self.ours)
        out = {"figure": self.figure, "paper": self.paper, "claim": self.claim,
               "metric": self.metric, "ours": ours, "unit": self.unit,
               "holds": "yes" if self.holds else "no", "note": self.note}
        if self.best_law_29:
            out["best_law_29"] = self.best_law_29
        return out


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
                          v, bound_fn(v), unit, note, key=tuple(key)))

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
    """The PNG of figure ``name`` (an ``SgoFigure``, drawn without pyplot): the paper's
    controller names, its claims as labelled bands, T_o / T_p / touchdown / touchdown +
    T_d as labelled event lines, landing panels zoomed on the landing."""
    from sgo_drake.analysis.landing_metrics import find_touchdown
    from sgo_drake.plotting import (CLAIMS, DESCENT_CLAIMS, claim_band, controller_label,
                                    controller_style, descent_events, descent_panels,
                                    finish_landing_axes, fit_y, landing_window, legend,
                                    plot_landing_force_error, subplots)

    spec = FIGURES[name]
    any_config = configs[spec.runs[0]]
    params = any_config.params
    T_p, T_o, T_d = params.descent.T_p, params.observer.T_o, params.landing.T_d

    def runs(scenario, controllers, disturbance):
        return [(controller_label(c), controller_style(c), results[(scenario, c, disturbance)])
                for c in controllers]

    def finish(fig):
        fig.suptitle(textwrap.fill(f"{spec.paper}: {spec.caption}", 110), fontsize=10)
        return fig

    if name == "observer":
        from sgo_drake.systems.disturbances import max_rate
        from sgo_drake.systems.pdt_observer import residual_radius

        fig, axes = subplots(2, 2, figsize=(11, 6), sharex=True, squeeze=False)
        bound, label = CLAIMS["observer"]
        for j, key in enumerate(spec.runs):
            r = results[key]
            top, err = axes[0, j], axes[1, j]
            top.plot(r.t, r["d_total"], lw=1.4, color="k", label="d (true)")
            top.plot(r.t, r["d_hat"], lw=1.1, ls="--", color="C3", label="d_hat (PdT observer)")
            top.set_title(f"{key[2]}, Moon, PdTRC", fontsize=9)
            err.plot(r.t, r["observer_error"], lw=1.2, color="C0", label="d_hat - d")
            claim_band(err, bound, label, T_o, float(r.t[-1]))
            pred = residual_radius(configs[key].params.observer, max_rate(key[2]))
            claim_band(err, pred, f"R-6 bound: {pred:.4f} N m", T_o, float(r.t[-1]),
                       color="0.45", ls=":", shade=False, text_below=True)
            err.set_ylim(-2.5 * bound, 2.5 * bound)
            for i, ax in enumerate((top, err)):
                descent_events(ax, T_o, None, text=i == 0)
                ax.grid(True, alpha=0.3)
                legend(ax, loc="upper right")
            err.set_xlabel("t [s]")
        axes[0, 0].set_ylabel("disturbance [N m]")
        axes[1, 0].set_ylabel("d_hat - d [N m]")
        return finish(fig)
    if name in ("descent-d1", "descent-d2"):
        kind = "d1" if name == "descent-d1" else "d2"
        claims = DESCENT_CLAIMS if kind == "d2" else ("descent_force",)
        fig, axes = subplots(3, 2, figsize=(12, 8.5), sharex="col", squeeze=False)
        for j, scen in enumerate(("descent-moon", "descent-mars")):
            descent_panels(axes[0, j], axes[1, j], axes[2, j], runs(scen, THREE, kind),
                           T_p=T_p, T_o=T_o, claims=claims)
            axes[0, j].set_title(f"{TARGETS[scen.split('-')[1]]}, {kind}", fontsize=9)
            axes[2, j].set_xlabel("t [s]")
        return finish(fig)
    if name == "landing":
        fig, axes = subplots(3, 2, figsize=(12, 8.5), sharex="col", squeeze=False)
        for j, scen in enumerate(("mission-moon", "mission-mars")):
            rs = runs(scen, ("pdtrc", "ofmpc"), None)
            t_td = min(find_touchdown(r) for _, _, r in rs)
            window = landing_window(t_td, T_d, max(float(r.t[-1]) for _, _, r in rs))
            plot_landing_force_error(axes[0, j], rs, touchdown_time=t_td, window=window)
            for label, style, r in rs:
                axes[1, j].plot(r.t, r["x1_dot"], label=label, **style)
                axes[2, j].plot(r.t, r["x2_dot"], label=label, **style)
            finish_landing_axes(axes[:, j], window, t_td, T_d, xlabel=False)
            axes[2, j].set_xlabel(f"t [s], zoomed on the landing (run 0 to "
                                  f"{float(rs[0][2].t[-1]):g} s; descent before touchdown)")
            axes[0, j].set_title(f"{TARGETS[scen.split('-')[1]]}, drop from h = 1 m, "
                                 f"touchdown at {t_td:.4g} s", fontsize=9)
            legend(axes[0, j], loc="lower right")
        axes[1, 0].set_ylabel("x1_dot (drum side) [m/s]")
        axes[2, 0].set_ylabel("x2_dot (load) [m/s]")
        return finish(fig)
    if name == "buffer-test":
        fig, axes = subplots(1, 2, figsize=(12, 4.2), squeeze=False)
        for j, scen in enumerate(("buffer-test-moon", "buffer-test-mars")):
            ax = axes[0, j]
            rs = runs(scen, THREE, None)
            t_td = find_touchdown(rs[0][2])
            window = landing_window(t_td, T_d, float(rs[0][2].t[-1]))
            bound, label = CLAIMS["buffer_ofmpc"]
            claim_band(ax, bound, label, shade=False, ls=":")
            bound, label = CLAIMS["buffer_pdtrc"]
            claim_band(ax, bound, label, text_below=True)
            plot_landing_force_error(ax, rs, touchdown_time=t_td, claims=(), window=window)
            finish_landing_axes([ax], window, t_td, T_d)
            ax.set_title(f"{TARGETS[scen.split('-')[2]]}, F_s = "
                         f"{float(rs[0][2]['F_s'][0]):.2f} N", fontsize=9)
            legend(ax, loc="lower right")
        return finish(fig)
    if name == "rejection":
        fig, axes = subplots(2, 2, figsize=(12, 7), squeeze=False)
        rs = runs("rejection-moon", THREE, None)
        r0 = rs[0][2]
        load, force, zoom, obs = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
        load.plot(r0.t, r0["d_load"], lw=1.2, color="k", label="d_load (seeded, 20 N peak)")
        load.set_ylabel("load force d_load [N]")
        load.set_title("rejection-moon: the irregular force on the load", fontsize=9)
        bound, label = CLAIMS["rejection_others"]
        claim_band(force, bound, label, shade=False, ls=":", color="0.4", text_below=True)
        bound, label = CLAIMS["rejection_pdtrc"]
        claim_band(force, bound, label, text_below=True)
        plot_landing_force_error(force, rs, claims=(), peak=(rs[0][0],))
        force.set_title("rejection-moon: F_p - F_s, PdTRC, FF-PID, OF-MPC", fontsize=9)
        plot_landing_force_error(zoom, rs[1:], claims=(), peak=True)
        zoom.set_title("FF-PID and OF-MPC, zoomed (PdTRC off this scale)", fontsize=9)
        for ax in (load, force, zoom):
            ax.set_xlim(float(r0.t[0]), float(r0.t[-1]))
            ax.set_xlabel("t [s]")
        fit_y(zoom, float(r0.t[0]), float(r0.t[-1]))
        key = ("descent-moon", "pdtrc", "irregular")
        r, rad = results[key], configs[key].params.rig.r
        obs.plot(r.t, r["observer_error"] / rad, lw=1.2, color="C0", label="(d_hat - d) / r")
        bound, label = CLAIMS["rejection_observer"]
        claim_band(obs, bound, label, T_o, float(r.t[-1]))
        obs.set_ylim(-1.6 * bound, 1.6 * bound)
        descent_events(obs, T_o, None)
        obs.set_ylabel("observer error, force units [N]")
        obs.set_xlabel("t [s]")
        obs.set_title("observer: descent-moon, PdTRC, the same irregular force", fontsize=9)
        for ax in axes.flat:
            ax.grid(True, alpha=0.3)
            legend(ax, loc="lower right" if ax is force else "upper right")
        return finish(fig)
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
    laws = [c for c in claims if c.best_law_29]
    if laws:
        lines += ["", "Failing PdTRC landing claims with the best law (29) setting our search "
                  "found (`studies/landing-law.yaml`; the same run with these overrides):", ""]
        lines += [f"- {c.paper}, {c.claim}: {c.best_law_29}" for c in laws]
    return "\n".join(lines) + "\n"


def _json_safe(value):
    """The package's JSON convention (:func:`sgo_drake.output.json_value`)."""
    from sgo_drake.output import json_value

    return json_value(value)


def default_jobs() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def reproduce(out_dir, only=None, jobs: int | None = None, force: bool = False,
              progress=sys.stderr, backend: str = "compiled") -> list:
    """Run the figures ``only`` (default all) into ``out_dir`` atomically; return the claims.

    ``backend``: how each run simulates (``simulate``'s ``backend``: compiled or python).

    Raises ValueError (bad names, a dangerous ``out_dir``), FileExistsError (non-empty
    ``out_dir`` without ``force``; :class:`~sgo_drake.output.OutputLockedError` if another
    run is writing it) before any simulation, SimulationError if a run fails (nothing is
    written).

    The output folder is reserved (:func:`sgo_drake.output.reserve_output`, the lock file
    ``.<name>.lock`` beside it) before the first simulation and until the files are in
    place; what the reservation cleaned on the way is printed to ``progress``. While it
    runs, in the main thread, SIGTERM and SIGHUP raise
    :class:`~sgo_drake.output.Interrupted` (a SystemExit with status 128 + signum: 143,
    129) and SIGINT KeyboardInterrupt (:func:`sgo_drake.output.signals_as_exceptions`):
    the worker processes are stopped, the temporary output removed, the lock released and
    the exception re-raised; the previous handlers are restored when it returns. The
    worker processes die with this process even if it is killed (SIGKILL; Linux
    ``PR_SET_PDEATHSIG``, elsewhere a thread that watches the parent).
    """
    from sgo_drake.output import reserve_output, signals_as_exceptions

    names = list(FIGURES) if not only else list(dict.fromkeys(only))
    bad = [n for n in names if n not in FIGURES]
    if bad:
        raise ValueError(f"figure {bad[0]!r} is invalid: allowed values are "
                         f"{', '.join(FIGURES)}")
    from sgo_drake.catalog import check_backend

    check_backend(backend)
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"--jobs = {jobs} is invalid: allowed range is [1, inf)")
    with signals_as_exceptions(), reserve_output(out_dir, force) as reservation:
        if reservation.notes and progress is not None:
            print(f"sgo-drake reproduce: {reservation.note_line()}", file=progress,
                  flush=True)
        keys = list(dict.fromkeys(k for n in names for k in FIGURES[n].runs))
        parallel = jobs > 1 and len(keys) > 1 and (os.cpu_count() or 1) > 1
        pool, workers = None, min(jobs, len(keys))
        if parallel:  # the workers import pydrake while this process checks the runs
            pool = spawn_pool(workers)
            for _ in range(workers):
                pool.submit(_warm_up)
        with _stopped_on_error(pool):
            configs = {k: run_config(k) for k in keys}  # validates before any simulation
        start = time.perf_counter()
        results, metrics = {}, {}
        with _stopped_on_error(pool), reservation.atomic_dir() as tmp:
            dirs = {k: str(tmp / "runs" / run_name(configs[k])) for k in keys}
            total = len(keys)

            def report(n, key, wall):
                c = configs[key]
                if progress is not None:
                    print(f"sgo-drake reproduce: run {n} of {total}: {run_name(c)} "
                          f"({c.scenario.t_final:g} s simulated, {wall:.1f} s wall)",
                          file=progress, flush=True)

            figures = [(name, str(tmp / FIGURES[name].filename)) for name in names]
            best_law = dict.fromkeys(k for k in LANDING_CLAIM_RUNS if k in keys)
            if parallel:
                _run_parallel(keys, dirs, pool, workers, configs, metrics, report, backend,
                              figures, best_law)
            else:
                for n, key in enumerate(keys, 1):
                    results[key], metrics[key], wall = _execute(key, dirs[key], backend)
                    report(n, key, wall)
                for name, path in figures:
                    _save_figure_file(name, results, configs, path)
                for key in best_law:
                    best_law[key] = _best_law_metric(key, backend)
            claims = []
            for name in names:
                claims += figure_claims(name, metrics, configs)
            for c in claims:  # a line per failing PdTRC landing claim
                if not c.holds and c.key in best_law and \
                        c.metric.startswith("landing_force_error_max"):
                    c.best_law_29 = best_law_text(best_law[c.key])
            wall_time = time.perf_counter() - start
            (tmp / "summary.md").write_text(summary_markdown(claims, wall_time, total, jobs))
            (tmp / "summary.json").write_text(json.dumps({
                "figures": {n: {"file": FIGURES[n].filename, "paper": FIGURES[n].paper,
                                "runs": [run_name(configs[k]) for k in FIGURES[n].runs]}
                            for n in names},
                "claims": [c.as_dict() for c in claims],
                "runs": {run_name(configs[k]): {kk: _json_safe(v)
                                                for kk, v in metrics[k].items()}
                         for k in keys},
                "wall_time_s": wall_time, "jobs": jobs, "backend": backend},
                indent=2) + "\n")
    return claims
