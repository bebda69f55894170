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
"""

from __future__ import annotations

import dataclasses

import json
import math
import numbers
import zlib
from dataclasses import dataclass, field

import numpy as np

#: Keys of a spec file.
SPEC_KEYS = ("scenario", "controller", "description", "set", "vary", "grid", "samples",
             "seed", "metrics", "time_limit_s", "optimize", "controller_model", "pareto")

#: What the controllers' model is: ``drawn`` (they know each run's rig: the drawn values)
#: or ``nominal`` (they keep the fixed set's parameters while the rig varies: robustness).
CONTROLLER_MODELS = ("drawn", "nominal")
#: Keys of an ``optimize`` block (``method`` optional: differential_evolution).
OPTIMIZE_KEYS = ("objective", "direction", "bounds", "budget", "method")
OPTIMIZE_METHODS = ("differential_evolution",)
OPTIMIZE_DIRECTIONS = ("minimize", "maximize")
MAX_BUDGET = 100_000
#: Distribution kinds of ``vary`` and the number of parameters each takes.
DISTRIBUTIONS = {"uniform": 2, "normal": 2, "lognormal": 2, "integers": 2, "choice": None}
#: Optional keys beside the kind in a ``vary`` entry.
DISTRIBUTION_OPTIONS = {"normal": ("bounds",), "lognormal": ("bounds",)}
DEFAULT_TIME_LIMIT_S = 120.0
MAX_RUNS = 1_000_000
#: An unbounded normal's support is taken as mean +- this many std for the range check.
NORMAL_CHECK_SIGMAS = 4.0
#: A truncated normal/lognormal whose bounds keep less than this probability is refused.
MIN_BOUNDS_MASS = 1e-3
MAX_REDRAWS = 10_000

#: Metrics each phase's ``run`` produces (``qp_failures*``: OF-MPC runs only).
PHASE_METRICS = {
    "descent": ("observer_error_max_after_To", "force_error_max", "force_error_max_after_Tp",
                "velocity_error_max_after_Tp", "omega_error_max_after_Tp",
                "settling_time_force", "settling_time_force_tolerance",
                "torque_saturated_s", "omega_error_sign_changes_after_Tp",
                "tau_total_variation", "qp_failures"),
    "landing": ("touchdown_time", "touchdown_speed", "max_compression",
                "landing_force_error_max", "force_error_at_touchdown_instant",
                "landing_force_error_max_after_Td", "landing_velocity_max_after_Td",
                "pressure_saturated_s", "torque_saturated_s", "peak_support_force",
                "pam_length_min", "pam_length_max", "pam_left_valid_range",
                "stroke_exceeded", "settling_time_force", "settling_time_velocity",
                "meets_specs_after_Td", "qp_failures", "qp_failures_landing"),
}
PHASE_METRICS["mission"] = PHASE_METRICS["landing"]
QP_METRICS = ("qp_failures", "qp_failures_landing")


class SpecError(ValueError):
    """A study spec that cannot run; the message names the entry."""


def _short(value, limit: int = 60) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _one_of(entry: str, value, allowed):
    """``value`` if it is one of ``allowed``, else SpecError naming the entry."""
    if value not in allowed:
        raise SpecError(f"{entry} = {_short(value)} is invalid: allowed values are "
                        f"{', '.join(allowed)}")
    return value


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) and \
        math.isfinite(float(v))


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def value_text(value) -> str:
    """``value`` as the VALUE of a ``--set KEY=VALUE`` (JSON is one line of YAML)."""
    if isinstance(value, (np.generic,)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
    return json.dumps(value)


@dataclass(frozen=True)
class Distribution:
    """One ``vary`` entry: ``kind`` with ``params`` (and ``bounds`` for normal, lognormal).

    - ``uniform: [lo, hi]``: floats in [lo, hi), lo < hi;
    - ``normal: [mean, std]``, std > 0, optional ``bounds: [lo, hi]``: truncated by
      redrawing (from the run's own stream) until the draw is inside [lo, hi];
    - ``lognormal: [mu, sigma]`` (of log x), sigma > 0, optional ``bounds`` (redraw);
    - ``integers: [lo, hi]``: integers lo <= n < hi (half-open, as numpy), lo < hi;
    - ``choice: [v1, v2, ...]``: one of the values, equally likely.
    """

    name: str
    kind: str
    params: tuple
    bounds: tuple | None = None

    def support(self) -> tuple:
        """(lo, hi) of the values drawn (closed), or None for ``choice``."""
        a, b = (self.params + (None, None))[:2]
        if self.kind == "uniform":
            return float(a), float(b)
        if self.kind == "integers":
            return int(a), int(b) - 1
        if self.bounds is not None:
            return self.bounds
        if self.kind == "normal":
            return a - NORMAL_CHECK_SIGMAS * b, a + NORMAL_CHECK_SIGMAS * b
        if self.kind == "lognormal":
            return 0.0, math.inf
        return None

    def draw(self, rng):
        if self.kind == "uniform":
            return float(rng.uniform(*self.params))
        if self.kind == "integers":
            return int(rng.integers(self.params[0], self.params[1]))
        if self.kind == "choice":
            value = self.params[int(rng.integers(len(self.params)))]
            return value
        for _ in range(MAX_REDRAWS):
            x = float(rng.normal(*self.params) if self.kind == "normal"
                      else rng.lognormal(*self.params))
            if self.bounds is None or self.bounds[0] <= x <= self.bounds[1]:
                return x
        raise SpecError(f"vary.{self.name}: no draw inside bounds {list(self.bounds)} in "
                        f"{MAX_REDRAWS} tries")

    def bounds_mass(self) -> float:
        """Probability that one draw falls inside ``bounds``."""
        from scipy import stats

        lo, hi = self.bounds
        mu, s = self.params
        if self.kind == "normal":
            return float(stats.norm.cdf(hi, mu, s) - stats.norm.cdf(lo, mu, s))
        f = stats.lognorm(s, scale=math.exp(mu))
        return float(f.cdf(hi) - f.cdf(max(lo, 0.0)))


def parse_distribution(name: str, entry) -> Distribution:
    where = f"vary.{name}"
    if not isinstance(entry, dict) or not entry:
        raise SpecError(f"{where} = {_short(entry)} is invalid: expected a mapping with one "
                        f"of {', '.join(DISTRIBUTIONS)}, e.g. {{uniform: [35.0, 55.0]}}")
    kinds = [k for k in entry if k in DISTRIBUTIONS]
    if len(kinds) != 1:
        raise SpecError(f"{where} is invalid: give exactly one distribution, one of "
                        f"{', '.join(DISTRIBUTIONS)} (got {', '.join(map(str, entry)) or 'none'})")
    kind = kinds[0]
    extra = [k for k in entry if k != kind and k not in DISTRIBUTION_OPTIONS.get(kind, ())]
    if extra:
        allowed = DISTRIBUTION_OPTIONS.get(kind, ())
        raise SpecError(f"{where}: unknown key {extra[0]!r} for a {kind} distribution"
                        + (f" (allowed: {', '.join(allowed)})" if allowed else ""))
    params = entry[kind]
    if not isinstance(params, list) or not params:
        raise SpecError(f"{where}: {kind} = {_short(params)} is invalid: expected a list")
    n = DISTRIBUTIONS[kind]
    if kind == "choice":
        if not all(isinstance(v, (str, bool, int, float)) for v in params):
            raise SpecError(f"{where}: choice values must be scalars (numbers, strings, "
                            f"booleans), got {_short(params)}")
        if any(isinstance(v, float) and not math.isfinite(v) for v in params):
            raise SpecError(f"{where}: choice values must be finite, got {_short(params)}")
        return Distribution(name, kind, tuple(params))
    if len(params) != n or not all(_is_real(v) for v in params):
        shape = {"uniform": "[lo, hi]", "normal": "[mean, std]", "lognormal": "[mu, sigma]",
                 "integers": "[lo, hi)"}[kind]
        raise SpecError(f"{where}: {kind} = {_short(params)} is invalid: expected {shape}, "
                        "two finite numbers")
    a, b = params
    if kind == "uniform" and not a < b:
        raise SpecError(f"{where}: uniform [lo, hi] needs lo < hi, got {_short(params)}")
    if kind == "integers":
        if not (_is_int(a) and _is_int(b)):
            raise SpecError(f"{where}: integers [lo, hi) needs two integers, got "
                            f"{_short(params)}")
        if not a < b:
            raise SpecError(f"{where}: integers [lo, hi) needs lo < hi (hi is excluded), "
                            f"got {_short(params)}")
        return Distribution(name, kind, (int(a), int(b)))
    if kind in ("normal", "lognormal") and not b > 0:
        raise SpecError(f"{where}: {kind} needs a spread > 0 (std or sigma), got {b!r}")
    bounds = None
    if "bounds" in entry:
        bnd = entry["bounds"]
        if not (isinstance(bnd, list) and len(bnd) == 2 and all(_is_real(v) for v in bnd)
                and bnd[0] < bnd[1]):
            raise SpecError(f"{where}: bounds = {_short(bnd)} is invalid: expected [lo, hi] "
                            "with finite lo < hi")
        bounds = (float(bnd[0]), float(bnd[1]))
    dist = Distribution(name, kind, (float(a), float(b)), bounds)
    if bounds is not None and dist.bounds_mass() < MIN_BOUNDS_MASS:
        raise SpecError(f"{where}: bounds {list(bounds)} keep almost none of the {kind} "
                        f"{list(dist.params)} (probability {dist.bounds_mass():.2g} < "
                        f"{MIN_BOUNDS_MASS:g})")
    return dist


def _field_of(name: str, config):
    """(dataclasses.Field, its Python type) of the --set name ``name``, or (None, None)
    where the name is not a parameter field with metadata (e.g. simulator_config.*)."""
    import typing

    from sgo_drake.scenarios import full_key

    obj, f, hint = config, None, None
    for part in full_key(name).split("."):
        if not dataclasses.is_dataclass(obj):
            return None, None
        fields = {x.name: x for x in dataclasses.fields(obj)}
        if part not in fields:
            return None, None
        f = fields[part]
        hint = typing.get_type_hints(type(obj)).get(part)
        obj = getattr(obj, part)
    return (f, hint) if f is not None and f.metadata else (None, None)


def check_support(dist: Distribution, config) -> None:
    """Refuse a distribution whose values fall outside the field's allowed range or type."""
    from sgo_drake.params import range_text

    f, hint = _field_of(dist.name, config)
    if f is None:
        return
    meta = f.metadata
    where = f"vary.{dist.name}"
    if hint is int and dist.kind in ("uniform", "normal", "lognormal"):
        raise SpecError(f"{where}: {dist.name} is an integer parameter; a {dist.kind} "
                        "distribution draws fractions: use integers [lo, hi) or choice")
    if hint in (bool, str) and dist.kind != "choice":
        raise SpecError(f"{where}: {dist.name} is a {hint.__name__} parameter: use choice")
    if meta.get("choices") is not None and dist.kind == "choice":
        bad = [v for v in dist.params if v not in meta["choices"]]
        if bad:
            raise SpecError(f"{where}: choice value {bad[0]!r} is outside the allowed "
                            f"values of {dist.name}: {range_text(meta)}")
        return
    support = dist.support()
    if support is None or (meta["lo"] is None and meta["hi"] is None):
        return
    lo, hi = support
    mlo, mhi = meta["lo"], meta["hi"]
    bad = (mlo is not None and (lo < mlo or (meta["lo_open"] and lo == mlo))) or \
          (mhi is not None and (hi > mhi or (meta["hi_open"] and hi == mhi)))
    if bad:
        what = {"normal": (f"[mean - {NORMAL_CHECK_SIGMAS:g} std, mean + "
                           f"{NORMAL_CHECK_SIGMAS:g} std] = " if dist.bounds is None
                           else "bounds ")}.get(dist.kind, "")
        hint_text = " (add bounds: [lo, hi] inside the range)" if \
            dist.kind in ("normal", "lognormal") else ""
        raise SpecError(f"{where}: the {dist.kind} draws span {what}[{lo:g}, {hi:g}], "
                        f"outside the allowed range of {dist.name}, {range_text(meta)}"
                        f"{hint_text}")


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


@dataclass(frozen=True)
class Optimize:
    """An ``optimize`` block: minimise (or maximise) the metric ``objective`` over the float
    fields of ``bounds`` (name, lo, hi) with at most ``budget`` runs."""

    objective: str
    direction: str = "minimize"
    bounds: tuple = ()
    budget: int = 1
    method: str = "differential_evolution"

    def check(self, spec: StudySpec, base) -> None:
        from sgo_drake.scenarios import check_budget

        for name, lo, hi in self.bounds:
            where = f"optimize.bounds.{name}"
            f, hint = _field_of(name, base)
            if f is None:
                try:
                    spec.resolve_with({name: float(lo)})
                except ValueError as err:
                    raise SpecError(f"{where}: {err}") from None
                raise SpecError(f"{where}: not a float parameter field (optimize varies "
                                "float fields only)")
            if hint is not float:
                raise SpecError(f"{where}: {name} is a{'n' if hint is int else ''} "
                                f"{getattr(hint, '__name__', hint)} parameter; optimize "
                                "varies float fields only")
            try:
                check_support(Distribution(name, "uniform", (lo, hi)), base)
            except SpecError as err:
                raise SpecError(str(err).replace(f"vary.{name}: the uniform draws span",
                                                 f"{where}: [lo, hi] =")) from None
            for v in (lo, 0.5 * (lo + hi), hi):
                try:
                    spec.resolve_with({name: v})
                except ValueError as err:
                    raise SpecError(f"{where}: value {v!r}: {err}") from None
        try:
            spec.resolve_with({n: lo for n, lo, _ in self.bounds})
            config = spec.resolve_with({n: hi for n, _, hi in self.bounds})
            check_budget(config, budget=spec.budget())
        except ValueError as err:
            raise SpecError(f"optimize.bounds: {err}") from None


def parse_optimize(entry, phase: str, scenario: str, fixed: dict) -> Optimize:
    if not isinstance(entry, dict):
        raise SpecError(f"optimize = {_short(entry)} is invalid: expected a mapping of "
                        f"{', '.join(OPTIMIZE_KEYS)}")
    unknown = [k for k in entry if k not in OPTIMIZE_KEYS]
    if unknown:
        raise SpecError(f"optimize.{unknown[0]}: unknown key (allowed keys are "
                        f"{', '.join(OPTIMIZE_KEYS)})")
    for key in ("objective", "bounds", "budget"):
        if key not in entry:
            raise SpecError(f"optimize.{key}: missing")
    objective = entry["objective"]
    if objective not in PHASE_METRICS[phase] or objective in BOOLEAN_METRICS:
        raise SpecError(f"optimize.objective = {_short(objective)} is invalid: not a numeric "
                        f"metric of {phase} scenarios ({scenario}): allowed values are "
                        + ", ".join(m for m in PHASE_METRICS[phase]
                                    if m not in BOOLEAN_METRICS))
    direction = _one_of("optimize.direction", entry.get("direction", "minimize"),
                        OPTIMIZE_DIRECTIONS)
    method = _one_of("optimize.method", entry.get("method", "differential_evolution"),
                     OPTIMIZE_METHODS)
    budget = entry["budget"]
    if not _is_int(budget) or not 1 <= budget <= MAX_BUDGET:
        raise SpecError(f"optimize.budget = {_short(budget)} is invalid: allowed range is "
                        f"an integer in [1, {MAX_BUDGET}]")
    raw = entry["bounds"]
    if not isinstance(raw, dict) or not raw:
        raise SpecError(f"optimize.bounds = {_short(raw)} is invalid: expected a mapping of "
                        "--set names to [lo, hi], e.g. {descent.k: [2.0, 20.0]}")
    bounds = []
    for name, b in raw.items():
        where = f"optimize.bounds.{name}"
        if not isinstance(name, str):
            raise SpecError(f"optimize.bounds key {_short(name)} is invalid: expected a "
                            "--set name")
        if name in fixed:
            raise SpecError(f"{where}: also given in set; give it in one place")
        if not (isinstance(b, list) and len(b) == 2 and all(_is_real(v) for v in b)):
            raise SpecError(f"{where} = {_short(b)} is invalid: expected [lo, hi], two "
                            "finite numbers")
        if not b[0] < b[1]:
            raise SpecError(f"{where}: [lo, hi] needs lo < hi, got {_short(b)}")
        bounds.append((name, float(b[0]), float(b[1])))
    return Optimize(objective, direction, tuple(bounds), int(budget), method)


#: Metrics that are true/false (not an optimisation objective).
BOOLEAN_METRICS = ("meets_specs_after_Td", "stroke_exceeded", "pam_left_valid_range")


def _values_text(values: dict) -> str:
    return ", ".join(f"{k}={value_text(v)}" for k, v in values.items())


def spec_from_data(data, source: str = "spec") -> StudySpec:
    """A :class:`StudySpec` from the loaded YAML ``data`` (not yet :meth:`validated
    <StudySpec.validate>`); SpecError naming the entry."""
    from sgo_drake.scenarios import SCENARIOS, controllers_for

    if not isinstance(data, dict):
        raise SpecError(f"{source}: expected a mapping of {', '.join(SPEC_KEYS)}, got "
                        f"{_short(data)}")
    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise SpecError(f"{unknown[0]}: unknown key (allowed keys are {', '.join(SPEC_KEYS)})")
    scenario = data.get("scenario")
    if scenario not in SCENARIOS:
        raise SpecError(f"scenario = {_short(scenario)} is invalid: allowed values are "
                        f"{', '.join(SCENARIOS)}" if "scenario" in data else
                        "scenario: missing (the scenario to run, e.g. descent-moon)")
    phase = SCENARIOS[scenario].phase
    controller = data.get("controller")
    if controller is not None and controller not in controllers_for(phase):
        raise SpecError(f"controller = {_short(controller)} is invalid for {scenario}: "
                        f"allowed values are {', '.join(controllers_for(phase))}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SpecError("description: expected a string")
    fixed = data.get("set") or {}
    if not isinstance(fixed, dict) or not all(isinstance(k, str) for k in fixed):
        raise SpecError(f"set = {_short(fixed)} is invalid: expected a mapping of --set "
                        "names to values, e.g. {landing.T_d: 0.6}")
    vary_raw = data.get("vary") or {}
    grid_raw = data.get("grid") or {}
    if not isinstance(vary_raw, dict):
        raise SpecError(f"vary = {_short(vary_raw)} is invalid: expected a mapping of "
                        "--set names to distributions")
    if not isinstance(grid_raw, dict):
        raise SpecError(f"grid = {_short(grid_raw)} is invalid: expected a mapping of "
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
        if not _is_int(samples) or not 1 <= samples <= MAX_RUNS:
            raise SpecError(f"samples = {_short(samples)} is invalid: allowed range is "
                            f"an integer in [1, {MAX_RUNS}]")
    names = list(vary_raw) + list(grid_raw)
    if optimize is not None:
        names = [n for n, _, _ in optimize.bounds]
    for name in names:
        if not isinstance(name, str):
            raise SpecError(f"vary/grid key {_short(name)} is invalid: expected a --set name")
        if name in fixed:
            raise SpecError(f"{'vary' if name in vary_raw else 'grid'}.{name}: also given "
                            "in set; give it in one place")
    vary = tuple(parse_distribution(n, e) for n, e in vary_raw.items())
    grid = []
    for name, vals in grid_raw.items():
        if not isinstance(vals, list) or not vals or not all(
                isinstance(v, (str, bool, int, float)) for v in vals):
            raise SpecError(f"grid.{name} = {_short(vals)} is invalid: expected a non-empty "
                            "list of scalar values")
        grid.append((name, tuple(vals)))
    if grid and math.prod(len(v) for _, v in grid) * (samples if vary_raw else 1) > MAX_RUNS:
        raise SpecError(f"grid: more than {MAX_RUNS} runs"
                        + (" (samples x grid combinations)" if vary_raw else " (combinations)"))
    seed = data.get("seed", 0)
    if not _is_int(seed) or seed < 0:
        raise SpecError(f"seed = {_short(seed)} is invalid: allowed range is an integer "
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
        raise SpecError(f"metrics = {_short(metrics)} is invalid: expected a non-empty list "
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
        raise SpecError(f"pareto = {_short(pareto)} is invalid: expected two different "
                        f"names of metrics (the spec's metrics: {', '.join(metrics)})")
    controller_model = _one_of("controller_model", data.get("controller_model", "drawn"),
                               CONTROLLER_MODELS)
    limit = data.get("time_limit_s", DEFAULT_TIME_LIMIT_S)
    if not _is_real(limit) or not limit > 0:
        raise SpecError(f"time_limit_s = {_short(limit)} is invalid: allowed range is a "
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

