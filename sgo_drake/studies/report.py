"""A study's final files: the sorted table, summary.json/.md, histograms.png, parquet.

Statistics are over the ``ok`` rows with a finite value: count, mean, std (ddof 1),
min, p5, p50, p95, max. A boolean metric also gets its pass rate (fraction true). A
metric with a bound of the paper's objectives (``SgoParams().specs``, the study's fixed
``set`` applied) gets the rate of ok runs within it (a missing/nan value counts as not
within): :data:`SPEC_BOUNDS`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: metric -> (field of params.specs, how the bound reads). Only metrics of this table
#: are checked against a spec; the descent claims of the paper are not parameters.
SPEC_BOUNDS = {
    "landing_force_error_max": ("eps_F", "N"),  # the paper's 30 N claim after touchdown
    "landing_force_error_max_after_Td": ("eps_F", "N"),
    "landing_velocity_max_after_Td": ("eps_v", "m/s"),
    "max_compression": ("stroke", "m"),
}
#: Boolean metrics (pass rate = fraction true).
BOOLEAN_METRICS = ("meets_specs_after_Td", "stroke_exceeded", "pam_left_valid_range")


def spec_bound(specs, metric: str) -> tuple:
    """(bound, how it reads) of ``metric`` against ``specs`` (a ``params.specs``) if the
    metric is in :data:`SPEC_BOUNDS`, else (None, None)."""
    if metric not in SPEC_BOUNDS:
        return None, None
    name, unit = SPEC_BOUNDS[metric]
    bound = float(getattr(specs, name))
    return bound, f"{metric} <= {bound:g} {unit} (specs.{name})"


def cell_number(text: str) -> float:
    if text in ("", None):
        return math.nan
    if text in ("true", "false"):
        return 1.0 if text == "true" else 0.0
    try:
        return float(text)
    except ValueError:
        return math.nan


def unique_runs_in_order(rows: list) -> list:
    seen, out = set(), []
    for r in sorted(rows, key=lambda r: int(r["run"])):
        if r["run"] not in seen:
            seen.add(r["run"])
            out.append(r)
    return out


def summarize(spec, rows: list) -> dict:
    rows = unique_runs_in_order(rows)
    counts = {s: sum(r["status"] == s for r in rows) for s in
              ("ok", "failed", "diverged", "timeout")}
    specs = spec.resolve().params.specs
    ok = [r for r in rows if r["status"] == "ok"]
    metrics = _metric_statistics(spec, ok, specs)
    out = {"scenario": spec.scenario, "controller": spec.controller, "runs": len(rows),
           "planned_runs": spec.n_runs, "status": counts, "metrics": metrics,
           "varied": spec.varied, "seed": spec.seed}
    if "controller" in spec.varied:  # a comparison: the statistics of each controller
        names = list(dict.fromkeys(r["controller"] for r in rows))
        out["by_controller"] = {
            c: {"runs": sum(r["controller"] == c for r in rows),
                "ok": sum(r["controller"] == c for r in ok),
                "metrics": _metric_statistics(spec, [r for r in ok if r["controller"] == c],
                                              specs)}
            for c in names}
    return out


def _metric_statistics(spec, ok: list, specs) -> dict:
    from sgo_drake.output import json_value

    metrics = {}
    for m in spec.metrics:
        values = np.array([cell_number(r[m]) for r in ok], float)
        finite = values[np.isfinite(values)]
        entry = {"count": int(finite.size)}
        if finite.size:
            p5, p50, p95 = np.percentile(finite, [5, 50, 95])
            entry.update(mean=float(finite.mean()),
                         std=float(finite.std(ddof=1)) if finite.size > 1 else math.nan,
                         min=float(finite.min()), p5=float(p5), p50=float(p50),
                         p95=float(p95), max=float(finite.max()))
        else:
            entry.update({k: math.nan for k in ("mean", "std", "min", "p5", "p50", "p95",
                                                "max")})
        if m in BOOLEAN_METRICS:
            entry["pass_rate"] = float(finite.mean()) if finite.size else math.nan
        bound, text = spec_bound(specs, m)
        if bound is not None:
            within = np.isfinite(values) & (values <= bound)
            entry["spec"] = text
            entry["spec_pass_rate"] = float(within.mean()) if values.size else math.nan
        metrics[m] = {k: json_value(v) for k, v in entry.items()}
    return metrics


def pareto_front(spec, rows: list) -> dict:
    """The ok runs no other ok run beats in both ``spec.pareto`` metrics (both minimised),
    sorted by the first; each with its run, varied values and the two metrics."""
    from sgo_drake.output import json_value

    a, b = spec.pareto
    points = []
    for r in rows:
        if r["status"] != "ok":
            continue
        x, y = cell_number(r[a]), cell_number(r[b])
        if math.isfinite(x) and math.isfinite(y):
            points.append((x, y, r))
    front = [p for p in points
             if not any(q[0] <= p[0] and q[1] <= p[1] and (q[0] < p[0] or q[1] < p[1])
                        for q in points)]
    front.sort(key=lambda p: (p[0], p[1], int(p[2]["run"])))
    return {"metrics": [a, b], "points": len(points),
            "front": [{"run": int(r["run"]), a: json_value(x), b: json_value(y),
                       "values": {n: json_value(cell_number(r[n])) for n in spec.varied}}
                      for x, y, r in front]}


def summary_markdown(summary: dict) -> str:
    def fmt(v):
        if v is None:
            return "-"
        if isinstance(v, str):
            return v
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    s = summary["status"]
    controllers = ", ".join(summary["by_controller"]) if summary.get("by_controller") \
        else (summary["controller"] or "default")
    lines = [f"# Study: {summary['scenario']} (controller: {controllers})", "",
             f"{summary['runs']} of {summary['planned_runs']} runs: {s['ok']} ok, "
             f"{s['failed']} failed, {s['diverged']} diverged, {s['timeout']} timeout. "
             f"Varied: {', '.join(summary['varied'])}; seed {summary['seed']}.", "",
             "Statistics over the ok runs with a value.", "",
             "| metric | count | mean | std | min | p5 | p50 | p95 | max | pass rate |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for m, e in summary["metrics"].items():
        rate = e.get("pass_rate", e.get("spec_pass_rate"))
        lines.append(f"| {m} | " + " | ".join(fmt(e[k]) for k in (
            "count", "mean", "std", "min", "p5", "p50", "p95", "max")) + f" | {fmt(rate)} |")
        if "spec" in e:
            notes.append(f"- {m}: pass rate = fraction of ok runs with {e['spec']}.")
        elif "pass_rate" in e:
            notes.append(f"- {m}: pass rate = fraction of ok runs where it is true.")
    if notes:
        lines += [""] + notes
    by = summary.get("by_controller")
    if by:
        lines += ["", "Per controller (the same draws for each: run = draw x controllers + "
                  "k), mean / p95 / max and pass rate over its ok runs.", "",
                  "| metric | " + " | ".join(by) + " |", "|---|" + "---|" * len(by)]
        for m in summary["metrics"]:
            cells = []
            for c in by:
                e = by[c]["metrics"][m]
                rate = e.get("pass_rate", e.get("spec_pass_rate"))
                cell = f"{fmt(e['mean'])} / {fmt(e['p95'])} / {fmt(e['max'])}"
                cells.append(cell + (f", pass {fmt(rate)}" if rate is not None else ""))
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("| ok runs | " + " | ".join(f"{by[c]['ok']} of {by[c]['runs']}"
                                                 for c in by) + " |")
    p = summary.get("pareto")
    if p is not None:
        a, b = p["metrics"]
        lines += ["", f"Pareto front of {a} against {b} (both minimised): {len(p['front'])} "
                  f"of {p['points']} ok runs.", "",
                  f"| run | {a} | {b} | " + " | ".join(summary["varied"]) + " |",
                  "|---|---|---|" + "---|" * len(summary["varied"])]
        for q in p["front"]:
            lines.append(f"| {q['run']} | {fmt(q[a])} | {fmt(q[b])} | " + " | ".join(
                fmt(q["values"][n]) for n in summary["varied"]) + " |")
    o = summary.get("optimize")
    if o is not None:
        lines += ["", f"Optimize ({o['method']}): {o['direction']} {o['objective']}, "
                  f"{o['evaluations']} evaluations of a budget of {o['budget']}."]
        if o["best_run"] is None:
            lines.append("No run succeeded: no best run.")
        else:
            vals = ", ".join(f"{k} = {fmt(v)}" for k, v in o["best_values"].items())
            lines.append(f"Best: run {o['best_run']}, {vals}: {o['objective']} = "
                         f"{fmt(o['best_objective'])}.")
    return "\n".join(lines) + "\n"


def optimize_summary(spec, rows: list, info: dict) -> dict:
    """The best run of an optimize study (its values and objective), the evaluations."""
    from sgo_drake.studies.runner import objective_value

    opt = spec.optimize
    best = None
    for r in rows:  # sorted by run: the first of equal objectives wins
        f = objective_value(spec, r)
        if f < PENALTY_FOR_BEST and (best is None or f < best[0]):
            best = (f, r)
    out = {"objective": opt.objective, "direction": opt.direction, "method": opt.method,
           "budget": opt.budget, "evaluations": len(rows),
           "optimizer_message": info.get("message"), "best_run": None}
    if best is not None:
        r = best[1]
        out["best_run"] = int(r["run"])
        out["best_values"] = {n: cell_number(r[n]) for n in spec.varied}
        out["best_objective"] = cell_number(r[opt.objective])
    return out


#: Objectives at or above this are failed runs (runner.PENALTY), never the best.
PENALTY_FOR_BEST = 1.0e12


def histograms(spec, rows: list):
    """A figure with one histogram per metric (ok runs), on a bare matplotlib Figure."""
    from matplotlib.figure import Figure

    rows = [r for r in rows if r["status"] == "ok"]
    n = len(spec.metrics)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(4.2 * ncols, 3.2 * nrows), layout="constrained")
    specs = spec.resolve().params.specs
    for k, m in enumerate(spec.metrics):
        ax = fig.add_subplot(nrows, ncols, k + 1)
        values = np.array([cell_number(r[m]) for r in rows], float)
        values = values[np.isfinite(values)]
        if values.size:
            ax.hist(values, bins=min(30, max(5, int(math.sqrt(values.size)) + 1)),
                    color="tab:blue", alpha=0.8)
        else:
            ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes)
        if m in SPEC_BOUNDS:
            bound = float(getattr(specs, SPEC_BOUNDS[m][0]))
            ax.axvline(bound, color="tab:red", ls="--", lw=1.0, label=f"spec {bound:g}")
            ax.legend(fontsize=7)
        ax.set_title(m, fontsize=9)
        ax.set_ylabel("runs")
    fig.suptitle(f"{spec.scenario}: {len(rows)} ok runs", fontsize=10)
    return fig


def write_final(out: Path, spec, cols: list, rows: list, *, wall_time_s: float,
                new_runs: int, workers, scheduler, optimizer: dict | None = None) -> dict:
    """Write the final files atomically; return the summary."""
    import io

    from sgo_drake.output import atomic_write_bytes, atomic_write_text, dumps_json
    from sgo_drake.studies.runner import header_line, row_line

    rows = unique_runs_in_order(rows)
    atomic_write_text(out / "results.csv", header_line(cols) + "".join(
        row_line(cols, r) for r in rows), force=True)
    summary = summarize(spec, rows)
    summary["wall_clock"] = {"wall_time_s": wall_time_s, "runs_this_session": new_runs,
                             "workers": workers, "scheduler": scheduler}
    if optimizer is not None:
        summary["optimize"] = optimize_summary(spec, rows, optimizer)
    if spec.pareto:
        summary["pareto"] = pareto_front(spec, rows)
    from sgo_drake.studies import figures

    def write_png(name, fig):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)
        atomic_write_bytes(out / name, buf.getvalue(), force=True)

    write_png("histograms.png", histograms(spec, rows))
    drawings = {"metric_vs_parameter.png": lambda: figures.metric_vs_parameter_figure(spec,
                                                                                   rows),
                "pass_fail_map.png": lambda: figures.pass_fail_map_figure(spec, rows),
                "worst_runs.png": lambda: figures.worst_runs_figure(spec, rows)}
    if spec.pareto:
        drawings["pareto.png"] = lambda: figures.pareto_figure(spec, rows, summary["pareto"])
    notes = {}
    for name, draw in drawings.items():
        try:
            fig = draw()
        except ValueError as err:  # e.g. one numeric parameter: no two-parameter map
            notes[name] = f"not drawn: {err}"
            continue
        write_png(name, fig)
    if notes:  # the summary says which figure is missing and why
        summary["figures_not_drawn"] = notes
    atomic_write_text(out / "summary.json", dumps_json(summary) + "\n", force=True)
    atomic_write_text(out / "summary.md", summary_markdown(summary), force=True)
    try:
        import pandas  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError:
        return summary
    buf = io.BytesIO()
    frame_from_rows(spec.varied, spec.metrics, cols, rows).to_parquet(buf, index=False)
    atomic_write_bytes(out / "results.parquet", buf.getvalue(), force=True)
    return summary


def _pandas():
    try:
        import pandas
    except ImportError:
        raise ImportError("load_results needs pandas: pip install 'sgo-drake[studies]' "
                          "(the studies extra: pandas, pyarrow)") from None
    return pandas


def frame_from_rows(varied, metrics, cols, rows):
    pd = _pandas()
    frame = pd.DataFrame([[r[c] for c in cols] for r in rows], columns=cols)
    frame["run"] = frame["run"].astype(int)
    for c in list(metrics) + list(varied) + ["wall_time_s"]:
        col = frame[c]
        if col.isin(["true", "false", ""]).all() and col.isin(["true", "false"]).any():
            frame[c] = col.map({"true": True, "false": False, "": None}).astype("boolean")
            continue
        numeric = pd.to_numeric(col.replace("", "nan"), errors="coerce")
        if numeric.notna().sum() == (col != "").sum():
            frame[c] = numeric
    frame["message"] = frame["message"].fillna("")
    return frame.sort_values("run").reset_index(drop=True)


def load_results(out_dir):
    """The results table of the study in ``out_dir`` as a pandas DataFrame (one row per
    run, sorted by run id; numbers as floats, booleans as a nullable boolean column)."""
    from sgo_drake.studies.runner import columns, read_rows
    from sgo_drake.studies.spec import load_spec

    _pandas()
    out = Path(out_dir)
    spec = load_spec(out / "study.yaml", validate=False)
    cols = columns(spec)
    return frame_from_rows(spec.varied, spec.metrics, cols,
                           unique_runs_in_order(read_rows(out / "results.csv", cols)))
