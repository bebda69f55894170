"""Loop analysis of the descent closed loops: L, S, T, margins, Bode and pole-zero figures.

The loop is broken at a named signal (:func:`~sgo_drake.analysis.linear.loop_transfer_model`;
for the descent the motor torque ``tau``): the exported input is the torque applied to the
plant, which also feeds the controllers' ``tau_applied`` inputs (the PdTDO's applied
torque, the FF-PID's anti-windup, the OF-MPC's observer), so those measurement paths stay
closed on the plant side; the return is the controller-side torque (law, saturation and
hold). With ``L = -d tau_return / d tau``::

    S = 1 / (1 + L)      (tau_in -> applied torque, the input sensitivity)
    T = L / (1 + L)

Definitions used by :func:`margins` (all crossovers are root-found with ``brentq`` on the
analytic response ``L(j w)``, or ``L(exp(j w h))`` for a discrete loop, not read off a
grid):

- gain crossover: ``|L| = 1``; phase margin ``PM = 180 + arg L`` (wrapped to (-180, 180]
  degrees) at the gain crossover with the smallest ``|PM|``; ``inf`` without one.
- phase crossover: ``Im L = 0`` with ``Re L < 0`` (for a discrete loop also the Nyquist
  frequency ``pi / h``, where ``L(-1)`` is real); gain margin ``GM = -20 log10 |L|`` (dB)
  at the phase crossover with ``|L|`` nearest 1; ``inf`` without one.
- peak sensitivity: ``max |S|`` over the frequency range (refined with a bounded scalar
  search); for a LinearModel also the limit ``1 / |1 + D|`` as ``w -> inf`` (continuous).
- bandwidth: the lowest frequency where ``|S|`` crosses -3 dB (``1/sqrt 2``) from below,
  i.e. up to which a disturbance at the loop input is attenuated by at least 3 dB.
- disturbance-rejection bandwidth (:class:`LoopAnalysis`): the same -3 dB crossing from
  below of ``|G_cl(j w) / G_plant(j w)|``, the drum disturbance ``d`` to the force error
  with control over the same without (torque held).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.optimize

from sgo_drake.analysis.linear import (LinearModel, plant_value, analysis_loop,
                                       check_linearizable, closed_loop_signals,
                                       continuous_states_by_path, linearize_closed_loop,
                                       linearize_plant, loop_transfer_model,
                                       ofmpc_sampled_data_model, snapshot)
from sgo_drake.output import JSON_ENCODING, dumps_json
from sgo_drake.plotting import controller_label, plt, save_figure  # bare Figures

__all__ = ["LoopAnalysis", "analyse_loop", "bode", "bode_figure", "comparison_figure",
           "crossing_from_below", "default_frequencies", "frequency_response", "margins",
           "pole_zero_figure", "save_figure", "write_loop_analysis"]

_SQRT_HALF = 1.0 / math.sqrt(2.0)


# --------------------------------------------------------------------------------------
# Responses.


def default_frequencies(dt: float = 0.0, w_min: float = 1e-1, w_max: float = 1e5,
                        n: int = 600) -> np.ndarray:
    """A log grid (rad/s), capped just below the Nyquist frequency pi/dt if dt > 0."""
    if dt > 0:
        w_max = min(w_max, math.pi / dt)
    return np.geomspace(w_min, w_max, n)


def frequency_response(model: LinearModel, freq, input=None, output=None) -> np.ndarray:
    """``model``'s response at ``freq`` (rad/s): ``H(j w)`` or ``H(exp(j w dt))``."""
    return model.frequency_response(freq, input, output)


def bode(freq, H):
    """(magnitude in dB, unwrapped phase in degrees) of a response sampled at ``freq``."""
    H = np.asarray(H, complex)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(H))
    return mag, np.degrees(np.unwrap(np.angle(H)))


def _response_function(L):
    """(callable w -> complex, upper frequency limit) for a LinearModel or a callable."""
    if isinstance(L, LinearModel):
        if L.B.shape[1] != 1 or L.C.shape[0] != 1:
            raise ValueError("margins: the loop model must be SISO")
        return L.transfer(), L.nyquist_rad_s
    if callable(L):
        def f(w):
            w_arr = np.atleast_1d(np.asarray(w, float))
            try:
                val = np.asarray(L(w_arr), complex)
                if val.shape != w_arr.shape:
                    raise ValueError
            except Exception:  # a scalar-only callable
                val = np.array([complex(L(float(x))) for x in w_arr])
            return val if np.ndim(w) else val[0]
        return f, math.inf
    return None, math.inf


