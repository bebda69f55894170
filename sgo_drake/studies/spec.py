"""Study specs: a YAML file naming a scenario, what varies and how, and what to keep.

A spec is loaded without trusting it (:func:`sgo_drake.params.check_yaml_text`: size,
aliases, anchors, tags, duplicate keys are refused before ``yaml.safe_load``) and checked
completely before any run (:func:`load_spec`, :class:`StudySpec.validate`): every
problem raises :class:`SpecError` (a ValueError, exit 2 in the CLI) whose message names
the entry, e.g. ``vary.rig.m_l: uniform [lo, hi] needs lo < hi``.

Draws. Draw ``j`` of a Monte Carlo study draws parameter ``name`` from
``numpy.random.default_rng([seed, j, crc32(name)])``: its values depend only on the
study seed, the draw index and the parameter's name, never on the worker count, the
engine, the order of completion or the other varied parameters. ``vary`` with ``samples``
may be crossed with a ``grid``: run ``i = j * combinations + k`` is draw ``j`` at grid
combination ``k`` (e.g. ``grid: {controller: [pdtrc, ffpid, ofmpc]}``: every controller on
the same drawn rigs). Without a grid, run ``i`` is draw ``i``.

``vary`` distributions are :mod:`sgo_drake.studies.spec_vary`, the ``optimize`` block
:mod:`sgo_drake.studies.spec_optimize`, :class:`SpecError` and the checks every entry
shares :mod:`sgo_drake.studies.spec_checks`; their public names are re-exported here.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from sgo_drake.studies.spec_checks import (BOOLEAN_METRICS, PHASE_METRICS,  # noqa: F401
                                           QP_METRICS, SpecError, is_int, is_real, one_of,
                                           shown_value, value_text)
from sgo_drake.studies.spec_optimize import (MAX_BUDGET, OPTIMIZE_DIRECTIONS,  # noqa: F401
                                             OPTIMIZE_KEYS, OPTIMIZE_METHODS, Optimize,
                                             parse_optimize)
from sgo_drake.studies.spec_vary import (DISTRIBUTION_OPTIONS, DISTRIBUTIONS,  # noqa: F401
                                         MAX_REDRAWS, MIN_BOUNDS_MASS, NORMAL_CHECK_SIGMAS,
                                         Distribution, check_support, parse_distribution)

#: Keys of a spec file.
SPEC_KEYS = ("scenario", "controller", "description", "set", "vary", "grid", "samples",
             "seed", "metrics", "time_limit_s", "optimize", "controller_model", "pareto")

#: What the controllers' model is: ``drawn`` (they know each run's rig: the drawn values)
#: or ``nominal`` (they keep the fixed set's parameters while the rig varies: robustness).
CONTROLLER_MODELS = ("drawn", "nominal")
DEFAULT_TIME_LIMIT_S = 120.0
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class StudySpec:
    """A loaded, checked spec (see the module docstring and the README's schema)."""

    scenario: str
    controller: str | None = None
    description: str = ""
    set: dict = field(default_factory=dict)
    vary: tuple = ()  # Distribution, in spec order
    grid: tuple = ()  # (name, values), in spec order
    samples: int | None = None
    seed: int = 0
    metrics: tuple = ()
    time_limit_s: float = DEFAULT_TIME_LIMIT_S
    optimize: Optimize | None = None
    controller_model: str = "drawn"
    pareto: tuple = ()  # two metrics to minimise together: the summary's Pareto front
    raw: dict = field(default_factory=dict, compare=False)

    @property
    def varied(self) -> list:
        if self.optimize is not None:
            return [n for n, _, _ in self.optimize.bounds]
        return [d.name for d in self.vary] + [n for n, _ in self.grid]

    @property
    def combinations(self) -> int:
        """How many combinations the grid has (1 without a grid)."""
        return math.prod(len(v) for _, v in self.grid)

    @property
    def n_runs(self) -> int:
        if self.optimize is not None:
            return self.optimize.budget
        return self.combinations * (int(self.samples) if self.vary else 1)

    @property
    def phase(self) -> str:
        from sgo_drake.scenarios import SCENARIOS

        return SCENARIOS[self.scenario].phase

    def fixed_overrides(self) -> list:
        return [f"{k}={value_text(v)}" for k, v in self.set.items()]

    def values(self, index: int) -> dict:
        """The varied values of run ``index`` (name -> value), from (seed, index) only."""
        if self.optimize is not None:
            raise SpecError("an optimize study has no planned runs: the optimiser picks them")
        if not 0 <= index < self.n_runs:
            raise IndexError(f"run {index} is outside the study (0 to {self.n_runs - 1})")
        # run = draw * combinations + combination: a draw's grid runs are neighbours, and
        # they share the draw (paired: e.g. each controller sees the same rigs)
        draw, rest = divmod(index, self.combinations)
        out = {}
        for name, vals in reversed(self.grid):
            rest, k = divmod(rest, len(vals))
            out[name] = vals[k]
        drawn = {d.name: d.draw(np.random.default_rng(
            [self.seed, draw, zlib.crc32(d.name.encode())])) for d in self.vary}
        return {**drawn, **{n: out[n] for n, _ in self.grid}}

    def overrides(self, index: int) -> list:
        return self.fixed_overrides() + [f"{k}={value_text(v)}"
                                         for k, v in self.values(index).items()]

    def resolve(self, index: int | None = None):
        """The RunConfig of run ``index`` (None: the fixed part only)."""
        from sgo_drake.scenarios import resolve_run

        overrides = self.fixed_overrides() if index is None else self.overrides(index)
        return resolve_run(self.scenario, controller=self.controller, overrides=overrides,
                           command="study")

    def budget(self):
        from sgo_drake.analysis.watchdog import RunBudget

        return RunBudget(wall_time_s=self.time_limit_s)

    def validate(self, check_runs: bool = True) -> None:
        """Check everything a run can need, before any run; SpecError naming the entry."""
        from sgo_drake.scenarios import check_budget

        try:
            base = self.resolve()
        except ValueError as err:
            raise SpecError(f"set: {err}") from None
        if self.optimize is not None:
            self.optimize.check(self, base)
            return
        for dist in self.vary:
            check_support(dist, base)
        names = [d.name for d in self.vary] + [n for n, _ in self.grid]
        for name in names:  # the name itself, with a value from its own entry
            probe = (self.values(0)[name] if self.n_runs else None)
            try:
                self.resolve_with({name: probe})
            except ValueError as err:
                entry = "vary" if name in [d.name for d in self.vary] else "grid"
                raise SpecError(f"{entry}.{name}: {err}") from None
        for name, vals in self.grid:
            for v in vals:
                try:
                    self.resolve_with({name: v})
                except ValueError as err:
                    raise SpecError(f"grid.{name}: value {v!r}: {err}") from None
        if check_runs:
            for i in range(self.n_runs):
                try:
                    config = self.resolve(i)
                except ValueError as err:
                    raise SpecError(f"run {i} ({_values_text(self.values(i))}): {err}"
                                    ) from None
                try:
                    check_budget(config, budget=self.budget())
                except ValueError as err:
                    raise SpecError(f"time_limit_s: run {i}: {err}") from None
        else:
            try:
                check_budget(base, budget=self.budget())
            except ValueError as err:
                raise SpecError(f"time_limit_s: {err}") from None

    def resolve_with(self, values: dict):
        from sgo_drake.scenarios import resolve_run

        return resolve_run(self.scenario, controller=self.controller,
                           overrides=self.fixed_overrides() +
                           [f"{k}={value_text(v)}" for k, v in values.items()],
                           command="study")


def _values_text(values: dict) -> str:
    return ", ".join(f"{k}={value_text(v)}" for k, v in values.items())


def spec_from_data(data, source: str = "spec") -> StudySpec:
    """A :class:`StudySpec` from the loaded YAML ``data`` (not yet :meth:`validated
    <StudySpec.validate>`); SpecError naming the entry."""
    from sgo_drake.scenarios import SCENARIOS, controllers_for

    if not isinstance(data, dict):
        raise SpecError(f"{source}: expected a mapping of {', '.join(SPEC_KEYS)}, got "
                        f"{shown_value(data)}")
    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise SpecError(f"{unknown[0]}: unknown key (allowed keys are {', '.join(SPEC_KEYS)})")
    scenario = data.get("scenario")
    if scenario not in SCENARIOS:
        raise SpecError(f"scenario = {shown_value(scenario)} is invalid: allowed values are "
                        f"{', '.join(SCENARIOS)}" if "scenario" in data else
                        "scenario: missing (the scenario to run, e.g. descent-moon)")
    phase = SCENARIOS[scenario].phase
    controller = data.get("controller")
    if controller is not None and controller not in controllers_for(phase):
        raise SpecError(f"controller = {shown_value(controller)} is invalid for {scenario}: "
                        f"allowed values are {', '.join(controllers_for(phase))}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SpecError("description: expected a string")
    fixed = data.get("set") or {}
    if not isinstance(fixed, dict) or not all(isinstance(k, str) for k in fixed):
        raise SpecError(f"set = {shown_value(fixed)} is invalid: expected a mapping of --set "
                        "names to values, e.g. {landing.T_d: 0.6}")
    vary_raw = data.get("vary") or {}
    grid_raw = data.get("grid") or {}
    if not isinstance(vary_raw, dict):
        raise SpecError(f"vary = {shown_value(vary_raw)} is invalid: expected a mapping of "
                        "--set names to distributions")
    if not isinstance(grid_raw, dict):
        raise SpecError(f"grid = {shown_value(grid_raw)} is invalid: expected a mapping of "
                        "--set names to lists of values")
    samples = data.get("samples")
    optimize = None
    if "optimize" in data:
        given = [k for k in ("vary", "grid", "samples") if k in data]
        if given:
            raise SpecError(f"optimize: give either optimize or {given[0]}, not both (the "
                            "optimiser picks the runs)")
        optimize = parse_optimize(data["optimize"], phase, scenario, fixed)
    if optimize is not None:
        pass
    elif grid_raw and not vary_raw:
        if samples is not None:
            raise SpecError("samples: a grid study runs every combination of grid; leave "
                            "samples out (or give vary: the draws, crossed with the grid)")
    else:  # Monte Carlo draws, each run at every grid combination if there is a grid
        if not vary_raw:
            raise SpecError("vary: missing (or give grid): say what varies")
        if samples is None:
            raise SpecError("samples: missing (the number of Monte Carlo draws)")
        if not is_int(samples) or not 1 <= samples <= MAX_RUNS:
            raise SpecError(f"samples = {shown_value(samples)} is invalid: allowed range is "
                            f"an integer in [1, {MAX_RUNS}]")
    names = list(vary_raw) + list(grid_raw)
    if optimize is not None:
        names = [n for n, _, _ in optimize.bounds]
    for name in names:
        if not isinstance(name, str):
            raise SpecError(f"vary/grid key {shown_value(name)} is invalid: expected a --set name")
        if name in fixed:
            raise SpecError(f"{'vary' if name in vary_raw else 'grid'}.{name}: also given "
                            "in set; give it in one place")
    vary = tuple(parse_distribution(n, e) for n, e in vary_raw.items())
    grid = []
    for name, vals in grid_raw.items():
        if not isinstance(vals, list) or not vals or not all(
                isinstance(v, (str, bool, int, float)) for v in vals):
            raise SpecError(f"grid.{name} = {shown_value(vals)} is invalid: expected a non-empty "
                            "list of scalar values")
        grid.append((name, tuple(vals)))
    if grid and math.prod(len(v) for _, v in grid) * (samples if vary_raw else 1) > MAX_RUNS:
        raise SpecError(f"grid: more than {MAX_RUNS} runs"
                        + (" (samples x grid combinations)" if vary_raw else " (combinations)"))
    seed = data.get("seed", 0)
    if not is_int(seed) or seed < 0:
        raise SpecError(f"seed = {shown_value(seed)} is invalid: allowed range is an integer "
                        "in [0, inf)")
    allowed_metrics = PHASE_METRICS[phase]
    metrics = data.get("metrics")
    if metrics is None:
        from sgo_drake.scenarios import COMPARISON_METRICS

        metrics = [k for k, _ in COMPARISON_METRICS[phase] if k not in QP_METRICS]
    if optimize is not None and isinstance(metrics, list) and \
            optimize.objective not in metrics:
        metrics = [optimize.objective] + list(metrics)
    if not isinstance(metrics, list) or not metrics or not all(
            isinstance(m, str) for m in metrics):
        raise SpecError(f"metrics = {shown_value(metrics)} is invalid: expected a non-empty list "
                        "of metric names")
    for m in metrics:
        if m not in allowed_metrics:
            raise SpecError(f"metrics: {m!r} is not a metric of {phase} scenarios "
                            f"({scenario}): allowed values are {', '.join(allowed_metrics)}")
        if m in QP_METRICS and controller not in (None, "ofmpc") and \
                "controller" not in names:
            raise SpecError(f"metrics: {m!r} is measured for OF-MPC runs only (controller "
                            f"is {controller})")
    if len(set(metrics)) != len(metrics):
        raise SpecError("metrics: a metric is listed twice")
    clash = [m for m in metrics if m in names]
    if clash:
        raise SpecError(f"metrics: {clash[0]!r} is also a varied name")
    pareto = data.get("pareto", [])
    if not isinstance(pareto, list) or (pareto and (
            len(pareto) != 2 or any(m not in metrics for m in pareto)
            or pareto[0] == pareto[1])):
        raise SpecError(f"pareto = {shown_value(pareto)} is invalid: expected two different "
                        f"names of metrics (the spec's metrics: {', '.join(metrics)})")
    controller_model = one_of("controller_model", data.get("controller_model", "drawn"),
                               CONTROLLER_MODELS)
    limit = data.get("time_limit_s", DEFAULT_TIME_LIMIT_S)
    if not is_real(limit) or not limit > 0:
        raise SpecError(f"time_limit_s = {shown_value(limit)} is invalid: allowed range is a "
                        "finite number in (0, inf) s")
    return StudySpec(scenario=scenario, controller=controller, description=description,
                     set=dict(fixed), vary=vary, grid=tuple(grid),
                     samples=None if optimize or not vary else int(samples), seed=int(seed),
                     metrics=tuple(metrics), time_limit_s=float(limit), optimize=optimize,
                     controller_model=controller_model, pareto=tuple(pareto),
                     raw=dict(data))


def parse_spec_text(text: str, source: str = "spec") -> StudySpec:
    """Check ``text`` (size, aliases, tags, duplicate keys), ``yaml.safe_load`` it and
    build the spec (not yet validated against the scenario)."""
    import yaml

    from sgo_drake.params import YamlInputError, check_yaml_text

    try:
        check_yaml_text(text, source)
        data = yaml.safe_load(text)
    except YamlInputError as err:
        raise SpecError(str(err)) from None
    except yaml.YAMLError as err:
        raise SpecError(f"{source}: is not valid YAML: {' '.join(str(err).split())}") from None
    return spec_from_data(data, source)


def load_spec(path_or_text, *, validate: bool = True, text: bool = False) -> StudySpec:
    """Read, check and (``validate``) fully validate a spec file (or YAML ``text``)."""
    from sgo_drake.params import YamlInputError, read_yaml_text

    if text:
        content, source = path_or_text, "spec"
    else:
        source = str(path_or_text)
        try:
            content = read_yaml_text(path_or_text)
        except YamlInputError as err:
            raise SpecError(str(err)) from None
    spec = parse_spec_text(content, source)
    if validate:
        spec.validate()
    return spec


def iter_runs(spec: StudySpec):
    """(index, values) of every run."""
    if spec.optimize is not None:
        return
    for i in range(spec.n_runs):
        yield i, spec.values(i)


__all__ = ["SpecError", "StudySpec", "Distribution", "Optimize", "load_spec", "parse_spec_text",
           "spec_from_data", "PHASE_METRICS", "iter_runs"]
# the constants and checks the spec's entries moved out with (still importable from here)
__all__ += ["BOOLEAN_METRICS", "QP_METRICS", "value_text", "check_support",
            "parse_distribution", "parse_optimize", "DISTRIBUTIONS", "DISTRIBUTION_OPTIONS",
            "NORMAL_CHECK_SIGMAS", "MIN_BOUNDS_MASS", "MAX_REDRAWS", "OPTIMIZE_KEYS",
            "OPTIMIZE_METHODS", "OPTIMIZE_DIRECTIONS", "MAX_BUDGET"]

