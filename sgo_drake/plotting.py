"""Figures from SimulationResults, in the paper's panel layout.

Every figure is an :class:`SgoFigure`, a :class:`matplotlib.figure.Figure` made without
pyplot: nothing here selects or changes matplotlib's global backend, pyplot never holds
the figures (``pyplot.get_fignums()`` stays empty, there is nothing to close) and
``fig.savefig`` renders with the Agg canvas. Jupyter displays an ``SgoFigure`` as a PNG
(``_repr_png_``), with or without the inline backend.

The conventions, shared with :mod:`sgo_drake.reproduction` and ``sgo-drake compare``:

- controllers carry the paper's names (:data:`CONTROLLER_LABELS`) and fixed styles
  (:data:`CONTROLLER_STYLES`: colour and dash, so traces that overlap stay apart);
- a claim of the paper is a red dashed line labelled ``"claim: ..."`` (:func:`claim_band`),
  shaded inside on a linear axis; errors far inside their claims are drawn as magnitudes
  on a log axis, where both the claim and the differences between controllers show;
- phase events are vertical lines labelled ``"T_p = 0.05 s"``, ``"touchdown t = 1.107 s"``,
  ``"touchdown + T_d = 1.707 s"`` and written on the panel (:func:`event_line`);
- landing panels are zoomed on the landing (:func:`landing_window`); their force-error
  trace after touchdown is the samples the landing metrics count, and the sample logged at
  the touchdown instant (which they do not count) is a separate, annotated marker
  (:func:`plot_landing_force_error`).
"""

from __future__ import annotations

import io
import math
from types import SimpleNamespace

import numpy as np
from matplotlib.figure import Figure

#: The paper's names of the controller registry ids (legends, table columns).
CONTROLLER_LABELS = {"pdtrc": "PdTRC", "ffpid": "FF-PID", "ofmpc": "OF-MPC"}

#: Fixed colour and dash per controller.
CONTROLLER_STYLES = {"pdtrc": {"color": "C0", "ls": "-", "lw": 1.5},
                     "ffpid": {"color": "C1", "ls": "--", "lw": 1.3},
                     "ofmpc": {"color": "C2", "ls": "-.", "lw": 1.3}}

CLAIM_COLOR = "tab:red"
EVENT_COLOR = "0.3"

#: The paper's claims drawn on the figures: key -> (bound, label).
CLAIMS = {
    "descent_force": (20.0, "claim: |F - F_r| < 20 N (Figs. 4-7)"),
    "descent_force_after_Tp": (1.0, "claim: |F - F_r| < 1 N after T_p"),
    "descent_velocity_after_Tp": (3e-3, "claim: |v - v_r| < 3e-3 m/s after T_p"),
    "observer": (0.04, "claim: |d_hat - d| <= 0.04 N m after T_o"),
    "landing_force": (30.0, "claim: |F_p - F_s| <= 30 N after touchdown"),
    "buffer_pdtrc": (25.0, "claim: PdTRC |F_p - F_s| <= 25 N"),
    "buffer_ofmpc": (30.0, "claim: OF-MPC |F_p - F_s| > 30 N"),
    "rejection_pdtrc": (3.0, "claim: PdTRC |F_p - F_s| within 3 N"),
    "rejection_others": (10.0, "paper: FF-PID, OF-MPC about 10 N"),
    "rejection_observer": (2.0, "claim: |d_hat - d| / r <= 2 N"),
}

#: The descent claims drawn when a T_p is known.
DESCENT_CLAIMS = ("descent_force", "descent_force_after_Tp", "descent_velocity_after_Tp")

#: Below this |F_p - F_s| [N] the sample at the touchdown instant is not marked.
INSTANT_MARK_THRESHOLD = 1e-6


def controller_label(name: str) -> str:
    """The paper's name of a controller id (``pdtrc`` -> ``PdTRC``); others unchanged."""
    return CONTROLLER_LABELS.get(name, name)


def controller_style(name: str, index: int = 0) -> dict:
    """Line style (colour, dash, width) of a controller id; a dotted colour for others."""
    if name in CONTROLLER_STYLES:
        return dict(CONTROLLER_STYLES[name])
    return {"color": f"C{3 + index % 7}", "ls": ":", "lw": 1.3}


