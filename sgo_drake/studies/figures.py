"""Figures of a study's results table: a metric against each varied parameter, a pass/fail
map over two parameters, and the time traces of the worst runs (re-run).

``rows`` are the results table's rows as :func:`sgo_drake.studies.runner.read_rows` gives
them (dicts of str: ``run``, each varied name, each metric, ``status``, ``message``,
``wall_time_s``). Every figure is an :class:`sgo_drake.plotting.SgoFigure` made without
pyplot; write it with :func:`sgo_drake.plotting.save_figure`.

Conventions:

- only ``ok`` rows carry values; a failed, diverged or timed-out run is drawn as a black
  ``x`` at the top of its panel (at its parameter values), legend
  ``"failed/diverged/timeout (n)"``, so failures are never silently dropped;
- a metric's bound is that of :data:`sgo_drake.studies.report.SPEC_BOUNDS` (the study's
  ``params.specs`` with its fixed ``set``): a run passes when its value is finite and
  ``<=`` the bound. A boolean metric passes when it has its good value
  (:data:`BOOLEAN_PASS`: ``meets_specs_after_Td`` true; ``stroke_exceeded`` and
  ``pam_left_valid_range`` false);
- when ``controller`` is varied, each controller has its own colour
  (:func:`sgo_drake.plotting.controller_style`) and the paper's name in legends.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np

from sgo_drake.plotting import (claim_band, controller_label, controller_style,
                                event_line, landing_events, landing_window, log_y, subplots)
from sgo_drake.studies.report import (BOOLEAN_METRICS, SPEC_BOUNDS, cell_number, spec_bound,
                                     unique_runs_in_order)

#: Legend label (prefix) of the markers of failed, diverged and timed-out runs.
FAILED_LABEL = "failed/diverged/timeout"
#: The good value of each boolean metric (a run passes when the metric has it).
BOOLEAN_PASS = {"meets_specs_after_Td": True, "stroke_exceeded": False,
                "pam_left_valid_range": False}
#: Axes-fraction height of the failed-run markers.
FAILED_Y = 0.96
PASS_COLOR, FAIL_COLOR, FAILED_COLOR = "tab:green", "tab:red", "0.45"

assert set(BOOLEAN_PASS) == set(BOOLEAN_METRICS)


# ----------------------------------------------------------------------------------------
# Arguments


def _check_metric(spec, metric, *, need_bound: bool = False) -> str:
    """``metric`` checked against the study, or the default: the first metric with a
    bound (a boolean metric counts when ``need_bound``), else the first."""
    has_bound = (lambda m: m in SPEC_BOUNDS or m in BOOLEAN_PASS) if need_bound else \
        (lambda m: m in SPEC_BOUNDS)
    if metric is None:
        bounded = [m for m in spec.metrics if has_bound(m)]
        if bounded:
            return bounded[0]
        if need_bound:
            raise ValueError(f"metric: none of this study's metrics ({', '.join(spec.metrics)})"
                             " has a bound (SPEC_BOUNDS) or is boolean: give one that has")
        return spec.metrics[0]
    if metric not in spec.metrics:
        raise ValueError(f"metric = {metric!r} is not a metric of this study: allowed values "
                         f"are {', '.join(spec.metrics)}")
    if need_bound and not has_bound(metric):
        raise ValueError(f"metric = {metric!r} has no pass/fail bound: allowed values are "
                         "metrics of SPEC_BOUNDS or boolean ones among "
                         f"{', '.join(m for m in spec.metrics if has_bound(m)) or '(none)'}")
    return metric


def _is_real(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and \
        not isinstance(v, (bool, np.bool_))


def numeric_parameters(spec) -> list:
    """The varied names whose values are numbers (not ``controller``, not a choice or grid
    of strings or booleans), in spec order."""
    if spec.optimize is not None:  # the optimiser's bounds are float fields
        return list(spec.varied)
    out = []
    for d in spec.vary:
        if d.kind != "choice" or all(_is_real(v) for v in d.params):
            out.append(d.name)
    for name, values in spec.grid:
        if name != "controller" and all(_is_real(v) for v in values):
            out.append(name)
    return out


def _check_parameter(spec, argument: str, name) -> str:
    numeric = numeric_parameters(spec)
    if name in numeric:
        return name
    if name not in spec.varied:
        raise ValueError(f"{argument} = {name!r} is not a varied parameter of this study: "
                         f"allowed values are {', '.join(numeric) or '(none)'}")
    raise ValueError(f"{argument} = {name!r} is not a numeric varied parameter: allowed "
                     f"values are {', '.join(numeric) or '(none)'}")


# ----------------------------------------------------------------------------------------
# Rows


def _split(rows: list):
    rows = unique_runs_in_order(rows)
    return ([r for r in rows if r["status"] == "ok"],
            [r for r in rows if r["status"] != "ok"])


def _column(rows: list, name: str) -> np.ndarray:
    return np.array([cell_number(r[name]) for r in rows], float)


def _controllers(spec, rows: list) -> list:
    """The controllers of the study, in grid order (None if controller is not varied)."""
    if "controller" not in spec.varied:
        return [None]
    grid = dict(spec.grid).get("controller")
    names = list(grid) if grid else []
    return names + [c for c in dict.fromkeys(r["controller"] for r in rows) if c not in names]


def _of(rows: list, controller) -> list:
    return rows if controller is None else [r for r in rows if r["controller"] == controller]


def _bound(spec, metric: str):
    """(bound, text) of ``metric``: the specs bound, a boolean's good value, or None."""
    if metric in SPEC_BOUNDS:
        return spec_bound(spec.resolve().params.specs, metric)
    if metric in BOOLEAN_PASS:
        return None, f"{metric} is {'true' if BOOLEAN_PASS[metric] else 'false'}"
    return None, None


