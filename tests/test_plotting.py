"""Figures: the paper's controller names, claim bands and event lines by artist label, the
landing zoom, the touchdown-instant sample, and no pyplot or global backend anywhere.

The reproduce figures are built from synthetic results (fast, deterministic shapes); the
touchdown-instant test uses a short real landing run.
"""

import math
import subprocess
import sys

import numpy as np
import pytest

from sgo_drake.analysis.simulate import SimulationResult
from sgo_drake.params import G_EARTH, GRAVITY_TARGETS, SgoParams
from sgo_drake.plotting import (CONTROLLER_LABELS, SgoFigure, comparison_figure,
                                descent_figure, landing_figure, landing_window)

PAPER_NAMES = {"PdTRC", "FF-PID", "OF-MPC"}
T_O, T_P, T_D = 0.02, 0.05, 0.6


def _result(t, info, **signals):
    signals = {"t": t, **signals}
    return SimulationResult(signals=signals, units={k: "-" for k in signals}, info=info)


def _gain(controller):
    return {"pdtrc": 1.0, "ffpid": 1.4, "ofmpc": 12.0}[controller]


def _descent(controller, target="moon", t_final=0.3):
    t = np.linspace(0.0, t_final, int(round(t_final * 1e3)) + 1)
    g = _gain(controller)
    d = np.sin(2 * np.pi * 5 * t)
    d_hat = d - 0.03 * np.sin(2 * np.pi * 5 * t + 1.0) - np.exp(-t / 0.005) * d
    return _result(t, dict(controller=controller, target=target),
                   force_error=0.01 * g * np.sin(2 * np.pi * 5 * t),
                   velocity_error=6e-6 * g * np.cos(2 * np.pi * 5 * t),
                   d_total=d, d_hat=d_hat, observer_error=d_hat - d)


def _landing(controller, target="moon", t_final=1.0, t_td=0.0, h=None, rest=False,
             instant=0.0):
    """A landing (touchdown at t[0]) or, with h, a drop through touchdown at t_td."""
    a_r = GRAVITY_TARGETS[target] * G_EARTH
    rig = SgoParams().rig
    F_s = rig.M * (rig.g - a_r)
    t = np.round(np.arange(0.0, t_final + 5e-4, 1e-3), 9)
    s = np.clip(t - t_td, 0.0, None)
    if h is not None:
        t_td = math.sqrt(2 * h / a_r)
        s = np.clip(t - t_td, 0.0, None)
    v_td = math.sqrt(2 * a_r * (h if h is not None else 1.0))
    sag = -0.005 if rest else 0.0
    x2 = sag - 0.04 * (1 - np.exp(-s / 0.05)) * (not rest)
    x2_dot = -v_td * np.exp(-s / 0.05) * (not rest)
    if h is not None:
        free = t < t_td
        x2 = np.where(free, h - 0.5 * a_r * t ** 2, x2)
        x2_dot = np.where(free, -a_r * t, x2_dot)
    fe = np.where(t > t_td, -100.0 * _gain(controller) / 12 * np.exp(-s / 0.1)
                  * np.cos(20 * s), 0.0)
    fe[np.abs(t - t_td) < 1e-12] = instant
    signals = dict(x1_dot=x2_dot * 1.05, x2=x2, x2_dot=x2_dot, F_p=F_s + fe,
                   F_s=np.full_like(t, F_s), x1=x2 * 0.9, u=np.full_like(t, 3.5))
    if rest:
        signals["d_load"] = 20.0 * np.sin(2 * np.pi * 1.3 * t)
    if h is not None:
        signals["omega_ref"] = -a_r * t
        signals["force_error"] = fe + 1e-3 * np.sin(30 * t)
        signals["velocity_error"] = 1e-6 * np.cos(30 * t)
    return _result(t, dict(controller=controller, target=target), **signals)


def _synthetic(key):
    scenario, controller, disturbance = key
    target = "mars" if "mars" in scenario else "moon"
    if scenario.startswith("descent"):
        return _descent(controller, target)
    if scenario.startswith("mission"):
        return _landing(controller, target, t_final=2.2 if target == "moon" else 1.8, h=1.0)
    if scenario.startswith("rejection"):
        return _landing(controller, target, t_final=3.0, rest=True)
    return _landing(controller, target, instant=473.0 if controller == "pdtrc" else 0.0)


@pytest.fixture(scope="module")
def figures():
    import sgo_drake.reproduction as rep

    out = {}
    for name, spec in rep.FIGURES.items():
        results = {k: _synthetic(k) for k in spec.runs}
        configs = {k: rep.run_config(k) for k in spec.runs}
        out[name] = (rep._plot_figure(name, results, configs), results)
    return out


def _labels(fig):
    return {line.get_label() for ax in fig.axes for line in ax.get_lines()}


def _legend_texts(fig):
    return [t.get_text() for ax in fig.axes if ax.get_legend()
            for t in ax.get_legend().get_texts()]


