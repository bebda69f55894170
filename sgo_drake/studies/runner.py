"""Run a study: every run of a spec, in a local process pool or on a Dask cluster.

The output folder ``DIR``:

- ``study.yaml``: the spec as given, written first (a fresh study replaces ``DIR`` at
  once by a folder holding only ``study.yaml`` and the header of ``results.csv``, through
  the reservation's atomic folder; ``--force`` is needed for a non-empty ``DIR``);
- ``results.csv``: one row per finished run, appended in place as runs finish (each line
  written, flushed and fsync-ed): it survives an interruption, and ``resume=True``
  continues it (a trailing partial line is dropped, finished run ids are skipped);
- at the end, atomically (temporary file + rename): ``results.csv`` rewritten sorted by
  run id, ``results.parquet`` (if pyarrow is installed), ``summary.json``,
  ``summary.md`` and ``histograms.png``.

The folder is reserved (the lock file ``.<name>.lock`` beside it,
:func:`sgo_drake.output.reserve_output`) for the whole study.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import csv
import io
import math
import os
import sys
import time
from pathlib import Path

from sgo_drake.studies.spec import SpecError, StudySpec, load_spec, parse_spec_text

#: Statuses of a row.
STATUSES = ("ok", "failed", "diverged", "timeout")
FIXED_COLUMNS = ("run",)
TAIL_COLUMNS = ("status", "message", "wall_time_s")
MESSAGE_LIMIT = 500


def columns(spec: StudySpec) -> list:
    return list(FIXED_COLUMNS) + spec.varied + list(spec.metrics) + list(TAIL_COLUMNS)


# ----------------------------------------------------------------------------------------
# One run (in a worker process, a Dask worker or this process)


def _one_line(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= MESSAGE_LIMIT else text[:MESSAGE_LIMIT - 3] + "..."


def classify_failure(err: BaseException) -> str:
    """Row status of a run that raised ``err``."""
    text = str(err)
    if "wall-clock budget" in text:
        return "timeout"
    if "diverged" in text or "non-finite" in text:
        return "diverged"
    return "failed"


def execute_run(task: dict) -> dict:
    """Run one task (a plain dict: picklable for any engine); return its row (a dict).

    Never raises for a run that fails: a SimulationError (diverged, stalled, past its time
    limit) or a ValueError/other error at run time becomes a row with status
    ``diverged``/``timeout``/``failed`` and the message.
    """
    from sgo_drake.analysis.watchdog import RunBudget
    from sgo_drake.scenarios import resolve_run, run

    start = time.perf_counter()
    row = {"run": task["run"], **task["values"]}
    try:
        config = resolve_run(task["scenario"], controller=task["controller"],
                             overrides=task["overrides"], command="study")
        nominal = controllers_model(task["scenario"], task["controller"],
                                    task.get("nominal_overrides"))
        _, metrics = run(config, budget=RunBudget(wall_time_s=task["time_limit_s"]),
                         progress=False, nominal=nominal)
        for m in task["metrics"]:
            row[m] = metrics.get(m)
        row["status"], row["message"] = "ok", ""
    except Exception as err:  # noqa: BLE001 - every failure of a run becomes its row
        for m in task["metrics"]:
            row[m] = None
        row["status"] = classify_failure(err)
        row["message"] = _one_line(f"{type(err).__name__}: {err}" if not isinstance(
            err, (ValueError, RuntimeError)) else str(err))
    row["wall_time_s"] = time.perf_counter() - start
    return row


def controllers_model(scenario: str, controller, nominal_overrides):
    """The controllers' model of a run from its ``nominal_overrides``
    (:func:`nominal_overrides`): None when they know the drawn rig, else the parameters of
    the fixed set (they keep the nominal rig while the drawn one varies)."""
    if nominal_overrides is None:
        return None
    from sgo_drake.scenarios import resolve_run

    return resolve_run(scenario, controller=controller, overrides=nominal_overrides,
                       command="study").params


def nominal_overrides(spec: StudySpec, values: dict):
    """The controllers' model of a run: None (they know the drawn rig), or the fixed set
    with only the run's controller (``controller_model: nominal``)."""
    if spec.controller_model != "nominal":
        return None
    from sgo_drake.studies.spec import value_text

    keep = {k: v for k, v in values.items() if k == "controller"}
    return spec.fixed_overrides() + [f"{k}={value_text(v)}" for k, v in keep.items()]