def _passes(spec, metric: str, rows: list) -> np.ndarray:
    """Whether each (ok) row meets the metric's bound (a missing value does not)."""
    if metric in BOOLEAN_PASS:
        good = "true" if BOOLEAN_PASS[metric] else "false"
        return np.array([r[metric] == good for r in rows], bool)
    bound, _ = _bound(spec, metric)
    values = _column(rows, metric)
    return np.isfinite(values) & (values <= bound)


def _mark_failed(ax, failed: list, x: str) -> None:
    """The failed rows as x markers at the top of the panel, at their ``x`` values."""
    xs = _column(failed, x)
    xs = xs[np.isfinite(xs)]
    if xs.size:
        ax.plot(xs, np.full(xs.size, FAILED_Y), ls="none", marker="x", color="k", ms=6,
                transform=ax.get_xaxis_transform(), clip_on=False,
                label=f"{FAILED_LABEL} ({xs.size})")


def _short_name(name: str) -> str:
    return name.rsplit(".", 1)[-1]


def _panels(n: int, size=(4.2, 3.3), **kwargs):
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig, axes = subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows),
                         squeeze=False, **kwargs)
    axes = list(axes.ravel())
    for ax in axes[n:]:
        fig.delaxes(ax)
    return fig, axes[:n]


# ----------------------------------------------------------------------------------------
# Figures


def metric_vs_parameter_figure(spec, rows: list, metric: str | None = None,
                               parameters: list | None = None):
    """One scatter panel per numeric varied parameter (or each of ``parameters``): the ok
    runs' ``metric`` (default: the first metric with a spec bound, else the first) against
    the parameter, one colour per controller if ``controller`` is varied; the bound as a
    labelled dashed line; failed runs as x markers at the top."""
    metric = _check_metric(spec, metric)
    if parameters is None:
        parameters = numeric_parameters(spec)
        if not parameters:
            raise ValueError("parameters: this study varies no numeric parameter "
                             f"(varied: {', '.join(spec.varied)})")
    else:
        parameters = [_check_parameter(spec, "parameters", p) for p in parameters]
    ok, failed = _split(rows)
    bound, bound_text = _bound(spec, metric)
    fig, axes = _panels(len(parameters))
    values = np.asarray(_column(ok, metric), float)
    values = values[np.isfinite(values)]
    # a metric spanning decades (one runaway run among many near the bound) on a log axis
    log_axis = values.size > 1 and values.min() > 0 and values.max() > 100 * values.min()
    for ax, name in zip(axes, parameters):
        if log_axis:
            log_y(ax)
        for j, c in enumerate(_controllers(spec, ok)):
            sel = _of(ok, c)
            style = controller_style(c, j) if c is not None else {"color": "C0"}
            label = (controller_label(c) if c is not None else "ok runs") + f" ({len(sel)})"
            ax.plot(_column(sel, name), _column(sel, metric), ls="none", marker="o", ms=4,
                    alpha=0.8, color=style["color"], label=label)
        if bound is not None:
            claim_band(ax, bound, f"spec: {bound_text}", symmetric=False, shade=False,
                       text=False)
        _mark_failed(ax, failed, name)
        ax.set_xlabel(name)
        ax.set_ylabel(metric)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{spec.scenario}: {metric} ({len(ok)} ok runs, {len(failed)} not ok)",
                 fontsize=10)
    return fig