# -- names, claims, events --------------------------------------------------------------


def test_controller_labels_are_the_papers_names():
    assert CONTROLLER_LABELS == {"pdtrc": "PdTRC", "ffpid": "FF-PID", "ofmpc": "OF-MPC"}


def test_reproduce_legends_use_the_papers_controller_names(figures):
    for name in ("descent-d1", "descent-d2", "landing", "buffer-test", "rejection"):
        texts = set(_legend_texts(figures[name][0]))
        assert texts & PAPER_NAMES, name
        assert not texts & set(CONTROLLER_LABELS), (name, texts)  # no registry ids


CLAIMS_AND_EVENTS = {
    "observer": ["claim: |d_hat - d| <= 0.04 N m after T_o", "T_o = 0.02 s"],
    "descent-d1": ["claim: |F - F_r| < 20 N (Figs. 4-7)", "T_o = 0.02 s", "T_p = 0.05 s"],
    "descent-d2": ["claim: |F - F_r| < 20 N (Figs. 4-7)", "claim: |F - F_r| < 1 N after T_p",
                   "claim: |v - v_r| < 3e-3 m/s after T_p", "T_p = 0.05 s"],
    "landing": ["claim: |F_p - F_s| <= 30 N after touchdown", "touchdown t = 1.107 s",
                "touchdown + T_d = 1.707 s", "touchdown t = 0.7328 s"],
    "buffer-test": ["claim: PdTRC |F_p - F_s| <= 25 N", "claim: OF-MPC |F_p - F_s| > 30 N",
                    "touchdown t = 0 s", "touchdown + T_d = 0.6 s"],
    "rejection": ["claim: PdTRC |F_p - F_s| within 3 N", "claim: |d_hat - d| / r <= 2 N",
                  "d_load (seeded, 20 N peak)", "T_o = 0.02 s"],
}


@pytest.mark.parametrize("name", list(CLAIMS_AND_EVENTS))
def test_reproduce_figure_has_its_claim_bands_and_event_lines(figures, name):
    fig, _ = figures[name]
    assert isinstance(fig, SgoFigure)
    labels = _labels(fig)
    for label in CLAIMS_AND_EVENTS[name]:
        assert label in labels, (name, label, sorted(labels))
    if name in ("landing", "buffer-test", "rejection"):
        assert not any(label.startswith("T_p") for label in labels)  # no descent T_p


def test_descent_figures_separate_the_controllers_on_log_axes(figures):
    """PdTRC and FF-PID differ by ~1.4x: the |F - F_r| panels are log-scaled, one per
    column, each with the three controllers."""
    fig, _ = figures["descent-d2"]
    log_axes = [ax for ax in fig.axes if ax.get_yscale() == "log"
                and "F - F_r" in ax.get_ylabel()]
    assert len(log_axes) == 2
    for ax in log_axes:
        names = {line.get_label() for line in ax.get_lines()}
        assert PAPER_NAMES <= names
        assert "max after T_p" in ax.get_title(loc="left")


def test_log_panels_mark_2_and_5_of_each_decade_between_the_decades(figures):
    """The minor ticks of the log panels sit at 2 and 5 of each decade only (one Tick of
    five artists each, laid out at every draw); the decades keep their labels."""
    fig, _ = figures["descent-d2"]
    log_axes = [ax for ax in fig.axes if ax.get_yscale() == "log"]
    assert len(log_axes) == 4
    for ax in log_axes:
        low, high = ax.get_ylim()
        minor = [v for v in ax.yaxis.get_minorticklocs() if low <= v <= high]
        assert minor
        mantissas = {round(v / 10 ** math.floor(math.log10(v) + 1e-9), 6) for v in minor}
        assert mantissas <= {2.0, 5.0}, mantissas
        decades = [v for v in ax.yaxis.get_majorticklocs() if low <= v <= high]
        assert len(decades) >= 2


def test_landing_panels_are_zoomed_on_the_landing(figures):
    fig, results = figures["landing"]
    for scenario, t_end in (("mission-moon", 2.2), ("mission-mars", 1.8)):
        from sgo_drake.analysis.landing_metrics import find_touchdown

        t_td = find_touchdown(results[(scenario, "pdtrc", None)])
        axes = [ax for ax in fig.axes if any(
            line.get_label() == f"touchdown t = {t_td:.4g} s" for line in ax.get_lines())]
        assert len(axes) == 3
        for ax in axes:
            lo, hi = ax.get_xlim()
            assert lo < t_td and hi > t_td + T_D
            assert lo > 0.5 and hi - lo < 0.5 * t_end  # not the whole run


def test_rejection_plots_the_load_force_on_its_own_panel(figures):
    fig, results = figures["rejection"]
    panels = [ax for ax in fig.axes if any("d_load" in line.get_label()
                                            for line in ax.get_lines())]
    assert len(panels) == 1
    assert not PAPER_NAMES & {line.get_label() for line in panels[0].get_lines()}