def _roots(f, grid, values):
    """Roots of the real function f on ``grid`` where ``values = f(grid)`` changes sign."""
    roots = []
    for i in range(len(grid) - 1):
        a, b = values[i], values[i + 1]
        if a == 0.0:
            roots.append(grid[i])
        elif a * b < 0.0:
            if f is None:  # samples only: interpolate in log w
                la, lb = math.log(grid[i]), math.log(grid[i + 1])
                roots.append(math.exp(la + (lb - la) * a / (a - b)))
            else:
                roots.append(scipy.optimize.brentq(f, grid[i], grid[i + 1], xtol=1e-300,
                                                   rtol=4 * np.finfo(float).eps, maxiter=200))
    if values[-1] == 0.0:
        roots.append(grid[-1])
    return roots


def _grid(freq, f, w_cap):
    freq = np.asarray(freq, float)
    if freq.ndim != 1 or freq.size < 2 or np.any(freq <= 0) or np.any(np.diff(freq) <= 0):
        raise ValueError("freq must be an increasing 1-D array of positive frequencies (rad/s)")
    if f is None:
        return freq
    hi = min(freq[-1], w_cap)
    dense = np.geomspace(freq[0], hi, max(4000, 10 * freq.size))
    return np.union1d(freq[freq <= hi], dense)


def crossing_from_below(freq, H, level: float = _SQRT_HALF) -> float:
    """Lowest frequency where ``|H|`` rises through ``level`` (nan if it never does).

    ``H``: a callable ``w -> complex`` (root-found), a SISO LinearModel, or samples on
    ``freq`` (interpolated in log w).
    """
    f, cap = _response_function(H)
    grid = _grid(freq, f, cap)
    vals = np.asarray(f(grid) if f is not None else H, complex)
    q = np.log(np.abs(vals)) - math.log(level)
    for i in range(len(grid) - 1):
        if q[i] < 0.0 <= q[i + 1]:
            if q[i + 1] == 0.0:
                return float(grid[i + 1])
            if f is None:
                la, lb = math.log(grid[i]), math.log(grid[i + 1])
                return float(math.exp(la + (lb - la) * q[i] / (q[i] - q[i + 1])))
            return float(scipy.optimize.brentq(
                lambda w: math.log(abs(f(w))) - math.log(level), grid[i], grid[i + 1],
                xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=200))
    return math.nan


def _wrap_deg(x: float) -> float:
    y = math.fmod(x + 180.0, 360.0)
    if y <= 0.0:
        y += 360.0
    return y - 180.0


