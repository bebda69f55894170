"""Study figures: metric vs parameter, pass/fail map, worst runs (on fabricated rows)."""

import io
import pathlib

import numpy as np
import pytest

from sgo_drake.plotting import SgoFigure
from sgo_drake.studies import figures
from sgo_drake.studies.figures import (FAILED_LABEL, metric_vs_parameter_figure,
                                       pass_fail_map_figure, worst_runs_figure)
from sgo_drake.studies.runner import cell, columns
from sgo_drake.studies.spec import load_spec

COMPARISON = """\
scenario: landing-moon
set: {t_final: 0.4}
vary:
  support.k_l: {uniform: [10000.0, 20000.0]}
  rig.m_l: {uniform: [35.0, 55.0]}
grid: {controller: [pdtrc, ffpid]}
samples: 4
metrics: [landing_force_error_max, max_compression]
"""

TINY = """\
scenario: landing-moon
set: {t_final: 0.3}
vary:
  support.k_l: {uniform: [10000.0, 20000.0]}
  rig.m_l: {uniform: [40.0, 50.0]}
samples: 2
metrics: [landing_force_error_max, max_compression]
"""

FAILED_RUN = 5
BOUND_LABEL = "spec: landing_force_error_max <= 30 N (specs.eps_F)"


def _force(values):
    """The fabricated landing_force_error_max: increasing in rig.m_l only (some runs above
    the 30 N bound, some below), independent of support.k_l's order."""
    return 20.0 + 1.5 * (values["rig.m_l"] - 40.0)


def _rows(spec, metric_of, failed=()):
    """The rows the runner would write: strings in its cell format, one per run."""
    rows = []
    for i in range(spec.n_runs):
        v = spec.values(i)
        row = {"run": str(i), **{k: cell(x) for k, x in v.items()},
               "wall_time_s": cell(0.1)}
        if i in failed:
            row.update({m: "" for m in spec.metrics}, status="failed",
                       message="simulation failed")
        else:
            row.update({m: cell(metric_of(m, v)) for m in spec.metrics}, status="ok",
                       message="")
        rows.append({c: row[c] for c in columns(spec)})
    return rows


@pytest.fixture(scope="module")
def comparison():
    spec = load_spec(COMPARISON, text=True)
    rows = _rows(spec, lambda m, v: _force(v) if m == "landing_force_error_max" else
                 0.01 + v["support.k_l"] * 1e-6, failed=(FAILED_RUN,))
    return spec, rows


def _lines(ax, start):
    return [ln for ln in ax.get_lines() if ln.get_label().startswith(start)]


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50)
    return buf.getvalue()


def test_fabricated_rows_cover_both_sides_of_the_bound(comparison):
    spec, rows = comparison
    values = [float(r["landing_force_error_max"]) for r in rows if r["status"] == "ok"]
    assert min(values) < 30.0 < max(values), values
    assert rows[FAILED_RUN]["status"] == "failed" and rows[FAILED_RUN]["controller"] == "ffpid"


