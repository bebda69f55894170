"""Run a built closed loop on Drake's Simulator and return its signals as numpy arrays."""

from __future__ import annotations

import csv
import math
import re
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from sgo_drake.analysis.progress import ProgressLine, wants_progress
from sgo_drake.analysis.watchdog import RunBudget, Watchdog, WatchdogStop
from sgo_drake.catalog import check_backend
from sgo_drake.diagrams.compiled import CompileError, compile_loop, root_state_index
from sgo_drake.diagrams.signals import SIGNAL_UNITS
from sgo_drake.params import copy_simulator_config


_CSV_HEADER = re.compile(r"^\s*(.*?)\s*\[(.*)\]\s*$")  # "name [unit]"


class SimulationError(RuntimeError):
    """The integrator failed or the run diverged; ``t_reached`` says how far it got."""

    def __init__(self, message: str, t_reached: float):
        super().__init__(message, t_reached)  # both in args: picklable across processes
        self.t_reached = t_reached

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass
class SimulationResult:
    """Logged signals by name (1-D arrays on a common time vector ``t``) and run facts."""

    signals: dict
    units: dict
    info: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; signals are {', '.join(self.signals)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.signals

    @property
    def t(self) -> np.ndarray:
        return self.signals["t"]

    @property
    def names(self) -> list:
        return list(self.signals)

    def after(self, t0: float) -> np.ndarray:
        """Boolean mask of the samples at t >= t0."""
        return self.t >= t0 - 1e-12

    def csv_header(self) -> list:
        return [f"{name} [{self.units.get(name, '-')}]" for name in self.signals]

    def write_csv(self, path) -> None:
        """Write every signal as a column, one row per logged time."""
        columns = np.column_stack([self.signals[n] for n in self.signals])
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.csv_header())
            for row in columns:
                writer.writerow([repr(float(v)) for v in row])

    @classmethod
    def read_csv(cls, path, info: dict | None = None) -> "SimulationResult":
        """The result :meth:`write_csv` wrote to ``path`` (values exact: written with
        ``repr``), with ``info`` (the CSV holds only the signals)."""
        path = Path(path)
        with open(path, newline="") as fh:
            reader = csv.reader(fh)
            try:
                header = next(reader)
            except StopIteration:
                raise ValueError(f"{path} is empty: expected a header row "
                                 "'name [unit],...'") from None
            names, units = [], {}
            for cell in header:
                match = _CSV_HEADER.match(cell)
                name = match.group(1) if match else cell.strip()
                names.append(name)
                if match and match.group(2) != "-":
                    units[name] = match.group(2)
            rows = [row for row in reader if row]
        if "t" not in names:
            raise ValueError(f"{path} has no column 't [s]': not a signals.csv of sgo-drake")
        try:
            data = np.array(rows, dtype=float).reshape(len(rows), len(names))
        except ValueError as err:
            raise ValueError(f"{path} has a row that is not {len(names)} numbers: {err}") \
                from None
        return cls({name: data[:, i] for i, name in enumerate(names)}, units,
                   dict(info or {}))


def _derived_signals(signals: dict, closed_loop) -> None:
    """Errors a user plots, computed from the logged raw signals."""
    rig = closed_loop.params.rig
    if "omega_ref" in signals:
        signals["omega_error"] = signals["omega"] - signals["omega_ref"]
        signals["v_ref"] = rig.R * signals["omega_ref"]
        signals["velocity_error"] = signals["x2_dot"] - signals["v_ref"]
    if "F_ref" in signals:
        signals["force_error"] = signals["F_p"] - signals["F_ref"]
    if closed_loop.phase in ("landing", "mission"):  # the force the PAM must hold
        rig = closed_loop.params.rig
        signals["F_s"] = np.full_like(signals["t"], rig.M * (rig.g - closed_loop.scenario.a_r))
    if "d" in signals:
        # the torque-equivalent disturbance the observer estimates: with the rigid PAM of
        # the descent a load force acts on the drum as r d_load; the landing (load-cell)
        # observer measures F_p, so a load force never reaches its d_ap
        load_term = rig.r * signals.get("d_load", 0.0) if closed_loop.phase == "descent" else 0.0
        signals["d_total"] = signals["d"] + load_term
    if "d_hat" in signals and "d_total" in signals:
        signals["observer_error"] = signals["d_hat"] - signals["d_total"]