# ----------------------------------------------------------------------------------------
# Figures without pyplot


class SgoFigure(Figure):
    """A Figure that Jupyter and IPython display as a PNG whatever the backend (a Figure
    made without pyplot has no display of its own)."""

    def _repr_png_(self):
        buffer = io.BytesIO()
        self.savefig(buffer, format="png", dpi=100)
        return buffer.getvalue()


def new_figure(figsize=(7.0, 5.0)) -> SgoFigure:
    """An empty figure with constrained layout, not registered with pyplot."""
    return SgoFigure(figsize=figsize, layout="constrained")


def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, constrained_layout: bool = True,
             **kwargs):
    """``pyplot.subplots`` without pyplot: (SgoFigure, axes)."""
    fig = SgoFigure(figsize=figsize, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(nrows, ncols, **kwargs)


#: ``plt.subplots`` for the analysis modules' figures (frequency, sweep), without pyplot.
plt = SimpleNamespace(subplots=subplots)


def log_y(ax) -> None:
    """A log y axis whose minor ticks mark 2 and 5 of each decade.

    Matplotlib's default marks every integer multiple (8 a decade), and each mark is a
    Tick of five artists, laid out at every draw: on the descent figures' seven-decade
    panels those 200-odd marks took about 40 % of the drawing time (descent-d2: 2.5 s of
    savefig with them, 1.6 s with 2 and 5 only). The major ticks and labels are unchanged.
    """
    from matplotlib.ticker import LogLocator

    ax.set_yscale("log")
    ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))