def _ranks(a: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``a``, ties given their mean rank."""
    _, inverse, counts = np.unique(a, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts)
    return (ends - (counts - 1) / 2.0)[inverse]


def spearman(a, b) -> float:
    """Spearman's rank correlation of ``a`` and ``b`` over the pairs where both are finite
    (nan with fewer than 3 pairs or a constant one)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    keep = np.isfinite(a) & np.isfinite(b)
    if keep.sum() < 3:
        return math.nan
    ra, rb = _ranks(a[keep]), _ranks(b[keep])
    if np.ptp(ra) == 0 or np.ptp(rb) == 0:
        return math.nan
    return float(np.corrcoef(ra, rb)[0, 1])


def _most_correlated(spec, ok: list, metric: str, exclude=()) -> list:
    """Numeric varied parameters by decreasing |Spearman| with ``metric`` (spec order on
    ties; nan last)."""
    values = _column(ok, metric)
    scored = []
    for name in numeric_parameters(spec):
        if name in exclude:
            continue
        rho = spearman(_column(ok, name), values)
        scored.append((-abs(rho) if math.isfinite(rho) else math.inf, name))
    return [name for _, name in sorted(scored, key=lambda s: s[0])]


def pass_fail_map_figure(spec, rows: list, x: str | None = None, y: str | None = None,
                         metric: str | None = None):
    """``y`` against ``x`` (default: the two numeric varied parameters whose values
    correlate most with ``metric``, by |Spearman| over the ok runs), green where a run
    meets the metric's bound, red where it does not, grey x for failed runs; one panel per
    controller if ``controller`` is varied. ``metric`` (default: the first with a bound,
    or boolean) must have a bound or be boolean."""
    metric = _check_metric(spec, metric, need_bound=True)
    ok, failed = _split(rows)
    if x is not None:
        x = _check_parameter(spec, "x", x)
    if y is not None:
        y = _check_parameter(spec, "y", y)
    if x is not None and x == y:
        raise ValueError(f"y = {y!r} is also x: give two different parameters")
    ranked = _most_correlated(spec, ok, metric, exclude=(x, y))
    if x is None:
        x, ranked = (ranked[0], ranked[1:]) if ranked else (None, ranked)
    if y is None:
        y = ranked[0] if ranked else None
    if x is None or y is None:
        raise ValueError(f"{'x' if x is None else 'y'}: a pass/fail map needs two numeric "
                         "varied parameters; this study has "
                         f"{', '.join(numeric_parameters(spec)) or 'none'}")
    _, bound_text = _bound(spec, metric)
    controllers = _controllers(spec, ok + failed)
    fig, axes = _panels(len(controllers), size=(4.4, 3.8), sharex=True, sharey=True)
    for ax, c in zip(axes, controllers):
        sel, bad = _of(ok, c), _of(failed, c)
        passes = _passes(spec, metric, sel)
        xs, ys = _column(sel, x), _column(sel, y)
        ax.plot(xs[passes], ys[passes], ls="none", marker="o", ms=5, color=PASS_COLOR,
                label=f"meets bound ({int(passes.sum())})")
        ax.plot(xs[~passes], ys[~passes], ls="none", marker="o", ms=5, color=FAIL_COLOR,
                label=f"violates bound ({int((~passes).sum())})")
        if bad:
            ax.plot(_column(bad, x), _column(bad, y), ls="none", marker="x", ms=7,
                    color=FAILED_COLOR, label=f"{FAILED_LABEL} ({len(bad)})")
        rate = f"{passes.mean():.0%}" if sel else "-"
        ax.set_title((f"{controller_label(c)}: " if c is not None else "")
                     + f"pass rate {rate} of {len(sel)} ok runs", fontsize=9)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.legend(fontsize=7, loc="best")
    passes = _passes(spec, metric, ok)
    rate = f"{passes.mean():.0%}" if ok else "-"
    title = (f"{spec.scenario}: {bound_text}: pass rate {rate} "
             f"({int(passes.sum())} of {len(ok)} ok runs)")
    width = max(40, int(11 * fig.get_figwidth()))  # characters that fit at 10 pt
    fig.suptitle(textwrap.fill(title, width), fontsize=10)
    return fig


def _run_values(spec, row: dict) -> dict:
    if spec.optimize is None:
        return spec.values(int(row["run"]))
    return {n: cell_number(row[n]) for n in spec.varied}  # the optimiser's runs: their row


def _value_short(v) -> str:
    return f"{v:.4g}" if _is_real(v) else str(v)


def worst_runs_figure(spec, rows: list, k: int = 3, metric: str | None = None):
    """Re-run the ``k`` ok runs with the largest ``metric`` (default: the first with a
    spec bound, else the first; ties by run index) and plot their ``F_p - F_s`` (landing,
    mission; ``force_error`` for descent) against time, zoomed on the landing (touchdown
    - 0.05 s to touchdown + T_d + 0.2 s). The controllers' model is the study's
    (``controller_model``, as :func:`sgo_drake.studies.runner.execute_run` builds it)."""
    from sgo_drake.analysis.landing_metrics import find_touchdown
    from sgo_drake.scenarios import run
    from sgo_drake.studies.runner import controllers_model, nominal_overrides

    metric = _check_metric(spec, metric)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k = {k!r} is invalid: allowed range is an integer in [1, inf)")
    ok, _ = _split(rows)
    scored = [(v, int(r["run"]), r) for r, v in zip(ok, _column(ok, metric))
              if math.isfinite(v)]
    if not scored:
        raise ValueError(f"metric = {metric!r}: no ok run has a value to rank")
    worst = sorted(scored, key=lambda s: (-s[0], s[1]))[:k]
    landing = spec.phase != "descent"
    fig, ax = subplots(1, 1, figsize=(8.0, 4.2))
    windows, events = [], []
    for j, (value, index, row) in enumerate(worst):
        values = _run_values(spec, row)
        config = spec.resolve(index) if spec.optimize is None else spec.resolve_with(values)
        nominal = controllers_model(spec.scenario, spec.controller,
                                    nominal_overrides(spec, values))
        result, _ = run(config, budget=spec.budget(), progress=False, nominal=nominal)
        signal = result["F_p"] - result["F_s"] if landing else result["force_error"]
        parts = [f"run {index}"]
        c = values.get("controller")
        if c is not None:
            parts.append(controller_label(c))
        parts += [f"{_short_name(n)}={_value_short(v)}" for n, v in values.items()
                  if n != "controller"]
        style = {"color": f"C{j % 10}", "lw": 1.2,
                 "ls": controller_style(c, j)["ls"] if c is not None else "-"}
        ax.plot(result.t, signal, label=", ".join(parts) + f" ({metric} = {value:.4g})",
                **style)
        t_td = find_touchdown(result) if landing else math.nan
        if math.isfinite(t_td):  # a mission run that never lands has no landing window
            T_d = config.params.landing.T_d
            windows.append(landing_window(t_td, T_d, float(result.t[-1])))
            events.append((t_td, T_d, style["color"]))
    if landing:
        specs = spec.resolve().params.specs
        claim_band(ax, specs.eps_F, f"spec: |F_p - F_s| <= {specs.eps_F:g} N (specs.eps_F)",
                   text=False)
        if len({(t, T) for t, T, _ in events}) == 1:
            landing_events(ax, events[0][0], events[0][1])
        else:  # each run's own touchdown
            for t_td, _, color in events:
                event_line(ax, t_td, f"touchdown t = {t_td:.4g} s", text=False, color=color)
        if windows:
            ax.set_xlim(min(w[0] for w in windows), max(w[1] for w in windows))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("F_p - F_s [N]" if landing else "force_error [N]")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{spec.scenario}: the {len(worst)} ok run(s) with the largest {metric}",
                 fontsize=10)
    return fig