def margins(freq, L) -> dict:
    """Stability margins of the loop transfer ``L`` over the frequency range ``freq``.

    ``L``: a SISO :class:`LinearModel` (continuous or discrete), a callable ``w ->
    L(j w)`` (accurate: crossovers are root-found on it), or complex samples on ``freq``
    (crossovers interpolated in log w: grid accuracy only). Returns ``gain_margin_db``,
    ``phase_margin_deg``, ``gain_crossover_rad_s``, ``phase_crossover_rad_s``,
    ``peak_sensitivity``, ``bandwidth_rad_s`` and ``peak_sensitivity_rad_s`` (the
    definitions are in the module docstring; inf margins and nan crossovers where a
    crossover does not exist in the range).
    """
    f, cap = _response_function(L)
    grid = _grid(freq, f, cap)
    H = np.asarray(f(grid) if f is not None else L, complex)
    if H.shape != grid.shape:
        raise ValueError("margins: L samples must match freq")
    absH = np.abs(H)

    # gain crossovers, phase margin
    g = np.log(np.maximum(absH, 1e-300))  # |L| = 0 exactly: no crossing there
    gc = _roots(None if f is None else (lambda w: math.log(abs(f(w)))), grid, g)
    pm, w_gc = math.inf, math.nan
    for w in gc:
        val = f(w) if f is not None else np.interp(math.log(w), np.log(grid), H.real) + 1j * \
            np.interp(math.log(w), np.log(grid), H.imag)
        m = _wrap_deg(180.0 + math.degrees(math.atan2(val.imag, val.real)))
        if abs(m) < abs(pm):
            pm, w_gc = m, float(w)

    # phase crossovers (Im L = 0, Re L < 0), gain margin
    im = H.imag / np.where(absH > 0, absH, 1.0)
    pc = _roots(None if f is None else (lambda w: (lambda v: v.imag / abs(v))(f(w))), grid, im)
    if isinstance(L, LinearModel) and L.is_discrete and grid[-1] >= L.nyquist_rad_s * (1 - 1e-6):
        # a discrete loop is real at z = -1: a phase crossover there if it is negative
        if f(L.nyquist_rad_s).real < 0 and not any(abs(w - L.nyquist_rad_s) < 1e-9 * w
                                                   for w in pc):
            pc.append(L.nyquist_rad_s)
    gm, w_pc = math.inf, math.nan
    for w in pc:
        if f is not None:
            val = f(w)
        else:
            val = complex(np.interp(math.log(w), np.log(grid), H.real), 0.0)
        if val.real >= 0.0:
            continue
        m = -20.0 * math.log10(abs(val))
        if abs(m) < abs(gm):
            gm, w_pc = m, float(w)

    # peak sensitivity
    s_abs = 1.0 / np.abs(1.0 + H)
    i = int(np.argmax(s_abs))
    ms, w_ms = float(s_abs[i]), float(grid[i])
    if f is not None and 0 < i < len(grid) - 1:
        res = scipy.optimize.minimize_scalar(
            lambda lw: abs(1.0 + f(math.exp(lw))), bounds=(math.log(grid[i - 1]),
                                                           math.log(grid[i + 1])),
            method="bounded", options={"xatol": 1e-12})
        if res.success and 1.0 / res.fun > ms:
            ms, w_ms = float(1.0 / res.fun), float(math.exp(res.x))
    if isinstance(L, LinearModel) and not L.is_discrete:
        d = L.D[0, 0]
        if abs(1.0 + d) > 0 and 1.0 / abs(1.0 + d) > ms:
            ms, w_ms = 1.0 / abs(1.0 + d), math.inf

    def S(w):
        return 1.0 / (1.0 + f(w))

    bw = crossing_from_below(grid, S if f is not None else 1.0 / (1.0 + H))
    return {"gain_margin_db": gm, "phase_margin_deg": pm, "gain_crossover_rad_s": w_gc,
            "phase_crossover_rad_s": w_pc, "peak_sensitivity": ms, "bandwidth_rad_s": bw,
            "peak_sensitivity_rad_s": w_ms}


# --------------------------------------------------------------------------------------
# The loop analysis of one controller.


@dataclass
class LoopAnalysis:
    """Frequency-domain facts of one descent loop (see the module docstring).

    ``L``, ``S``, ``T``, ``d_to_force_error`` (N per N m), ``d_to_velocity_error``
    ((m/s) per N m) and ``plant_d_to_force_error`` (torque held) are sampled at ``freq``
    (rad/s); the models give the analytic responses. For the OF-MPC, ``L`` is the
    discrete loop ``L(exp(j w h))`` (exact at the sampled torque), ``closed_model`` the
    discrete closed loop (inputs held over a period) and the disturbance responses come
    from ``response_model``, the exact sampled-data response to a continuous ``d``.
    """

    controller: str
    plant: str
    break_signal: str
    freq: np.ndarray
    L: np.ndarray
    S: np.ndarray
    T: np.ndarray
    d_to_force_error: np.ndarray
    d_to_velocity_error: np.ndarray
    plant_d_to_force_error: np.ndarray
    margins: dict
    rejection_bandwidth_rad_s: float
    loop_model: LinearModel
    closed_model: LinearModel
    plant_model: LinearModel
    operating_time: float
    notes: list = field(default_factory=list)
    response_model: object = None  # closed_model, or the OF-MPC's SampledDataModel
    disturbance: str = "d"  # the input of the d_to_* responses (the landing: d_load)

    @property
    def dt(self) -> float:
        return self.loop_model.dt

    def summary(self) -> dict:
        """Margins plus the disturbance-rejection bandwidth, as plain floats."""
        out = {k: float(v) for k, v in self.margins.items()}
        out["disturbance_rejection_bandwidth_rad_s"] = float(self.rejection_bandwidth_rad_s)
        return out


#: Below this |L| everywhere on the grid, a loop transfer is zero to rounding.
ZERO_LOOP_GAIN = 1e-9


