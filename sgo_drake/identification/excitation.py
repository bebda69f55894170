"""Excitation logs for identification: the package's own plant, open loop, plus sensor noise.

:func:`excitation_log` builds a small open-loop Diagram from the rig's own LeafSystems
(:func:`sgo_drake.diagrams.plant.add_plant`, the ``full`` plant: ``MotorDrum``,
``PneumaticMuscle``, ``SuspendedLoad``, ``LandingSupport``), drives it with

- a reducer torque ``tau = r M g + A sin(phi(t))``, a linear chirp from ``f0`` to ``f1`` Hz
  (a Drake ``TrajectorySource`` of a ``PiecewisePolynomial``), which shakes the drum and
  makes the load swing on the PAM through its resonance (PAM length and rate vary);
- seeded random pressure steps (a zero-order-hold ``PiecewisePolynomial``) between
  ``u_lo`` and ``u_hi`` bar (the PAM force map's pressure dependence);

simulates it with Drake's ``Simulator``, logs ``t, x1, x1_dot, omega, x2, x2_dot, u, tau,
F_p`` (plus ``x_p = x_p0 + x1 - x2`` and ``x_p_dot``) and adds seeded Gaussian sensor noise of the
standard deviations in :data:`DEFAULT_NOISE`. ``kind="steps"`` keeps only the pressure
steps (constant torque), ``kind="chirp"`` only the chirp (constant pressure), ``kind="both"``
(default) both; ``kind="rest"`` neither (an unexciting log, for tests of the checks).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field

import numpy as np

#: Sensor noise standard deviations by column (SI units, u in bar).
DEFAULT_NOISE = {"x1": 2e-5, "x2": 2e-5, "x1_dot": 1e-4, "x2_dot": 1e-4, "omega": 1e-3,
                 "u": 2e-3, "tau": 0.05, "F_p": 0.5}

EXCITATION_KINDS = ("both", "chirp", "steps", "rest")

#: Columns written, in order.
LOG_COLUMNS = ("t", "x1", "x1_dot", "omega", "x2", "x2_dot", "x_p", "x_p_dot", "u", "tau",
               "F_p")


@dataclass
class ExcitationLog:
    """Logged signals (noisy), the clean ones, the units, and what made them."""

    signals: dict
    clean: dict
    units: dict
    info: dict = field(default_factory=dict)

    def write_csv(self, path) -> None:
        """``name [unit]`` header, one row per sample (like ``signals.csv``)."""
        names = list(self.signals)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([f"{n} [{self.units.get(n, '-')}]" for n in names])
            for row in np.column_stack([self.signals[n] for n in names]):
                w.writerow([repr(float(v)) for v in row])


def excitation_log(params=None, kind: str = "both", seed: int = 0, noise=None, *,
                   t_final: float = 10.0, sample_period: float = 2e-3, tau_amplitude: float = 8.0,
                   f0: float = 0.3, f1: float = 3.0, u_lo: float = 1.0, u_hi: float = 6.0,
                   u_const: float = 3.5, step_period: float = 0.2, h: float = 1.0,
                   accuracy: float = 1e-4
                   ) -> ExcitationLog:
    """Simulate the open-loop ``full`` plant under a torque chirp and pressure steps.

    ``noise``: dict column -> standard deviation (missing columns: :data:`DEFAULT_NOISE`;
    ``noise=0`` or ``{}`` with zeros for a clean log). The rig starts hanging at rest at
    height ``h`` at the first pressure (:func:`sgo_drake.diagrams.plant.hang_at_1g`).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (ConstantVectorSource, LogVectorOutput,
                                            Multiplexer, TrajectorySource)
    from pydrake.trajectories import PiecewisePolynomial

    from sgo_drake.diagrams.plant import add_plant, hang_at_1g, set_plant_state
    from sgo_drake.diagrams.signals import SIGNAL_UNITS
    from sgo_drake.params import SgoParams, check_choice

    params = SgoParams() if params is None else params
    check_choice("excitation kind", kind, EXCITATION_KINDS)
    if not (t_final > 0 and sample_period > 0 and t_final > 10 * sample_period):
        raise ValueError(f"t_final = {t_final!r}, sample_period = {sample_period!r}: need "
                         "t_final > 10 sample_period > 0")
    rng = np.random.default_rng(seed)
    rig = params.rig
    tau0 = rig.r * rig.M * rig.g + rig.drum_weight_torque

    # pressure: steps (zero-order hold) or constant
    n_steps = int(math.ceil(t_final / step_period)) + 1
    t_knots = np.arange(n_steps + 1) * step_period
    if kind in ("both", "steps"):
        levels = rng.uniform(u_lo, u_hi, n_steps + 1)
        levels[0] = u_const
    else:
        levels = np.full(n_steps + 1, u_const)
    u_traj = PiecewisePolynomial.ZeroOrderHold(t_knots, levels.reshape(1, -1))

    # torque: linear chirp, fine first-order hold samples
    tt = np.arange(0.0, t_final + 5 * sample_period, min(sample_period, 1e-3))
    if kind in ("both", "chirp"):
        k = (f1 - f0) / t_final
        ramp = np.minimum(tt / 0.3, 1.0)  # fade in: start from rest smoothly
        tau = tau0 + tau_amplitude * ramp * np.sin(2 * math.pi * (f0 * tt + 0.5 * k * tt**2))
    else:
        tau = np.full_like(tt, tau0)
    tau_traj = PiecewisePolynomial.FirstOrderHold(tt, tau.reshape(1, -1))

    builder = DiagramBuilder()
    plant = add_plant(builder, params, "full")
    u_src = builder.AddNamedSystem("pressure_steps", TrajectorySource(u_traj))
    tau_src = builder.AddNamedSystem("torque_chirp", TrajectorySource(tau_traj))
    zero = builder.AddNamedSystem("zero", ConstantVectorSource([0.0]))
    builder.Connect(u_src.get_output_port(), plant.inputs["pressure_command"])
    builder.Connect(tau_src.get_output_port(), plant.inputs["tau"])
    builder.Connect(zero.get_output_port(), plant.inputs["drum_disturbance"])
    builder.Connect(zero.get_output_port(), plant.inputs["load_disturbance"])
    names = ("x1", "x1_dot", "omega", "x2", "x2_dot", "u", "F_p")
    mux = builder.AddNamedSystem("mux", Multiplexer([1] * (len(names) + 1)))
    for i, n in enumerate(names):
        builder.Connect(plant.outputs[n], mux.get_input_port(i))
    builder.Connect(tau_src.get_output_port(), mux.get_input_port(len(names)))
    logger = LogVectorOutput(mux.get_output_port(), builder, sample_period)
    diagram = builder.Build()
    diagram.set_name("identification_excitation")

    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    set_plant_state(plant, ctx, hang_at_1g(params, h, float(levels[0])))
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    sim.Initialize()
    sim.AdvanceTo(t_final)
    log = logger.FindLog(ctx)
    data = log.data()
    clean = {"t": log.sample_times().copy()}
    for i, n in enumerate(names + ("tau",)):
        clean[n] = data[i].copy()
    pam = params.pam
    clean["x_p"] = pam.x_p0 + clean["x1"] - clean["x2"]
    clean["x_p_dot"] = clean["x1_dot"] - clean["x2_dot"]
    clean = {n: clean[n] for n in LOG_COLUMNS}

    sd = dict(DEFAULT_NOISE)
    if noise is not None:
        if isinstance(noise, (int, float)):
            sd = {n: float(noise) * s for n, s in DEFAULT_NOISE.items()}
        else:
            sd.update(noise)
    noisy = {"t": clean["t"].copy()}
    for n in LOG_COLUMNS[1:]:
        if n in ("x_p", "x_p_dot"):
            continue
        noisy[n] = clean[n] + rng.normal(0.0, sd.get(n, 0.0), clean[n].shape)
    noisy["x_p"] = pam.x_p0 + noisy["x1"] - noisy["x2"]
    noisy["x_p_dot"] = noisy["x1_dot"] - noisy["x2_dot"]
    noisy = {n: noisy[n] for n in LOG_COLUMNS}
    units = {n: SIGNAL_UNITS.get(n, "m/s" if n == "x_p_dot" else "-") for n in LOG_COLUMNS}
    info = {"kind": kind, "seed": seed, "noise": sd, "t_final": t_final,
            "sample_period": sample_period, "tau_amplitude": tau_amplitude,
            "chirp_hz": [f0, f1], "pressure_bar": [u_lo, u_hi]}
    return ExcitationLog(noisy, clean, units, info)
