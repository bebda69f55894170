"""The ``optimize`` block of a study spec: :class:`Optimize` and its checks.

:func:`parse_optimize` reads the block; :meth:`Optimize.check` refuses, before any run,
bounds that are not float parameter fields or that a run cannot take.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from sgo_drake.studies.spec_checks import (BOOLEAN_METRICS, PHASE_METRICS, SpecError, is_int,
                                           is_real, one_of, shown_value)
from sgo_drake.studies.spec_vary import Distribution, check_support, field_of

if TYPE_CHECKING:
    from sgo_drake.studies.spec import StudySpec

#: Keys of an ``optimize`` block (``method`` optional: differential_evolution).
OPTIMIZE_KEYS = ("objective", "direction", "bounds", "budget", "method")
OPTIMIZE_METHODS = ("differential_evolution",)
OPTIMIZE_DIRECTIONS = ("minimize", "maximize")
MAX_BUDGET = 100_000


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
            f, hint = field_of(name, base)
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
        raise SpecError(f"optimize = {shown_value(entry)} is invalid: expected a mapping of "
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
        raise SpecError(f"optimize.objective = {shown_value(objective)} is invalid: not a numeric "
                        f"metric of {phase} scenarios ({scenario}): allowed values are "
                        + ", ".join(m for m in PHASE_METRICS[phase]
                                    if m not in BOOLEAN_METRICS))
    direction = one_of("optimize.direction", entry.get("direction", "minimize"),
                        OPTIMIZE_DIRECTIONS)
    method = one_of("optimize.method", entry.get("method", "differential_evolution"),
                     OPTIMIZE_METHODS)
    budget = entry["budget"]
    if not is_int(budget) or not 1 <= budget <= MAX_BUDGET:
        raise SpecError(f"optimize.budget = {shown_value(budget)} is invalid: allowed range is "
                        f"an integer in [1, {MAX_BUDGET}]")
    raw = entry["bounds"]
    if not isinstance(raw, dict) or not raw:
        raise SpecError(f"optimize.bounds = {shown_value(raw)} is invalid: expected a mapping of "
                        "--set names to [lo, hi], e.g. {descent.k: [2.0, 20.0]}")
    bounds = []
    for name, b in raw.items():
        where = f"optimize.bounds.{name}"
        if not isinstance(name, str):
            raise SpecError(f"optimize.bounds key {shown_value(name)} is invalid: expected a "
                            "--set name")
        if name in fixed:
            raise SpecError(f"{where}: also given in set; give it in one place")
        if not (isinstance(b, list) and len(b) == 2 and all(is_real(v) for v in b)):
            raise SpecError(f"{where} = {shown_value(b)} is invalid: expected [lo, hi], two "
                            "finite numbers")
        if not b[0] < b[1]:
            raise SpecError(f"{where}: [lo, hi] needs lo < hi, got {shown_value(b)}")
        bounds.append((name, float(b[0]), float(b[1])))
    return Optimize(objective, direction, tuple(bounds), int(budget), method)