def test_metric_vs_parameter_panels_bound_controllers_and_failures(comparison):
    spec, rows = comparison
    fig = metric_vs_parameter_figure(spec, rows)
    assert isinstance(fig, SgoFigure)
    assert [ax.get_xlabel() for ax in fig.axes] == ["support.k_l", "rig.m_l"]  # no controller
    failed = rows[FAILED_RUN]
    for ax, name in zip(fig.axes, ["support.k_l", "rig.m_l"]):
        assert ax.get_ylabel() == "landing_force_error_max"  # the default: the bounded one
        (bound,) = _lines(ax, BOUND_LABEL)
        assert list(bound.get_ydata()) == [30.0, 30.0] and bound.get_linestyle() == "--"
        pdtrc, = _lines(ax, "PdTRC")
        ffpid, = _lines(ax, "FF-PID")
        assert pdtrc.get_label() == "PdTRC (4)" and ffpid.get_label() == "FF-PID (3)"
        assert pdtrc.get_color() != ffpid.get_color()
        ok_ffpid = [r for r in rows if r["controller"] == "ffpid" and r["status"] == "ok"]
        np.testing.assert_allclose(ffpid.get_xdata(), [float(r[name]) for r in ok_ffpid])
        np.testing.assert_allclose(ffpid.get_ydata(), [float(r["landing_force_error_max"])
                                                      for r in ok_ffpid])
        (marker,) = _lines(ax, FAILED_LABEL)
        assert marker.get_label() == f"{FAILED_LABEL} (1)" and marker.get_marker() == "x"
        np.testing.assert_allclose(marker.get_xdata(), [float(failed[name])])
        # drawn at the top of the panel, whatever the metric's range
        assert marker.get_transform() == ax.get_xaxis_transform()
        assert marker.get_ydata()[0] > 0.9
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert BOUND_LABEL in legend and f"{FAILED_LABEL} (1)" in legend
    assert _png(fig)[:4] == b"\x89PNG"


def test_metric_vs_parameter_other_metric_and_bad_names(comparison):
    spec, rows = comparison
    fig = metric_vs_parameter_figure(spec, rows, metric="max_compression",
                                     parameters=["rig.m_l"])
    (ax,) = fig.axes
    assert ax.get_ylabel() == "max_compression" and ax.get_xlabel() == "rig.m_l"
    assert _lines(ax, "spec: max_compression <= 0.08 m (specs.stroke)")
    with pytest.raises(ValueError, match="metric = 'touchdown_speed' is not a metric"):
        metric_vs_parameter_figure(spec, rows, metric="touchdown_speed")
    with pytest.raises(ValueError, match="parameters = 'controller' is not a numeric"):
        metric_vs_parameter_figure(spec, rows, parameters=["controller"])
    with pytest.raises(ValueError, match="parameters = 'rig.J_L' is not a varied"):
        metric_vs_parameter_figure(spec, rows, parameters=["rig.J_L"])


def test_spearman_ranks_ties_and_sign():
    assert figures.spearman([1, 2, 3, 4], [10, 20, 30, 1000]) == pytest.approx(1.0)
    assert figures.spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    np.testing.assert_allclose(figures._ranks(np.array([5.0, 1.0, 5.0, 3.0])),
                               [3.5, 1.0, 3.5, 2.0])
    assert np.isnan(figures.spearman([1, 2, 3], [1, 1, 1]))  # constant: no correlation


def test_pass_fail_map_default_parameters_colours_and_rate(comparison):
    spec, rows = comparison
    fig = pass_fail_map_figure(spec, rows)
    assert isinstance(fig, SgoFigure) and len(fig.axes) == 2  # one per controller
    # the metric depends on rig.m_l only: it is picked first although listed second
    assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes] == \
        [("rig.m_l", "support.k_l")] * 2
    ok = [r for r in rows if r["status"] == "ok"]
    passing = sum(float(r["landing_force_error_max"]) <= 30.0 for r in ok)
    title = fig.get_suptitle()
    assert "landing_force_error_max <= 30 N" in title
    assert f"pass rate {passing / len(ok):.0%} ({passing} of {len(ok)} ok runs)" in title
    for ax, c in zip(fig.axes, ["pdtrc", "ffpid"]):
        mine = [r for r in ok if r["controller"] == c]
        green = [r for r in mine if float(r["landing_force_error_max"]) <= 30.0]
        (meets,) = _lines(ax, "meets bound")
        (violates,) = _lines(ax, "violates bound")
        assert meets.get_color() == "tab:green" and violates.get_color() == "tab:red"
        np.testing.assert_allclose(meets.get_xdata(), [float(r["rig.m_l"]) for r in green])
        assert len(violates.get_xdata()) == len(mine) - len(green)
        assert f"pass rate {len(green) / len(mine):.0%} of {len(mine)} ok runs" in \
            ax.get_title()
    assert not _lines(fig.axes[0], FAILED_LABEL)  # run 5 is an FF-PID run
    (marker,) = _lines(fig.axes[1], FAILED_LABEL)
    assert marker.get_marker() == "x"
    np.testing.assert_allclose([marker.get_xdata()[0], marker.get_ydata()[0]],
                               [float(rows[FAILED_RUN]["rig.m_l"]),
                                float(rows[FAILED_RUN]["support.k_l"])])
    assert _png(fig)[:4] == b"\x89PNG"


