"""Reproduce the paper's figure set (Yan et al. 2025, Figs. 3-12) with embedded defaults.

:func:`reproduce` runs every simulation a chosen set of figures needs (each distinct run
once, in parallel processes when more than one core is available), writes one PNG per
paper figure, ``summary.md`` / ``summary.json`` (each figure-level claim of the paper
beside our number and whether it holds) and, per run, ``runs/<scenario>-<controller>-
<disturbance>/`` with ``signals.csv`` and ``params.yaml``.

The module is not called ``reproduce``: importing a submodule binds its name on the
package, which would hide the function ``sgo_drake.reproduce``. Drawing diagrams lives in
:mod:`sgo_drake.drawing`.

The figure set and the paper's claims (:data:`FIGURES`, :func:`figure_claims`, the summary
table) live in :mod:`sgo_drake.paper_claims`, drawing a figure in
:mod:`sgo_drake.paper_figures`; this module runs them and writes the output.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import math
import os
import sys
import time
from pathlib import Path

# the figure set, its claims and the summary table (re-exported: ``from
# sgo_drake.reproduction import FIGURES``)
from sgo_drake.paper_claims import (BEST_LAW_29, BEST_LAW_29_SOURCE, FIGURES,  # noqa: F401
                                    LANDING_CLAIM_RUNS, TARGETS, THREE, Claim, FigureSpec,
                                    RunKey, best_law_text, figure_claims, summary_markdown)
# bound to the name it had here (tests draw through ``reproduction._plot_figure``)
from sgo_drake.paper_figures import plot_figure as _plot_figure
from sgo_drake.workers import spawn_pool, stop_pool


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


__all__ = ["reproduce", "default_jobs", "run_config", "run_name", "best_law_config",
           "WorkerSimulationError", "RunKey", "THREE", "TARGETS", "FigureSpec", "FIGURES",
           "BEST_LAW_29", "BEST_LAW_29_SOURCE", "LANDING_CLAIM_RUNS", "best_law_text", "Claim",
           "figure_claims", "summary_markdown"]