def loop_analysis(controller: str, plant: str, break_signal: str, freq, loop_model,
                  closed_model, plant_model, *, disturbance: str, velocity_output: str,
                  operating_time: float, response_model=None) -> LoopAnalysis:
    """The loop analysis of any phase from its three linear models: the loop transfer ``L``
    (``loop_model``, broken at ``break_signal``), the closed loop and the rig alone with
    its inputs held. ``S = 1 / (1 + L)``, ``T = L / (1 + L)``, the margins, the responses
    of ``force_error`` and ``velocity_output`` to ``disturbance`` (from ``response_model``,
    default the closed loop) and the rejection bandwidth, the -3 dB crossing from below of
    ``|closed / plant|``. An ``L`` below :data:`ZERO_LOOP_GAIN` on the whole grid is zero
    (rounding: no feedback passes the signal), and its note says so."""
    response_model = closed_model if response_model is None else response_model
    L = loop_model.frequency_response(freq)
    peak = float(np.max(np.abs(L)))
    if peak < ZERO_LOOP_GAIN:
        said = (f"|L| <= {peak:.3g} over the frequency range: no feedback passes "
                f"{break_signal!r} (its uses cancel), L = 0")
        loop_model = LinearModel(loop_model.A, loop_model.B, 0.0 * loop_model.C,
                                 0.0 * loop_model.D, loop_model.state_names, [break_signal],
                                 ["L"], loop_model.dt, [*loop_model.notes, said],
                                 loop_model.operating_point)
        L = np.zeros_like(L)
    g_cl = response_model.transfer("force_error", disturbance)
    g_ol = plant_model.transfer("force_error", disturbance)
    return LoopAnalysis(
        controller=controller, plant=plant, break_signal=break_signal, freq=freq, L=L,
        S=1.0 / (1.0 + L), T=L / (1.0 + L),
        d_to_force_error=response_model.frequency_response(freq, disturbance, "force_error"),
        d_to_velocity_error=response_model.frequency_response(freq, disturbance,
                                                              velocity_output),
        plant_d_to_force_error=plant_model.frequency_response(freq, disturbance,
                                                              "force_error"),
        margins=margins(freq, loop_model),
        rejection_bandwidth_rad_s=crossing_from_below(freq, lambda w: g_cl(w) / g_ol(w)),
        loop_model=loop_model, closed_model=closed_model, plant_model=plant_model,
        operating_time=float(operating_time), notes=list(loop_model.notes),
        response_model=response_model, disturbance=disturbance)


def analyse_loop(params, scenario, controller="pdtrc", plant: str = "reduced", *,
                 break_signal: str = "tau", t: float = 0.2, freq=None,
                 applied_torque: str = "plant", nominal=None) -> LoopAnalysis:
    """Linearise the descent loop at the snapshot ``t`` and compute its loop analysis.

    ``controller``: a descent kind's name or config, as :func:`build_descent` takes.
    Closed-loop model: inputs ``tau_in``, ``d``, ``d_load``; outputs ``omega_error``,
    ``velocity_error``, ``force_error``, ``tau`` (and ``d_hat``). Loop model: ``L``
    broken at ``break_signal``. The OF-MPC gives discrete models (``dt = h``).
    """
    # the snapshot runs the smoothed law too (PdTRC's strict law chatters in simulation)
    from sgo_drake.diagrams.descent import build_descent

    closed = analysis_loop(build_descent(params, scenario, controller, plant, nominal=nominal))
    if closed.controller != "ofmpc":  # refuse a sampled loop before simulating it
        check_linearizable(closed.diagram, closed.create_context())
    ctx = snapshot(closed, t)
    inputs, outputs = closed_loop_signals(closed.controller)
    cl_model = linearize_closed_loop(closed, ctx, inputs, outputs,
                                     applied_torque=applied_torque)
    loop_model = loop_transfer_model(closed, ctx, break_signal, applied_torque=applied_torque)
    state = continuous_states_by_path(closed.diagram, ctx)
    pm = linearize_plant(closed.params, scenario, plant, ["force_error", "velocity_error"],
                         state=state, tau=plant_value(closed, ctx, "tau"), t=ctx.get_time())
    if loop_model.is_discrete:  # the OF-MPC: exact sampled-data responses to continuous d
        response_model = ofmpc_sampled_data_model(
            closed.params, scenario, plant, nominal=closed.nominal,
            outputs=["force_error", "velocity_error", "tau"], applied_torque=applied_torque,
            closed_loop=closed, context=ctx)
    else:
        response_model = cl_model
    freq = default_frequencies(loop_model.dt) if freq is None else np.asarray(freq, float)
    return loop_analysis(controller, plant, break_signal, freq, loop_model, cl_model, pm,
                         disturbance="d", velocity_output="velocity_error",
                         operating_time=t, response_model=response_model)


# --------------------------------------------------------------------------------------
# Figures.