def test_pass_fail_map_explicit_and_bad_arguments(comparison):
    spec, rows = comparison
    fig = pass_fail_map_figure(spec, rows, x="support.k_l", metric="max_compression")
    assert (fig.axes[0].get_xlabel(), fig.axes[0].get_ylabel()) == ("support.k_l", "rig.m_l")
    assert "max_compression <= 0.08 m" in fig.get_suptitle()
    with pytest.raises(ValueError, match="x = 'controller' is not a numeric varied"):
        pass_fail_map_figure(spec, rows, x="controller")
    with pytest.raises(ValueError, match="y = 'rig.J_L' is not a varied parameter"):
        pass_fail_map_figure(spec, rows, y="rig.J_L")
    with pytest.raises(ValueError, match="y = 'rig.m_l' is also x"):
        pass_fail_map_figure(spec, rows, x="rig.m_l", y="rig.m_l")
    with pytest.raises(ValueError, match="metric = 'peak_support_force' is not a metric"):
        pass_fail_map_figure(spec, rows, metric="peak_support_force")


def test_worst_runs_reruns_the_worst_run():
    from sgo_drake.scenarios import run

    spec = load_spec(TINY, text=True)
    rows = _rows(spec, lambda m, v: 0.0, failed=())
    rows[0]["landing_force_error_max"], rows[1]["landing_force_error_max"] = "10.0", "50.0"
    fig = worst_runs_figure(spec, rows, k=1)
    assert isinstance(fig, SgoFigure)
    ax = fig.axes[0]
    traces = _lines(ax, "run ")
    assert len(traces) == 1
    label = traces[0].get_label()
    assert label.split(",")[0] == "run 1" and "m_l=" in label and "k_l=" in label
    result, _ = run(spec.resolve(1), progress=False)  # the trace is run 1's own
    np.testing.assert_allclose(traces[0].get_ydata(), result["F_p"] - result["F_s"])
    assert ax.get_ylabel() == "F_p - F_s [N]"
    # touchdown at t = 0 - 0.05 s, to touchdown + T_d + 0.2 s cut at the run's end 0.3 s
    assert ax.get_xlim() == pytest.approx((-0.05, 0.3))
    assert _lines(ax, "spec: |F_p - F_s| <= 30 N")
    assert _lines(ax, "touchdown t = 0 s")
    assert _png(fig)[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="k = 0 is invalid"):
        worst_runs_figure(spec, rows, k=0)
    with pytest.raises(ValueError, match="metric = 'touchdown_speed' is not a metric"):
        worst_runs_figure(spec, rows, metric="touchdown_speed")


def test_worst_runs_order_and_failed_rows_skipped():
    spec = load_spec(TINY, text=True)
    rows = _rows(spec, lambda m, v: 0.0, failed=(1,))
    rows[0]["landing_force_error_max"] = "10.0"
    fig = worst_runs_figure(spec, rows, k=3)  # only run 0 is ok: one line, not an error
    assert [ln.get_label().split(",")[0] for ln in _lines(fig.axes[0], "run ")] == ["run 0"]
    with pytest.raises(ValueError, match="no ok run"):
        worst_runs_figure(spec, [r for r in rows if r["run"] == "1"])


def test_no_pyplot_in_the_module():
    text = pathlib.Path(figures.__file__).read_text()
    for forbidden in ("import matplotlib.pyplot", "from matplotlib import pyplot",
                      "matplotlib.use("):
        assert forbidden not in text