def test_landing_figure_and_comparison_figure_of_a_mission(tmp_path):
    result = _landing("pdtrc", t_final=2.2, h=1.0)
    t_td = math.sqrt(2 / (GRAVITY_TARGETS["moon"] * G_EARTH))
    fig = landing_figure(result, "mission", T_d=T_D)
    labels = _labels(fig)
    assert "claim: |F_p - F_s| <= 30 N after touchdown" in labels
    assert f"touchdown t = {t_td:.4g} s" in labels
    assert f"touchdown + T_d = {t_td + T_D:.4g} s" in labels
    lo, hi = fig.axes[0].get_xlim()
    assert (lo, hi) == pytest.approx(landing_window(t_td, T_D, 2.2))
    results = {c: _landing(c, t_final=2.2, h=1.0) for c in ("pdtrc", "ffpid", "ofmpc")}
    fig = comparison_figure(results, "mission", T_p=T_P, T_o=T_O, T_d=T_D)
    labels = _labels(fig)
    # both views: the descent with its claims and T_p, the landing with touchdown and T_d
    for label in ("claim: |F - F_r| < 1 N after T_p", "T_p = 0.05 s",
                  "claim: |F_p - F_s| <= 30 N after touchdown", f"touchdown t = {t_td:.4g} s"):
        assert label in labels
    assert PAPER_NAMES <= set(_legend_texts(fig))
    fig.savefig(tmp_path / "cmp.png")


def test_comparison_figure_of_a_landing_has_no_T_p():
    results = {c: _landing(c, instant=473.0 if c == "pdtrc" else 0.0)
               for c in ("pdtrc", "ffpid", "ofmpc")}
    fig = comparison_figure(results, "landing", T_p=T_P, T_d=T_D)
    labels = _labels(fig)
    assert not any(label.startswith("T_p") for label in labels)
    assert "touchdown t = 0 s" in labels and "touchdown + T_d = 0.6 s" in labels
    assert any("touchdown instant (PdTRC): 473 N" in label for label in labels)


# -- the touchdown instant ----------------------------------------------------------------


def test_landing_force_trace_is_what_the_metric_counts_and_the_instant_is_marked():
    """landing-moon, PdTRC: the sample at t = 0 (the touchdown instant, F_p = 841 N from
    u_max) is reported as its own metric and marked, not drawn in the trace."""
    from sgo_drake.scenarios import resolve_run, run

    result, m = run(resolve_run("landing-moon", controller="pdtrc", t_final=0.05))
    assert m["force_error_at_touchdown_instant"] == pytest.approx(473.4, abs=0.5)
    assert m["landing_force_error_max"] < 200.0  # the instant is not counted
    fig = landing_figure(result, "landing-moon", T_d=T_D)
    ax = fig.axes[0]
    trace = next(line for line in ax.get_lines() if line.get_label() == "PdTRC")
    x, y = np.asarray(trace.get_xdata()), np.asarray(trace.get_ydata())
    assert math.isnan(y[0]) and x[0] == 0.0
    assert np.nanmax(np.abs(y[x > 0])) == pytest.approx(m["landing_force_error_max"])
    marker = [line for line in ax.get_lines() if "touchdown instant" in line.get_label()]
    assert len(marker) == 1
    assert "473 N" in marker[0].get_label() and "not counted" in marker[0].get_label()


# -- no pyplot, no global backend ---------------------------------------------------------


def test_figures_do_not_touch_pyplot_or_the_backend():
    import matplotlib
    import matplotlib.pyplot as plt

    before = dict.__getitem__(matplotlib.rcParams, "backend")
    fignums = plt.get_fignums()
    descent_figure(_descent("pdtrc"), "d", T_p=T_P, T_o=T_O)
    landing_figure(_landing("pdtrc", instant=473.0), "l", T_d=T_D)
    comparison_figure({c: _descent(c) for c in ("pdtrc", "ffpid")}, "c", T_p=T_P)
    assert plt.get_fignums() == fignums
    assert dict.__getitem__(matplotlib.rcParams, "backend") == before


def test_the_library_never_imports_pyplot_nor_selects_a_backend(tmp_path):
    """In a fresh interpreter: a CLI run and every figure function leave pyplot unimported
    and the backend as it was."""
    code = f"""
import sys, matplotlib
before = dict.__getitem__(matplotlib.rcParams, "backend")
from sgo_drake.cli import main
assert main(["simulate", "descent-moon", "--t-final", "0.06", "--out", r"{tmp_path / 'a'}"]) == 0
from sgo_drake import plotting
import sgo_drake.reproduction
import sgo_drake.analysis.frequency
assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
assert dict.__getitem__(matplotlib.rcParams, "backend") == before
print("ok")
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("ok")


def test_a_figure_displays_as_png_without_pyplot():
    png = _figure_png(descent_figure(_descent("ffpid"), "d", T_p=T_P))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def _figure_png(fig):
    return fig._repr_png_()