def _curves(freq, responses):
    for label, value in responses.items():
        if isinstance(value, tuple):
            yield label, np.asarray(value[0], float), np.asarray(value[1], complex)
        else:
            yield label, np.asarray(freq, float), np.asarray(value, complex)


def bode_figure(freq, responses: dict, title: str = "", margins: dict | None = None,
                ylabel: str = "magnitude [dB]"):
    """Bode magnitude and phase of several responses on one set of axes.

    ``responses``: label -> complex samples at ``freq``, or label -> ``(freq_i, H_i)``
    (e.g. one loop transfer per controller). ``margins`` (from :func:`margins`) marks the
    crossovers. Controller ids in the labels show as the paper's names (PdTRC, FF-PID,
    OF-MPC). Returns a matplotlib Figure (no pyplot, no backend change).
    """
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True,
                                     constrained_layout=True)
    for label, w, H in _curves(freq, responses):
        label = controller_label(label)
        mag, ph = bode(w, H)
        line, = ax_m.semilogx(w, mag, lw=1.3, label=label)
        ax_p.semilogx(w, ph, lw=1.3, color=line.get_color(), label=label)
    ax_m.axhline(0.0, color="k", lw=0.6)
    ax_m.axhline(-3.0, color="k", lw=0.5, ls=":")
    ax_p.axhline(-180.0, color="k", lw=0.6)
    if margins:
        wgc, wpc = margins.get("gain_crossover_rad_s"), margins.get("phase_crossover_rad_s")
        text = (f"GM {margins['gain_margin_db']:.3g} dB, PM {margins['phase_margin_deg']:.3g} "
                f"deg, |S|max {margins['peak_sensitivity']:.3g}, "
                f"bandwidth {margins['bandwidth_rad_s']:.4g} rad/s")
        for w_, ls in ((wgc, "--"), (wpc, "-.")):
            if w_ is not None and math.isfinite(w_):
                ax_m.axvline(w_, color="0.4", lw=0.8, ls=ls)
                ax_p.axvline(w_, color="0.4", lw=0.8, ls=ls)
        ax_m.set_title(text, fontsize=8)
    ax_m.set_ylabel(ylabel)
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def comparison_figure(analyses: dict, title: str = ""):
    """Controllers compared: |L| and arg L, |S| (and |T| dashed), and |d -> F - F_r| (the
    disturbance of the analyses: ``d``, or ``d_load`` for the landing).

    ``analyses``: label -> :class:`LoopAnalysis`.
    """
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    (a_l, a_s), (a_p, a_d) = axes
    for label, an in analyses.items():
        label = controller_label(label)
        w = an.freq
        mag, ph = bode(w, an.L)
        line, = a_l.semilogx(w, mag, lw=1.3, label=label)
        c = line.get_color()
        a_p.semilogx(w, ph, lw=1.3, color=c, label=label)
        a_s.semilogx(w, bode(w, an.S)[0], lw=1.3, color=c, label=f"{label} |S|")
        a_s.semilogx(w, bode(w, an.T)[0], lw=1.0, ls="--", color=c, label=f"{label} |T|")
        a_d.semilogx(w, bode(w, an.d_to_force_error)[0], lw=1.3, color=c, label=label)
    first = next(iter(analyses.values()))
    a_d.semilogx(first.freq, bode(first.freq, first.plant_d_to_force_error)[0], color="k",
                 lw=0.8, ls=":", label="plant, commands held")
    a_l.set_ylabel("|L| [dB]")
    a_p.set_ylabel("arg L [deg]")
    a_s.set_ylabel("|S|, |T| [dB]")
    unit = "N/N" if first.disturbance == "d_load" else "N/(N m)"
    a_d.set_ylabel(f"|F - F_r| / |{first.disturbance}| [dB re 1 {unit}]")
    for ax in axes.flat:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        ax.set_xlabel("frequency [rad/s]")
    a_l.axhline(0, color="k", lw=0.6)
    a_p.axhline(-180, color="k", lw=0.6)
    a_s.axhline(-3, color="k", lw=0.5, ls=":")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def pole_zero_figure(models: dict, title: str = "", input="d", output="force_error",
                     s_limit: float = 1e5):
    """Poles (x) of each model and zeros (o) of its ``input -> output`` channel.

    ``models``: label -> :class:`LinearModel`. Discrete models are drawn in the s-plane
    through ``s = ln(z) / dt`` (poles or zeros at z = 0 are left out); points beyond
    ``s_limit`` 1/s are left out.
    """
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    markers = ("x", "+", "1", "2", "3", "4")
    for k, (label, model) in enumerate(models.items()):
        label = controller_label(label)
        poles = model.s_poles()
        try:
            z = model.zeros(output if output in model.output_names else 0,
                            input if input in model.input_names else 0)
        except Exception:  # noqa: BLE001 (a degenerate channel: draw the poles only)
            z = np.zeros(0, complex)
        if model.is_discrete:
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.log(z.astype(complex)) / model.dt
        keep_p = np.isfinite(poles) & (np.abs(poles) < s_limit)
        keep_z = np.isfinite(z) & (np.abs(z) < s_limit)
        suffix = f" (z -> s, dt = {model.dt:g} s)" if model.is_discrete else ""
        pts = ax.plot(poles[keep_p].real, poles[keep_p].imag, markers[k % len(markers)],
                      ms=11 - 1.5 * (k % 4), mew=1.6,
                      label=f"{label} poles{suffix}")
        ax.plot(z[keep_z].real, z[keep_z].imag, "o", ms=9 - 1.5 * (k % 4), mfc="none",
                color=pts[0].get_color(), label=f"{label} zeros {input} -> {output}")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [1/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    if title:
        ax.set_title(title, fontsize=10)
    return fig


# --------------------------------------------------------------------------------------
# Files.

#: Keys of ``margins.json`` (the issue's contract), in order.
MARGIN_KEYS = ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s",
               "phase_crossover_rad_s", "peak_sensitivity", "bandwidth_rad_s")