def make_task(spec: StudySpec, index: int) -> dict:
    values = spec.values(index)
    return {"run": index, "scenario": spec.scenario, "controller": spec.controller,
            "overrides": spec.overrides(index), "values": values,
            "nominal_overrides": nominal_overrides(spec, values),
            "metrics": list(spec.metrics), "time_limit_s": spec.time_limit_s}


# ----------------------------------------------------------------------------------------
# The results table


def cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else {math.inf: "inf",
                                                         -math.inf: "-inf"}.get(value, "nan")
    if hasattr(value, "item"):
        return cell(value.item())
    return str(value)


def row_line(cols: list, row: dict) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([cell(row.get(c)) for c in cols])
    return buf.getvalue()


class ResultsFile:
    """``results.csv`` opened for appending whole lines, each fsync-ed."""

    def __init__(self, path: Path, cols: list):
        self.path, self.cols = path, cols
        self._fh = open(path, "ab")

    def append(self, row: dict) -> None:
        self._fh.write(row_line(self.cols, row).encode("utf-8"))
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self):
        self._fh.close()


def header_line(cols: list) -> str:
    return row_line(cols, {c: c for c in cols})


def read_rows(path: Path, cols: list, repair: bool = False) -> list:
    """The complete rows (dicts of str) of ``results.csv``. ``repair``: truncate a trailing
    partial line (a run interrupted while writing) in the file itself."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        keep = data.rfind(b"\n") + 1
        data = data[:keep]
        if repair:
            with open(path, "r+b") as fh:
                fh.truncate(keep)
                fh.flush()
                os.fsync(fh.fileno())
    text = data.decode("utf-8")
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        if repair:
            with open(path, "wb") as fh:
                fh.write(header_line(cols).encode())
        return []
    if header != cols:
        raise SpecError(f"{path} has the columns {', '.join(header)}, not those of this "
                        f"spec ({', '.join(cols)}): it belongs to another study")
    rows = []
    for fields in reader:
        if len(fields) != len(cols):
            continue
        rows.append(dict(zip(cols, fields)))
    return rows


# ----------------------------------------------------------------------------------------
# Progress


class Progress:
    """Runs done, failures, rate and ETA on a stream (stderr), at most once a second."""

    def __init__(self, total: int, done: int, enabled: bool, stream=None):
        self.total, self.done, self.enabled = total, done, enabled
        self.stream = stream or sys.stderr
        self.failed = 0
        self.new = 0
        self.start = time.perf_counter()
        self._last = -math.inf

    def update(self, row: dict) -> None:
        self.done += 1
        self.new += 1
        self.failed += row["status"] != "ok"
        now = time.perf_counter()
        if not self.enabled or (now - self._last < 1.0 and self.done < self.total):
            return
        self._last = now
        rate = self.new / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        print(f"sgo-drake study: {self.done}/{self.total} runs done, {self.failed} failed, "
              f"{rate * 60:.1f} runs/min, ETA {_duration(eta)}", file=self.stream,
              flush=True)


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


# ----------------------------------------------------------------------------------------
# Engines: each yields rows as runs finish


def _rows_in_process(tasks):
    for task in tasks:
        yield execute_run(task)


def _rows_local_pool(tasks, workers: int):
    from sgo_drake.workers import spawn_pool, stop_pool

    pool = spawn_pool(workers)
    try:
        futures = [pool.submit(execute_run, t) for t in tasks]
        for fut in concurrent.futures.as_completed(futures):
            try:
                yield fut.result()
            except concurrent.futures.process.BrokenProcessPool:
                raise RuntimeError("a worker process died (killed or crashed); the rows "
                                   "written so far are kept: run again with --resume to "
                                   "continue") from None
    except BaseException:
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def _rows_dask(tasks, address):
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ImportError("scheduler needs Dask: pip install 'sgo-drake[dask]' (or "
                          "'dask[distributed]')") from None
    client = address if isinstance(address, Client) else Client(address)
    futures = []
    try:
        futures = [client.submit(execute_run, t, pure=False) for t in tasks]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        with contextlib.suppress(Exception):
            client.cancel([f for f in futures if not f.done()])
        if client is not address:
            with contextlib.suppress(Exception):
                client.close()


def _rows_dask_local(tasks, workers: int):
    """The Dask engine on a LocalCluster of ``workers`` processes on 127.0.0.1."""
    try:
        from dask.distributed import LocalCluster
    except ImportError:
        raise ImportError("scheduler 'local' needs Dask: pip install 'sgo-drake[dask]' "
                          "(or 'dask[distributed]')") from None
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None) as cluster:
        yield from _rows_dask(tasks, cluster.scheduler_address)


# ----------------------------------------------------------------------------------------


def _prepare_dir(reservation, spec_text: str, cols: list) -> None:
    """Replace the output folder by one holding study.yaml and the results header."""
    with reservation.atomic_dir() as tmp:
        (tmp / "study.yaml").write_text(spec_text, encoding="utf-8")
        with open(tmp / "results.csv", "wb") as fh:
            fh.write(header_line(cols).encode())
            fh.flush()
            os.fsync(fh.fileno())


def _check_resume(out: Path, spec: StudySpec) -> None:
    old_file = out / "study.yaml"
    try:
        old = parse_spec_text(old_file.read_text(encoding="utf-8"), str(old_file))
    except (OSError, SpecError) as err:
        raise SpecError(f"--resume: {old_file} cannot be read as a study spec ({err}); "
                        "start again without --resume (with --force)") from None
    if old != spec:
        raise SpecError(f"--resume: the spec differs from {old_file}, the spec this study "
                        "was started with: resume with that spec, or start again with "
                        "--force")


def run_study(spec, out_dir, workers: int | None = None, scheduler=None,
              resume: bool = False, force: bool = False, progress=None) -> dict:
    """Run every run of ``spec`` (a :class:`StudySpec` or a spec file) into ``out_dir``.

    The spec is validated (every run's overrides through ``resolve_run``) before any run
    (:class:`SpecError`). ``workers``: processes of the local spawn pool (default
    ``os.cpu_count()``; 1 runs in this process). ``scheduler``: a Dask scheduler address
    (``"tcp://host:port"``) or a ``dask.distributed.Client``: the runs go there instead
    (one ``client.submit`` per run); ``"local"``: a Dask ``LocalCluster`` of ``workers``
    processes on 127.0.0.1, started for the study.
    ``resume``: continue the study in ``out_dir`` (runs already in ``results.csv`` are not
    run again; the spec must be the one in ``study.yaml``). ``progress``: None (only when
    stderr is a terminal), True, False, or a stream. Returns the summary (see
    :func:`sgo_drake.studies.report.summarize`).
    """
    from sgo_drake.output import reserve_output
    from sgo_drake.studies.report import write_final

    if isinstance(spec, StudySpec):
        spec_text = _spec_yaml(spec)
    else:
        from sgo_drake.params import read_yaml_text

        try:
            spec_text = read_yaml_text(spec)
        except ValueError as err:
            raise SpecError(str(err)) from None
        spec = parse_spec_text(spec_text, str(spec))
    spec.validate()
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers = {workers!r} is invalid: allowed range is an integer "
                         "in [1, inf)")
    cols = columns(spec)
    out = Path(out_dir)
    stream = progress if hasattr(progress, "write") else sys.stderr
    enabled = bool(progress) if progress is not None and not hasattr(progress, "write") \
        else (hasattr(progress, "write") or stream.isatty())
    if spec.optimize is not None:
        return _run_optimize(spec, spec_text, out, workers, scheduler, resume, force,
                             enabled, stream)
    fresh = not (resume and (out / "study.yaml").exists())
    if resume and not fresh:
        _check_resume(out, spec)
    with reserve_output(out, force=force or not fresh) as reservation:
        if fresh:
            _prepare_dir(reservation, spec_text, cols)
        results = out / "results.csv"
        if not results.exists():  # removed by hand: the study starts over in DIR
            results.write_bytes(header_line(cols).encode())
        rows = read_rows(results, cols, repair=True)
        done = {int(r["run"]) for r in rows if r["status"] in STATUSES}
        todo = [i for i in range(spec.n_runs) if i not in done]
        tasks = [make_task(spec, i) for i in todo]
        bar = Progress(spec.n_runs, spec.n_runs - len(todo), enabled, stream)
        start = time.perf_counter()
        if scheduler == "local":
            engine = _rows_dask_local(tasks, workers)
        elif scheduler is not None:
            engine = _rows_dask(tasks, scheduler)
        elif workers == 1 or len(tasks) <= 1:
            engine = _rows_in_process(tasks)
        else:
            engine = _rows_local_pool(tasks, min(workers, len(tasks)))
        sink = ResultsFile(results, cols)
        try:
            for row in engine:
                sink.append(row)
                bar.update(row)
        finally:
            sink.close()
            if hasattr(engine, "close"):
                engine.close()
        wall = time.perf_counter() - start
        rows = read_rows(results, cols)
        return write_final(out, spec, cols, rows, wall_time_s=wall, new_runs=len(tasks),
                           workers=None if scheduler is not None else workers,
                           scheduler=None if scheduler is None else str(scheduler))


# ----------------------------------------------------------------------------------------
# Optimise mode

#: Objective of a run that failed, diverged, timed out or has no finite value (the
#: optimiser's view; the row keeps its status and an empty metric).
PENALTY = 1.0e12


def objective_value(spec: StudySpec, row: dict) -> float:
    """The value the optimiser minimises for ``row`` (negated for maximize; PENALTY for
    a run that is not ok or has no finite objective)."""
    opt = spec.optimize
    value = row.get(opt.objective)
    if row.get("status") != "ok" or value is None:
        return PENALTY
    try:
        value = float(value)
    except (TypeError, ValueError):
        return PENALTY
    if not math.isfinite(value):
        return PENALTY
    return value if opt.direction == "minimize" else -value


def optimize_task(spec: StudySpec, index: int, values: dict) -> dict:
    from sgo_drake.studies.spec import value_text

    return {"run": index, "scenario": spec.scenario, "controller": spec.controller,
            "overrides": spec.fixed_overrides() + [f"{k}={value_text(v)}"
                                                   for k, v in values.items()],
            "values": values, "nominal_overrides": nominal_overrides(spec, values),
            "metrics": list(spec.metrics), "time_limit_s": spec.time_limit_s}


class _BatchEngine:
    """Runs batches of tasks through one engine kept for the whole optimisation: this
    process, a local spawn pool, or a Dask client (address, Client or 'local')."""

    def __init__(self, stack: contextlib.ExitStack, workers: int, scheduler):
        self.pool = self.client = None
        if scheduler is not None:
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError:
                raise ImportError("scheduler needs Dask: pip install 'sgo-drake[dask]' "
                                  "(or 'dask[distributed]')") from None
            if scheduler == "local":
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    host="127.0.0.1", dashboard_address=None))
                scheduler = cluster.scheduler_address
            self.client = scheduler if isinstance(scheduler, Client) else \
                stack.enter_context(Client(scheduler))
        elif workers > 1:
            from sgo_drake.workers import spawn_pool, stop_pool

            self.pool = spawn_pool(workers)
            stack.callback(stop_pool, self.pool)

    def rows(self, tasks):
        if self.client is not None:
            yield from _rows_dask(tasks, self.client)
        elif self.pool is not None:
            futures = [self.pool.submit(execute_run, t) for t in tasks]
            for fut in concurrent.futures.as_completed(futures):
                yield fut.result()
        else:
            yield from _rows_in_process(tasks)


def population_size(budget: int, n_params: int) -> tuple:
    """(popsize, population members) for differential_evolution within ``budget`` runs:
    members = max(5, popsize * n_params), at most half the budget when it allows (so at
    least one generation follows the initial population), popsize at most 15."""
    popsize = max(1, min(15, budget // (2 * n_params)))
    return popsize, max(5, popsize * n_params)


def _optimize(spec: StudySpec, engine: _BatchEngine, sink, bar) -> dict:
    import numpy as np
    from scipy.optimize import differential_evolution

    opt = spec.optimize
    names = [n for n, _, _ in opt.bounds]
    counter = [0]
    best = {}

    def evaluate_batch(_func, candidates):
        tasks = []
        candidates = list(candidates)
        for x in candidates[:max(0, opt.budget - counter[0])]:  # never past the budget
            values = {n: float(v) for n, v in zip(names, np.asarray(x, float))}
            tasks.append(optimize_task(spec, counter[0], values))
            counter[0] += 1
        got = {}
        for row in engine.rows(tasks):
            sink.append(row)
            bar.update(row)
            got[row["run"]] = row
        out = []
        for t in tasks:
            row = got[t["run"]]
            f = objective_value(spec, row)
            if not best or f < best["f"]:  # the first of equal values, in run order
                best.update(f=f, run=t["run"], values=t["values"])
            out.append(f)
        return out + [math.inf] * (len(candidates) - len(tasks))

    popsize, members = population_size(opt.budget, len(names))
    generations = max(0, -(-(opt.budget - members) // members))
    result = differential_evolution(
        lambda x: PENALTY, [(lo, hi) for _, lo, hi in opt.bounds], popsize=popsize,
        maxiter=generations, polish=False, updating="deferred",
        workers=evaluate_batch, rng=np.random.default_rng(spec.seed), init="latinhypercube")
    return {"evaluations": counter[0], "best_run": best.get("run"),
            "message": str(result.message)}


def _run_optimize(spec, spec_text, out, workers, scheduler, resume, force, enabled, stream):
    from sgo_drake.output import reserve_output
    from sgo_drake.studies.report import write_final

    if resume:
        raise SpecError("--resume is not supported for optimize studies yet: start again "
                        "with --force")
    cols = columns(spec)
    with reserve_output(out, force=force) as reservation:
        _prepare_dir(reservation, spec_text, cols)
        results = out / "results.csv"
        bar = Progress(spec.optimize.budget, 0, enabled, stream)
        start = time.perf_counter()
        sink = ResultsFile(results, cols)
        try:
            with contextlib.ExitStack() as stack:
                engine = _BatchEngine(stack, workers, scheduler)
                info = _optimize(spec, engine, sink, bar)
        finally:
            sink.close()
        wall = time.perf_counter() - start
        rows = read_rows(results, cols)
        return write_final(out, spec, cols, rows, wall_time_s=wall, new_runs=len(rows),
                           workers=None if scheduler is not None else workers,
                           scheduler=None if scheduler is None else str(scheduler),
                           optimizer=info)


def _spec_yaml(spec: StudySpec) -> str:
    import yaml

    return yaml.safe_dump(spec.raw, sort_keys=False)


__all__ = ["run_study", "execute_run", "columns", "read_rows", "STATUSES", "load_spec"]