def save_figure(fig, path, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` (the format from its extension)."""
    fig.savefig(path, dpi=dpi)


# ----------------------------------------------------------------------------------------
# Panel elements


def claim_band(ax, bound: float, label: str, t0=None, t1=None, *, symmetric: bool = True,
               shade: bool = True, color: str = CLAIM_COLOR, ls: str = "--",
               text: bool = True, text_below: bool = False, text_left: bool = False):
    """The claim ``|y| <= bound`` (``symmetric``) or ``y <= bound`` over ``[t0, t1]`` (the
    whole width if ``t0`` is None): dashed line(s), the first labelled ``label``, on a
    linear axis the inside lightly shaded, and ``label`` written along the upper line
    (``text``: above it, or below with ``text_below``; at its right end, or left with
    ``text_left``). Returns the labelled line."""
    first = None
    for y in ((bound, -bound) if symmetric else (bound,)):
        lab = label if first is None else "_nolegend_"
        if t0 is None:
            line = ax.axhline(y, color=color, ls=ls, lw=1.0, label=lab, gid="claim")
        else:
            line, = ax.plot([t0, t1], [y, y], color=color, ls=ls, lw=1.0, label=lab,
                            gid="claim")
        first = line if first is None else first
    if shade and symmetric:
        kw = dict(color=color, alpha=0.06, lw=0, gid="claim")
        if t0 is None:
            ax.axhspan(-bound, bound, **kw)
        else:
            ax.fill_between([t0, t1], -bound, bound, **kw)
    if text:
        if t0 is None:
            xy, coords = (0.005 if text_left else 0.995, bound), ("axes fraction", "data")
        else:
            xy, coords = (t0 if text_left else t1, bound), ("data", "data")
        ax.annotate(label, xy=xy, xycoords=coords, xytext=(0, -2 if text_below else 2),
                    textcoords="offset points", ha="left" if text_left else "right",
                    va="top" if text_below else "bottom", fontsize=7, color=color,
                    gid="claim", annotation_clip=False)
    return first


def event_line(ax, t: float, label: str, *, text=True, ls: str = ":",
               color: str = EVENT_COLOR, ha: str = "center"):
    """A vertical line at ``t`` labelled ``label``; when ``text`` (True: ``label``, or a
    shorter string) it is also written as a tick of a top axis above the panel, clear of
    the data (aligned ``ha`` to the tick, so two close events stay apart)."""
    line = ax.axvline(t, color=color, lw=1.0, ls=ls, label=label, gid="event")
    if text:
        ticks = getattr(ax, "_sgo_event_ticks", None)
        if ticks is None:
            top = ax.secondary_xaxis("top")
            top.tick_params(labelsize=7, length=3, pad=1, colors=color)
            ax._sgo_event_axis, ax._sgo_event_ticks = top, []
            ticks = ax._sgo_event_ticks
        ticks.append((float(t), label if text is True else str(text), ha))
        ticks.sort()
        top = ax._sgo_event_axis
        top.set_xticks([x for x, _, _ in ticks], labels=[s for _, s, _ in ticks])
        for text_artist, (_, _, align) in zip(top.get_xticklabels(), ticks):
            text_artist.set_horizontalalignment(align)
    return line


def legend(ax, **kwargs) -> None:
    """A legend of the traces (claims, event lines and markers are written on the panel)."""
    handles = [h for h in ax.get_lines()
               if h.get_gid() not in ("event", "marker", "claim")
               and not h.get_label().startswith("_")]
    if handles:
        ax.legend(handles=handles, fontsize=7, **{"loc": "best", **kwargs})


def _fmt_time(t: float) -> str:
    return f"{t:.4g} s"


def descent_events(ax, T_o=None, T_p=None, text: bool = True) -> None:
    """The observer's T_o and the controller's T_p as labelled event lines."""
    if T_o is not None:
        event_line(ax, T_o, f"T_o = {_fmt_time(T_o)}", text="T_o " if text else False,
                   ha="right")
    if T_p is not None:
        event_line(ax, T_p, f"T_p = {_fmt_time(T_p)}", text=" T_p" if text else False,
                   ls="--", ha="left")


def landing_events(ax, touchdown_time: float, T_d=None, text: bool = True) -> None:
    """Touchdown and touchdown + T_d as labelled event lines."""
    event_line(ax, touchdown_time, f"touchdown t = {_fmt_time(touchdown_time)}",
               text=f"touchdown {touchdown_time:.4g} s" if text else False)
    if T_d is not None:
        t = touchdown_time + T_d
        event_line(ax, t, f"touchdown + T_d = {_fmt_time(t)}",
                   text=f"touchdown + T_d {t:.4g} s" if text else False, ls="--")


def fit_y(ax, x0: float, x1: float, margin: float = 0.07) -> None:
    """Linear y-limits fitting the traces (and claim lines) inside ``[x0, x1]``, with
    twice the ``margin`` on top for the claims' text."""
    lo, hi = math.inf, -math.inf
    for line in ax.get_lines():
        if line.get_gid() == "event":
            continue
        x = np.asarray(line.get_xdata(), float)
        y = np.asarray(line.get_ydata(), float)
        if line.get_gid() == "claim" and x.size == 2 and line.get_transform() != ax.transData:
            x = np.array([x0, x1])  # an axhline spans the axis
        keep = (x >= x0) & (x <= x1) & np.isfinite(y)
        if keep.any():
            lo, hi = min(lo, float(np.min(y[keep]))), max(hi, float(np.max(y[keep])))
    if math.isfinite(lo):
        pad = margin * (hi - lo) if hi > lo else max(abs(hi), 1.0) * margin
        ax.set_ylim(lo - pad, hi + 2 * pad)


def landing_window(touchdown_time: float, T_d=None, t_end=None, before: float = 0.05,
                   after: float = 0.2):
    """x-limits zoomed on a landing: from ``before`` s ahead of touchdown to ``after`` s
    past touchdown + T_d (the run's end if sooner, or without a T_d)."""
    hi = touchdown_time + T_d + after if T_d is not None else t_end
    if t_end is not None and (hi is None or hi > t_end):
        hi = t_end
    return touchdown_time - before, hi


def _touchdown(result, touchdown_time=None) -> float:
    from sgo_drake.analysis.landing_metrics import find_touchdown

    return find_touchdown(result) if touchdown_time is None else float(touchdown_time)


def _log_limits(peaks, bounds=(), floor_ratio: float = 0.03, span: float = 1e-7):
    """Log y-limits showing every trace's peak (down to ``floor_ratio`` of the smallest)
    and every claim bound, spanning at most ``span`` below the largest of them (a trace
    at numerical zero does not stretch the axis)."""
    peaks = [p for p in peaks if p > 0 and math.isfinite(p)]
    if not peaks:
        return None
    top = max(peaks + list(bounds))
    lo = 10.0 ** math.floor(math.log10(max(floor_ratio * min(peaks), span * top)))
    return lo, 3.0 * top


def _runs(results: dict):
    """[(label, style, result)] of a {controller id: result} dict."""
    return [(controller_label(name), controller_style(name, i), r)
            for i, (name, r) in enumerate(results.items())]


def _single(result):
    name = result.info.get("controller", "")
    return [(controller_label(name) or "run", controller_style(name), result)]


# ----------------------------------------------------------------------------------------
# Panels


def descent_panels(ax_signed, ax_force, ax_velocity, runs, *, T_p=None, T_o=None,
                   claims=DESCENT_CLAIMS, t_end=None, text: bool = True) -> None:
    """Descent errors of ``runs`` ([(label, style, result)]) up to ``t_end``.

    ``ax_signed`` (may be None): ``F - F_r`` on a linear axis; ``ax_force``: ``|F - F_r|``
    and ``ax_velocity``: ``|v - v_r|`` on log axes with the ``claims`` (keys of
    :data:`CLAIMS`), where errors 100x inside their claims and controllers 1.4x apart both
    show. Event lines at T_o and T_p.
    """
    t_cut = T_p if T_p is not None else 0.0
    end = max(r.t[-1] for _, _, r in runs) if t_end is None else t_end
    peaks_f, peaks_v = [], []
    for label, style, r in runs:
        keep = r.t <= end + 1e-12
        t, fe, ve = r.t[keep], r["force_error"][keep], r["velocity_error"][keep]
        late = t >= t_cut - 1e-12
        if ax_signed is not None:
            ax_signed.plot(t, fe, label=label, **style)
        ax_force.plot(t, np.abs(fe), label=label, **style)
        ax_velocity.plot(t, np.abs(ve), label=label, **style)
        peaks_f.append(float(np.max(np.abs(fe[late]))) if late.any() else float("nan"))
        peaks_v.append(float(np.max(np.abs(ve[late]))) if late.any() else float("nan"))
    claims = [c for c in claims if T_p is not None or not c.endswith("after_Tp")]
    for ax, peaks, kind in ((ax_force, peaks_f, "descent_force"),
                            (ax_velocity, peaks_v, "descent_velocity")):
        log_y(ax)
        mine = [c for c in claims if c.startswith(kind)]
        limits = _log_limits(peaks, [CLAIMS[c][0] for c in mine])
        if limits:
            ax.set_ylim(*limits)
            unit = "N" if kind == "descent_force" else "m/s"
            parts = [f"{label} {p:.3g}" + (" (below the axis)" if p < limits[0] else "")
                     for (label, _, _), p in zip(runs, peaks) if math.isfinite(p)]
            if parts:  # the metric the panel shows, above it
                ax.set_title(f"max{' after T_p' if T_p is not None else ''} [{unit}]: "
                             + ", ".join(parts), loc="left", fontsize=7.5)
        for c in mine:
            bound, label = CLAIMS[c]
            if c.endswith("after_Tp"):
                claim_band(ax, bound, label, T_p, end, symmetric=False)
            else:
                claim_band(ax, bound, label, symmetric=False)
    if ax_signed is not None:
        ax_signed.set_ylabel("F - F_r [N]")
    ax_force.set_ylabel("|F - F_r| [N], log")
    ax_velocity.set_ylabel("|v - v_r| [m/s], log")
    for i, ax in enumerate(a for a in (ax_signed, ax_force, ax_velocity) if a is not None):
        descent_events(ax, T_o, T_p, text=text and i == 0)
        ax.grid(True, which="major", alpha=0.3)
        if i == 0:
            legend(ax, loc="upper right" if ax is ax_signed else "best")


def plot_landing_force_error(ax, runs, *, touchdown_time=None, claims=("landing_force",),
                             window=None, peak=True,
                             unit_label: str = "F_p - F_s [N]") -> dict:
    """``F_p - F_s`` of landing or mission ``runs`` ([(label, style, result)]).

    After touchdown the trace is exactly the samples ``landing_force_error_max`` counts
    (``analysis.landing_metrics.touchdown_masks``); when ``peak`` its peak, that metric, is
    marked and written beside the trace (``peak``: True, False or the labels to mark). The
    sample logged at the touchdown instant itself (the first of a landing run) is not part
    of the trace: it is an open marker annotated "touchdown instant: ... N, not counted"
    (at the axis edge if off scale). ``claims``: keys of :data:`CLAIMS` drawn as bands;
    ``window``: x-limits (the y-limits fit the traces inside them). Returns
    {label: |F_p - F_s| at the touchdown instant} (nan where no sample is there).
    """
    from sgo_drake.analysis.landing_metrics import touchdown_masks

    instants, out = [], {}
    for label, style, r in runs:
        t, fe = r.t, r["F_p"] - r["F_s"]
        _, at, after = touchdown_masks(t, _touchdown(r, touchdown_time))
        ax.plot(t, np.where(at, np.nan, fe), label=label, **style)
        if (peak is True or (peak and label in peak)) and after.any():
            k = np.flatnonzero(after)[np.argmax(np.abs(fe[after]))]
            ax.plot(t[k], fe[k], marker="v" if fe[k] < 0 else "^", ms=5, ls="none",
                    color=style.get("color"), gid="marker",
                    label=f"_peak after touchdown ({label}): {abs(fe[k]):.4g} N")
            ax.annotate(f"{abs(fe[k]):.4g} N", xy=(t[k], fe[k]), xytext=(6, 0),
                        textcoords="offset points", fontsize=7, color=style.get("color"),
                        va="center", gid="marker")
        out[label] = float(abs(fe[at][0])) if at.any() else float("nan")
        if at.any() and abs(fe[at][0]) > INSTANT_MARK_THRESHOLD:
            instants.append((label, style, float(t[at][0]), float(fe[at][0])))
    for c in claims:
        bound, label = CLAIMS[c]
        claim_band(ax, bound, label)
    ax.set_ylabel(unit_label)
    if window is not None:
        ax.set_xlim(*window)
        fit_y(ax, *window)
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi)  # the instant markers below do not rescale the axis
    for i, (label, style, t0, v) in enumerate(instants):
        inside = lo <= v <= hi
        y = v if inside else (hi if v > hi else lo)
        text = (f"touchdown instant ({label}): {v:.0f} N{'' if inside else ', off scale'},"
                "\nnot counted in landing_force_error_max")
        ax.plot(t0, y, marker="o" if inside else ("^" if v > hi else "v"), ms=7, ls="none",
                mfc="white", mec=style.get("color", "k"), mew=1.5, clip_on=False,
                gid="marker", label=text.replace("\n", " "))
        ax.annotate(text, xy=(t0, y), xytext=(10, -8 - 22 * i if y >= 0 else 8 + 22 * i),
                    textcoords="offset points", fontsize=7, va="top" if y >= 0 else "bottom",
                    color=style.get("color", "k"),
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8))
    return out


def finish_landing_axes(axes, window, touchdown_time, T_d, xlabel=True) -> None:
    """Events, the landing window and y-limits fitted to it, on every axis but the first
    (the force panel, fitted by :func:`plot_landing_force_error`)."""
    for i, ax in enumerate(axes):
        landing_events(ax, touchdown_time, T_d, text=i == 0)
        ax.set_xlim(*window)
        if i > 0:
            fit_y(ax, *window)
        ax.grid(True, alpha=0.3)
    if xlabel:
        axes[-1].set_xlabel("t [s], zoomed on the landing")


# ----------------------------------------------------------------------------------------
# Figures


def descent_figure(result, title: str = "", T_p: float | None = None,
                   T_o: float | None = None):
    """One descent run: ``F - F_r``, ``|F - F_r|`` and ``|v - v_r|`` on log axes with the
    paper's claims (1 N and 3e-3 m/s after T_p, 20 N), and the observer estimate against
    the disturbance; T_o and T_p lines."""
    has_observer = "d_hat" in result
    n = 4 if has_observer else 3
    fig, axes = subplots(n, 1, figsize=(7.5, 2.3 * n), sharex=True)
    descent_panels(axes[0], axes[1], axes[2], _single(result), T_p=T_p, T_o=T_o)
    if has_observer:
        t = result.t
        axes[3].plot(t, result["d_total"], lw=1.3, color="k",
                     label="d (true, drum-torque equivalent)")
        axes[3].plot(t, result["d_hat"], lw=1.1, ls="--", color="C3", label="d_hat (observer)")
        axes[3].set_ylabel("disturbance [N m]")
        descent_events(axes[3], T_o, T_p, text=False)
        axes[3].grid(True, alpha=0.3)
        legend(axes[3], loc="upper right")
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _phase_of(results: dict) -> str:
    first = next(iter(results.values()))
    if "F_s" not in first:
        return "descent"
    return "mission" if "omega_ref" in first else "landing"


def comparison_figure(results: dict, title: str = "", T_p: float | None = None, *,
                      T_o: float | None = None, T_d: float | None = None,
                      touchdown_time: float | None = None, phase: str | None = None):
    """Several runs of one scenario (``{controller id: result}``), by phase.

    - descent: ``F - F_r``, and ``|F - F_r|``, ``|v - v_r|`` on log axes with the claims;
      T_o, T_p lines;
    - landing: ``F_p - F_s`` (30 N claim band, touchdown-instant marker) and ``x2_dot``,
      zoomed on the landing, with touchdown and touchdown + T_d lines (no T_p);
    - mission: both, the descent (up to touchdown) in the left column, the landing in the
      right.

    ``phase`` defaults to the results' (``F_s`` logged: landing or mission; with a
    descent reference too: mission); ``touchdown_time`` to each run's own
    (``find_touchdown``).
    """
    phase = _phase_of(results) if phase is None else phase
    runs = _runs(results)
    if phase == "descent":
        fig, axes = subplots(3, 1, figsize=(7.5, 7.5), sharex=True)
        descent_panels(axes[0], axes[1], axes[2], runs, T_p=T_p, T_o=T_o)
        axes[-1].set_xlabel("t [s]")
    else:
        t_td = min(_touchdown(r, touchdown_time) for _, _, r in runs)
        t_end = max(r.t[-1] for _, _, r in runs)
        if phase == "mission":
            fig, axes = subplots(2, 2, figsize=(12, 6.5), squeeze=False)
            axes[0, 0].sharex(axes[1, 0])
            descent_panels(None, axes[0, 0], axes[1, 0], runs, T_p=T_p, T_o=T_o, t_end=t_td)
            axes[1, 0].set_xlabel(f"t [s], the descent, up to touchdown at {_fmt_time(t_td)}")
            land = axes[:, 1]
        else:
            fig, land = subplots(2, 1, figsize=(7.5, 6), sharex=True)
        window = landing_window(t_td, T_d, t_end)
        plot_landing_force_error(land[0], runs, touchdown_time=touchdown_time, window=window)
        for label, style, r in runs:
            land[1].plot(r.t, r["x2_dot"], label=label, **style)
        land[1].set_ylabel("load velocity x2_dot [m/s]")
        finish_landing_axes(land, window, t_td, T_d)
        legend(land[0], loc="lower right")
        if phase == "mission":
            land[0].set_title("landing, zoomed", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def landing_figure(result, title: str = "", touchdown_time: float | None = None,
                   T_d: float | None = None):
    """A landing or mission run, zoomed on the landing (paper Figs. 8-9): ``F_p - F_s``
    (30 N claim band; the touchdown-instant sample marked apart), the two velocities, the
    load position and PAM length change, and the PAM pressure; touchdown and touchdown +
    T_d lines."""
    t = result.t
    t_td = _touchdown(result, touchdown_time)
    fig, axes = subplots(4, 1, figsize=(7.5, 9), sharex=True)
    window = landing_window(t_td, T_d, float(t[-1]))
    plot_landing_force_error(axes[0], _single(result), touchdown_time=t_td, window=window)
    axes[1].plot(t, result["x1_dot"], lw=1.2, color="C4", label="x1_dot (drum side)")
    axes[1].plot(t, result["x2_dot"], lw=1.2, ls="--", color="C0", label="x2_dot (load)")
    axes[1].set_ylabel("velocity [m/s]")
    axes[2].plot(t, 1e3 * result["x2"], lw=1.2, color="C0", label="x2 (load)")
    axes[2].plot(t, 1e3 * (result["x1"] - result["x2"]), lw=1.2, ls="--", color="C5",
                 label="x1 - x2 (PAM)")
    axes[2].set_ylabel("position [mm]")
    axes[3].plot(t, result["u"], lw=1.2, color="C2", label="u (PAM pressure)")
    axes[3].set_ylabel("PAM pressure u [bar]")
    finish_landing_axes(axes, window, t_td, T_d)
    for ax in axes:
        legend(ax, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