def write_loop_analysis(analysis: LoopAnalysis, out_dir, info: dict, title: str = "") -> None:
    """Write ``closed_loop.npz``, ``loop.npz``, ``margins.json`` and ``bode.png``.

    Each npz holds A, B, C, D, state_names, input_names, output_names (and dt, 0 for
    continuous time, notes, the operating point); ``loop.npz`` is the loop transfer ``L``
    (``C (sI - A)^-1 B + D = L``). ``margins.json`` holds :data:`MARGIN_KEYS`,
    ``disturbance_rejection_bandwidth_rad_s`` and an ``info`` block (``info`` plus the
    definitions, the analysis notes and the ``encoding``), in the package's JSON convention
    (:func:`sgo_drake.output.json_value`): an infinite margin (no crossover) is the string
    ``"inf"``, an undefined value (the frequency of a crossover that does not exist) null.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    analysis.closed_model.to_npz(out / "closed_loop.npz")
    analysis.loop_model.to_npz(out / "loop.npz")
    m = analysis.margins
    doc = {k: float(m[k]) for k in MARGIN_KEYS}
    doc["disturbance_rejection_bandwidth_rad_s"] = float(analysis.rejection_bandwidth_rad_s)
    b = analysis.break_signal
    doc["info"] = dict(info, break_signal=b, dt_s=analysis.loop_model.dt,
                       operating_time_s=analysis.operating_time, encoding=JSON_ENCODING,
                       definitions={
        "loop": f"L = -d({b}_return)/d({b}): the wire is cut at {b}; the controllers' "
                "applied-signal inputs are fed from the plant side of the cut; S = 1/(1+L), "
                "T = L/(1+L)",
        "gain_margin_db": "-20 log10 |L| at the phase crossover nearest |L| = 1 "
                          "(\"inf\": no phase crossover)",
        "phase_margin_deg": "180 + arg L at the gain crossover with the smallest margin "
                            "(\"inf\": no gain crossover)",
        "gain_crossover_rad_s": "frequency of that gain crossover, |L| = 1 (null: none)",
        "phase_crossover_rad_s": "frequency of that phase crossover, Im L = 0 with Re L < 0 "
                                 "(null: none)",
        "peak_sensitivity": "max over the frequency range of |S| (>= 1: |S| -> 1 as "
                            "w -> inf for a strictly proper loop)",
        "bandwidth_rad_s": "lowest frequency where |S| crosses -3 dB (1/sqrt 2) from below "
                           "(null: |S| never below -3 dB)",
        "disturbance_rejection_bandwidth_rad_s":
            f"lowest frequency where |G_cl / G_plant| of the disturbance {analysis.disturbance} "
            "to the force error crosses -3 dB from below (G_plant: commands held; "
            "null: never)",
    }, notes=list(analysis.loop_model.notes))
    (out / "margins.json").write_text(dumps_json(doc) + "\n")
    fig = bode_figure(analysis.freq, {"L": analysis.L, "S": analysis.S, "T": analysis.T},
                      title=title, margins=m)
    save_figure(fig, out / "bode.png")
