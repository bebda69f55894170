"""Sine sweeps of the nonlinear closed loop, to check the linear frequency responses.

:func:`sine_sweep` drives the descent loop of
:func:`~sgo_drake.analysis.linear.analysis_loop` (the nonlinear Drake diagram: laws,
observer, saturation, sampled controllers) at one injection point with
``amplitude * sin(w t)`` (Drake's ``Sine``), simulates it at each frequency and fits the
steady-state response of one signal by least squares over an integer number of periods
after the transients::

    y(t) ~ alpha sin(w t) + beta cos(w t) + c0 + c1 (t - t_mid),   t in [t0, t0 + n 2 pi / w]
    H(j w) = (alpha + j beta) / amplitude

The fit is the continuous-time (Hann-weighted) least-squares problem ``G c = b``: the
moments ``b_i = integral v y phi_i dt`` are integrated by the simulator itself (a small
:class:`FourierProjector` system in the diagram), the Gram matrix ``G`` of the basis by
quadrature. Sampling the signal instead would bias the fit of a sampled controller's
staircase (samples at the update instants see left limits); the integral does not.

The scenario's own disturbance is switched off, so the drive is the only excitation; the
loop starts on its trajectory (descent start, ``w = 0``). :func:`compare` puts the fitted
responses next to a linear model. :func:`fit_sinusoid` fits sampled data the same way.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Demultiplexer, Sine

from sgo_drake.analysis.linear import INJECTIONS, analysis_loop
from sgo_drake.params import check_choice, DisturbanceParams


def _basis(t, w, t_mid):
    t = np.asarray(t, float)
    return np.stack([np.sin(w * t), np.cos(w * t), np.ones_like(t), t - t_mid])


def fit_sinusoid(t, y, w: float, trend: bool = True) -> tuple:
    """Least-squares fit of ``alpha sin(w t) + beta cos(w t) + c0 (+ c1 t)`` to samples.

    Returns ``(alpha + j beta, rms residual)``: the phasor of ``y`` relative to
    ``sin(w t)`` (magnitude the amplitude, angle the phase lead).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    X = _basis(t, w, t.mean())[: 4 if trend else 3].T
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    return complex(coef[0], coef[1]), float(np.sqrt(np.mean(resid ** 2)))


class FourierProjector(LeafSystem):
    """Integrates ``v(t) y phi_i`` over ``[t0, t1]``, ``phi = (sin w t, cos w t, 1, t - t_mid)``
    with the Hann weight ``v = sin^2(pi (t - t0) / (t1 - t0))``. Input ``y`` (any unit);
    state the 4 moments; float only.

    The weight vanishes at both ends, so switching the integrand on at ``t0`` inside an
    integrator step costs nothing (a hard window would, with a large constant part such
    as the descent torque), and the weighted least-squares fit stays exact for signals in
    the span of ``phi``.
    """

    def __init__(self, w: float, t0: float, t1: float):
        super().__init__()
        self.w, self.t0, self.t1 = float(w), float(t0), float(t1)
        self.t_mid = 0.5 * (t0 + t1)
        self.y_port = self.DeclareVectorInputPort("y", 1)
        self.DeclareContinuousState(4)

    def weight(self, t):
        return np.sin(np.pi * (np.asarray(t) - self.t0) / (self.t1 - self.t0)) ** 2

    def DoCalcTimeDerivatives(self, context, derivatives):
        t = context.get_time()
        out = np.zeros(4)
        if self.t0 <= t <= self.t1:
            out = self.weight(t) * self.y_port.Eval(context)[0] * _basis(t, self.w, self.t_mid)
        derivatives.get_mutable_vector().SetFromVector(out)

    def fit(self, context) -> np.ndarray:
        """Coefficients (alpha, beta, c0, c1) from the integrated moments."""
        b = context.get_continuous_state_vector().CopyToVector()
        tq = np.linspace(self.t0, self.t1, 20001)
        phi = _basis(tq, self.w, self.t_mid)
        G = np.trapezoid(self.weight(tq) * phi[:, None, :] * phi[None, :, :], tq, axis=2)
        return np.linalg.solve(G, b)


@dataclass
class SweepResult:
    """Fitted steady-state responses ``output / drive`` at ``freq`` (rad/s)."""

    controller: str
    plant: str
    drive: str
    output: str
    amplitude: float
    freq: np.ndarray
    response: np.ndarray  # complex, output per unit of drive
    info: list = field(default_factory=list)  # per frequency: window, wall time

    @property
    def magnitude_db(self) -> np.ndarray:
        return 20.0 * np.log10(np.abs(self.response))

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.angle(self.response))