def _ideal_touchdown(scenario) -> float:
    """Touchdown time [s] of a drop from h at a_r."""
    return math.sqrt(2.0 * scenario.h / scenario.a_r)


def _descent_touchdown_guard(closed_loop, state_index):
    """For a descent-only loop, ``fn(root_context)`` that ends the run when the load reaches
    the support (x2 < 0): the descent diagram has no landing laws (and the reduced plant no
    support), so what follows is a run past its scenario, not a result."""
    if closed_loop.phase != "descent":
        return None
    plant = closed_loop.plant
    body = plant.load if plant.variant == "full" else plant.motor_drum  # x2 = x1 if rigid

    scenario = closed_loop.scenario
    t_ideal = _ideal_touchdown(scenario)

    index = state_index(body)  # x2 is the body's first state
    last = [None, None]  # (t, x2) at the watchdog's previous check

    def stop_when(root_context, x):
        x2, t = x[index], root_context.get_time()
        t_last, x2_last = last
        last[:] = t, x2
        if not x2 < 0.0:
            return None
        # the watchdog checks every few steps: the crossing between its last two checks
        if t_last is not None and x2_last >= 0.0 and t > t_last:
            t = t_last + (t - t_last) * x2_last / (x2_last - x2)
        if t < 0.5 * t_ideal:
            return (f"the run diverged: the load reached the landing support at t = {t:.4g} "
                    f"s, long before the touchdown of a drop from h = {scenario.h:g} m at a_r "
                    f"({t_ideal:.4g} s)")
        return (f"the load reached the landing support at t = {t:.4g} s in a descent-only "
                "run (the descent diagram has no landing laws): end the run before touchdown "
                "(t_final) or simulate the mission scenario")

    return stop_when


class CompiledBackendFallback(UserWarning):
    """The compiled backend could not take a loop: it ran on the Python diagram."""


def root_state_index_in(diagram):
    """``index(system)``: where ``system``'s first continuous state sits in ``diagram``'s
    continuous state vector (the Python diagram's counterpart of
    :meth:`~sgo_drake.diagrams.compiled.CompiledLoop.root_state_index`)."""
    def index(system):
        return root_state_index(diagram, lambda ctx, values: system.GetMyMutableContextFromRoot(
            ctx).SetContinuousState(values), system.num_continuous_states())
    return index


def prepare_backend(closed_loop, backend: str):
    """(diagram, context, logger, state_index, info) of the backend that runs ``closed_loop``;
    a loop the compiled backend cannot take runs on the Python diagram, with a warning
    (one line) naming the system and why."""
    diagram = closed_loop.diagram
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(closed_loop.params.sensors.noise_seed))
    closed_loop.initialize(context)
    info = dict(backend="python")
    if backend == "python":
        return diagram, context, closed_loop.logger, root_state_index_in(diagram), info
    start = time.perf_counter()
    try:
        compiled = compile_loop(closed_loop)
        compiled_context = compiled.context_like(context)
    except CompileError as err:
        message = f"compiled backend: {err}; running the Python diagram"
        warnings.warn(message, CompiledBackendFallback, stacklevel=3)
        info["backend_note"] = message
        return diagram, context, closed_loop.logger, root_state_index_in(diagram), info
    # the compile (or cache hit) of this call: a ClosedLoop compiles once
    info.update(backend="compiled", compile_time_s=time.perf_counter() - start,
                python_systems=dict(compiled.kept))
    return (compiled.diagram, compiled_context, compiled.system(closed_loop.logger),
            compiled.root_state_index, info)


