"""The ``vary`` entries of a study spec: :class:`Distribution` and its checks.

:func:`parse_distribution` reads one entry, :func:`check_support` refuses one whose draws
fall outside the varied parameter's allowed range or type (:func:`field_of`). How a run's
draws are seeded is :meth:`sgo_drake.studies.spec.StudySpec.values`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from sgo_drake.studies.spec_checks import SpecError, is_int, is_real, shown_value

#: Distribution kinds of ``vary`` and the number of parameters each takes.
DISTRIBUTIONS = {"uniform": 2, "normal": 2, "lognormal": 2, "integers": 2, "choice": None}
#: Optional keys beside the kind in a ``vary`` entry.
DISTRIBUTION_OPTIONS = {"normal": ("bounds",), "lognormal": ("bounds",)}
#: An unbounded normal's support is taken as mean +- this many std for the range check.
NORMAL_CHECK_SIGMAS = 4.0
#: A truncated normal/lognormal whose bounds keep less than this probability is refused.
MIN_BOUNDS_MASS = 1e-3
MAX_REDRAWS = 10_000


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
        raise SpecError(f"{where} = {shown_value(entry)} is invalid: expected a mapping with one "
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
        raise SpecError(f"{where}: {kind} = {shown_value(params)} is invalid: expected a list")
    n = DISTRIBUTIONS[kind]
    if kind == "choice":
        if not all(isinstance(v, (str, bool, int, float)) for v in params):
            raise SpecError(f"{where}: choice values must be scalars (numbers, strings, "
                            f"booleans), got {shown_value(params)}")
        if any(isinstance(v, float) and not math.isfinite(v) for v in params):
            raise SpecError(f"{where}: choice values must be finite, got {shown_value(params)}")
        return Distribution(name, kind, tuple(params))
    if len(params) != n or not all(is_real(v) for v in params):
        shape = {"uniform": "[lo, hi]", "normal": "[mean, std]", "lognormal": "[mu, sigma]",
                 "integers": "[lo, hi)"}[kind]
        raise SpecError(f"{where}: {kind} = {shown_value(params)} is invalid: expected {shape}, "
                        "two finite numbers")
    a, b = params
    if kind == "uniform" and not a < b:
        raise SpecError(f"{where}: uniform [lo, hi] needs lo < hi, got {shown_value(params)}")
    if kind == "integers":
        if not (is_int(a) and is_int(b)):
            raise SpecError(f"{where}: integers [lo, hi) needs two integers, got "
                            f"{shown_value(params)}")
        if not a < b:
            raise SpecError(f"{where}: integers [lo, hi) needs lo < hi (hi is excluded), "
                            f"got {shown_value(params)}")
        return Distribution(name, kind, (int(a), int(b)))
    if kind in ("normal", "lognormal") and not b > 0:
        raise SpecError(f"{where}: {kind} needs a spread > 0 (std or sigma), got {b!r}")
    bounds = None
    if "bounds" in entry:
        bnd = entry["bounds"]
        if not (isinstance(bnd, list) and len(bnd) == 2 and all(is_real(v) for v in bnd)
                and bnd[0] < bnd[1]):
            raise SpecError(f"{where}: bounds = {shown_value(bnd)} is invalid: expected [lo, hi] "
                            "with finite lo < hi")
        bounds = (float(bnd[0]), float(bnd[1]))
    dist = Distribution(name, kind, (float(a), float(b)), bounds)
    if bounds is not None and dist.bounds_mass() < MIN_BOUNDS_MASS:
        raise SpecError(f"{where}: bounds {list(bounds)} keep almost none of the {kind} "
                        f"{list(dist.params)} (probability {dist.bounds_mass():.2g} < "
                        f"{MIN_BOUNDS_MASS:g})")
    return dist


def field_of(name: str, config):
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

    f, hint = field_of(dist.name, config)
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