def pareto_figure(spec, rows: list, front: dict):
    """Every ok run in the two ``pareto`` metrics, the front marked and joined."""
    a, b = front["metrics"]
    fig, ax = subplots(figsize=(6.5, 4.5))
    ok = [(cell_number(r[a]), cell_number(r[b])) for r in rows if r["status"] == "ok"]
    ok = np.array([p for p in ok if all(math.isfinite(v) for v in p)]).reshape(-1, 2)
    ax.scatter(ok[:, 0], ok[:, 1], s=8, color="0.6", label=f"ok runs ({len(ok)})")
    xy = np.array([[p[a], p[b]] for p in front["front"]], float).reshape(-1, 2)
    ax.plot(xy[:, 0], xy[:, 1], "o-", color="C3", ms=4, label=f"Pareto front ({len(xy)})")
    bound, _ = _bound(spec, a)
    if bound is not None:
        ax.axvline(bound, color="C2", ls="--", label=f"{a} = {bound:g} {SPEC_BOUNDS[a][1]}")
    ax.set_xscale("log")
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    ax.set_title(f"{spec.scenario}: {spec.description or 'study'}", fontsize=9)
    ax.legend(fontsize=8)
    return fig


__all__ = ["metric_vs_parameter_figure", "pareto_figure", "pass_fail_map_figure",
           "worst_runs_figure", "numeric_parameters", "spearman"]