def simulate(closed_loop, t_final: float | None = None,
             config: SimulatorConfig | None = None, progress=None,
             budget: RunBudget | None = None, allow_long: bool = False,
             backend: str = "compiled") -> SimulationResult:
    r"""Simulate ``closed_loop`` (a builder's ``ClosedLoop``) from its initial state.

    ``backend``: ``"compiled"`` (default) runs a copy of the diagram whose continuous laws
    are fused into C++ ``SymbolicVectorSystem``\ s derived from the LeafSystems
    (:mod:`sgo_drake.diagrams.compiled`; compiled once per ClosedLoop and cached), with
    the hybrid and sampled systems as they are; ``"python"`` runs the diagram as built.
    Both use the same Simulator, integrator and config, and log the same signals.
    ``info["backend"]`` says which ran; a loop that cannot compile runs on the Python
    diagram with a :class:`CompiledBackendFallback` warning saying which system and why.

    ``t_final`` and ``config`` default to the scenario's. The context's accuracy is set to
    the config's, so witness functions are isolated to it.

    ``progress``: a line on stderr for runs longer than about 2 s of wall time (``None``:
    only when stderr is a terminal; ``True``: always; ``False``: never; or a
    :class:`ProgressLine` of your own), driven by ``Simulator.set_monitor``.

    ``budget`` (default :class:`RunBudget`'s): a watchdog stops the run on a non-finite
    state, a stall (no step completed for ``stall_s``, or steps below a floor), or past the
    wall-clock or step budget, with a one-line reason. A ``t_final`` whose expected wall time
    exceeds the budget is refused before running (ValueError) unless ``allow_long``.

    Raises SimulationError if the integrator fails, the watchdog stops the run, or a signal
    becomes non-finite.
    """
    scenario = closed_loop.scenario
    t_final = scenario.t_final if t_final is None else t_final
    config = copy_simulator_config(scenario.simulator_config if config is None else config)
    budget = RunBudget() if budget is None else budget
    if not isinstance(budget, RunBudget):
        raise TypeError(f"budget = {budget!r} is invalid: expected a RunBudget")
    if isinstance(t_final, bool) or not isinstance(t_final, (int, float)) or \
            not math.isfinite(t_final) or not t_final > 0:
        raise ValueError(f"t_final = {t_final!r} is invalid: allowed range is (0, inf) s")
    budget.check_t_final(t_final, allow_long)
    check_backend(backend)
    diagram, context, logger, state_index, backend_info = prepare_backend(closed_loop, backend)
    simulator = Simulator(diagram, context)
    ApplySimulatorConfig(config, simulator)
    context.SetAccuracy(config.accuracy)
    line = None
    if isinstance(progress, ProgressLine):
        line = progress
    elif wants_progress(progress):
        line = ProgressLine(t_final, label=f"sgo-drake ({closed_loop.phase})",
                            t_start=context.get_time())
    guard = _descent_touchdown_guard(closed_loop, state_index)
    watchdog = Watchdog(diagram, budget, t_final=t_final, then=line, stop_when=guard)
    simulator.set_monitor(watchdog.monitor)
    start = time.perf_counter()
    try:
        with watchdog:
            simulator.Initialize()
            simulator.AdvanceTo(t_final)
        if line is not None and line.printed:  # the watchdog shows it every few steps only
            line(context.get_time(), force=True)
    except (RuntimeError, WatchdogStop) as err:
        t_now = context.get_time()
        reason = watchdog.reason or f"simulation failed at t = {t_now:.6g} s: {err}"
        raise SimulationError(reason, t_now) from None
    finally:
        if line is not None:
            line.finish()
    if watchdog.reason is not None:
        raise SimulationError(watchdog.reason, context.get_time())
    wall = time.perf_counter() - start
    log = logger.FindLog(context)
    t = np.array(log.sample_times())
    data = np.array(log.data())
    signals = {"t": t}
    for i, name in enumerate(closed_loop.signal_names):
        signals[name] = data[i].copy()
    bad = [n for n, v in signals.items() if not np.all(np.isfinite(v))]
    if bad:
        first = min(float(t[~np.isfinite(signals[n])][0]) for n in bad)
        raise SimulationError(f"the run diverged: {', '.join(bad)} became non-finite at "
                              f"t = {first:.6g} s", first)
    _derived_signals(signals, closed_loop)
    units = {name: SIGNAL_UNITS.get(name, "-") for name in signals}
    stats = simulator.get_integrator()
    info = dict(t_final=float(t_final), wall_time_s=wall,
                realtime_factor=(t_final / wall if wall > 0 else math.inf),
                integration_scheme=config.integration_scheme, accuracy=config.accuracy,
                max_step_size=config.max_step_size,
                integrator_steps=int(stats.get_num_steps_taken()),
                derivative_evaluations=int(stats.get_num_derivative_evaluations()),
                controller=closed_loop.controller, plant=closed_loop.plant.variant,
                target=scenario.target, disturbance=scenario.disturbance.kind,
                **backend_info)
    return SimulationResult(signals=signals, units=units, info=info)