def sine_sweep(params, scenario, controller: str = "pdtrc", plant: str = "reduced", *,
               frequencies=(12.0, 38.0, 120.0), drive: str = "d", output: str = "force_error",
               amplitude: float = 0.05, settle_time: float = 0.05, periods: int = 2,
               max_step: float = 1e-4, integration_scheme: str = "runge_kutta3",
               nominal=None, applied_torque: str = "plant") -> SweepResult:
    """Drive the nonlinear closed loop with small sinusoids and fit gain and phase.

    Args:
        params, scenario, controller, plant, nominal: the loop (as ``build_descent``).
        frequencies: drive frequencies [rad/s].
        drive: injection point (``d`` N m, ``d_load`` N, ``tau_in`` N m, ``n_omega`` rad/s).
        output: a signal of the loop (``force_error``, ``velocity_error``,
            ``omega_error``, ``tau``, ``d_hat``, ...; the probes of ``build_descent``'s
            taps).
        amplitude: drive amplitude (small: inside PdTRC's boundary layer and with the
            observer error |e| << eps_o, so that the loop is linear).
        settle_time: transient time before the fit window [s].
        periods: whole periods in the fit window.
        max_step, integration_scheme: fixed-step integration (no error control: the small
            response must not be lost in a tolerance meant for the large states).
    """
    check_choice("drive", drive, INJECTIONS)
    if not (isinstance(periods, int) and periods >= 1):
        raise ValueError(f"periods = {periods!r} is invalid: allowed values are integers >= 1")
    if not amplitude > 0:
        raise ValueError(f"amplitude = {amplitude!r} is invalid: allowed range is (0, inf)")
    scenario = dataclasses.replace(scenario, disturbance=DisturbanceParams(kind="none"))
    freqs = np.asarray(frequencies, float)
    from sgo_drake.diagrams.descent import build_descent

    base = build_descent(params, scenario, controller, plant, nominal=nominal, log_period=1.0)
    responses, info = [], []
    for w in freqs:
        period = 2.0 * math.pi / w
        t0 = max_step * round(settle_time / max_step)
        t1 = t0 + periods * period
        # the loop with its tap exported, inside an outer diagram: drive -> u, y -> fit
        loop = analysis_loop(base, inputs=[drive], outputs=[output],
                             applied_torque=applied_torque)
        outer = DiagramBuilder()
        inner = outer.AddSystem(loop.diagram)
        sine = outer.AddNamedSystem("drive", Sine(amplitude, float(w), 0.0, 1))
        outer.Connect(sine.get_output_port(0), inner.GetInputPort("u"))
        y = outer.AddNamedSystem("y_elements", Demultiplexer(2, 1))  # output, guard
        outer.Connect(inner.GetOutputPort("y"), y.get_input_port())
        proj = outer.AddNamedSystem("fourier_projector", FourierProjector(w, t0, t1))
        outer.Connect(y.get_output_port(0), proj.get_input_port(0))
        diagram = outer.Build()
        context = diagram.CreateDefaultContext()
        loop.initialize(context, fix_inputs=False)  # u is the drive's
        simulator = Simulator(diagram, context)
        ApplySimulatorConfig(SimulatorConfig(integration_scheme=integration_scheme,
                                             max_step_size=max_step, use_error_control=False),
                             simulator)
        start = time.perf_counter()
        simulator.Initialize()
        simulator.AdvanceTo(t1)
        wall = time.perf_counter() - start
        coef = proj.fit(diagram.GetSubsystemContext(proj, simulator.get_context()))
        if not np.all(np.isfinite(coef)):
            raise RuntimeError(f"sine_sweep: the run at w = {w:g} rad/s diverged")
        responses.append(complex(coef[0], coef[1]) / amplitude)
        info.append({"w": float(w), "t0": t0, "t1": t1, "wall_time_s": wall})
    return SweepResult(controller=controller, plant=plant, drive=drive, output=output,
                       amplitude=float(amplitude), freq=freqs, response=np.array(responses),
                       info=info)


def compare(sweep: SweepResult, model) -> dict:
    """The sweep against a model with ``frequency_response(freq, input, output)``
    (a LinearModel, or the OF-MPC's SampledDataModel), channel ``drive -> output``.

    Returns ``predicted`` (complex), ``magnitude_error_db`` (sweep minus model) and
    ``phase_error_deg`` (wrapped to (-180, 180]).
    """
    pred = np.asarray(model.frequency_response(sweep.freq, sweep.drive, sweep.output))
    mag_err = 20.0 * np.log10(np.abs(sweep.response) / np.abs(pred))
    ph_err = np.degrees(np.angle(sweep.response / pred))
    return {"predicted": pred, "magnitude_error_db": mag_err, "phase_error_deg": ph_err}


def sweep_figure(sweeps: dict, models: dict, freq=None, title: str = ""):
    """Sweeps (markers) over the linear predictions (lines); label -> SweepResult / model."""
    from sgo_drake.analysis.frequency import bode
    from sgo_drake.plotting import plt

    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True,
                                     constrained_layout=True)
    for label, sw in sweeps.items():
        model = models[label]
        w = np.geomspace(sw.freq.min() / 3, sw.freq.max() * 3, 300) if freq is None else freq
        mag, ph = bode(w, model.frequency_response(w, sw.drive, sw.output))
        line, = ax_m.semilogx(w, mag, lw=1.2, label=f"{label} linear")
        c = line.get_color()
        ax_p.semilogx(w, ph, lw=1.2, color=c)
        ax_m.semilogx(sw.freq, sw.magnitude_db, "o", color=c, mfc="none",
                      label=f"{label} sine sweep")
        ph_lin = np.interp(np.log(sw.freq), np.log(w), ph)
        ph_s = sw.phase_deg + 360.0 * np.round((ph_lin - sw.phase_deg) / 360.0)
        ax_p.semilogx(sw.freq, ph_s, "o", color=c, mfc="none")
        ax_m.set_ylabel(f"|{sw.output} / {sw.drive}| [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
