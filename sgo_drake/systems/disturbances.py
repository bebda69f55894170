"""Disturbance sources: drum torques d1, d2 (paper Section 4.1) and the irregular force on
the load (paper Section 5B).

The outputs depend on the context time only. ``np.sin`` / ``np.cos`` dispatch to the
scalar's own ``sin`` / ``cos`` for AutoDiffXd and symbolic Expression (checked on drake
1.51), so the same law serves float, AutoDiffXd and Expression contexts and the time
derivative of an AutoDiffXd time is carried through.
"""

import math
import numbers

import numpy as np
from pydrake.systems.framework import LeafSystem_

from sgo_drake.scalar import template_system

#: Drum torque disturbances as (amplitude [N m], frequency [Hz]) of sin(2 pi f t) terms.
DRUM_DISTURBANCES = {
    "none": (),
    "d1": ((1.0, 5.0),),                               # sin(10 pi t)
    "d2": ((1.0, 1.0), (0.5, 5.0), (0.3, 10.0)),       # sin(2pi t) + .5 sin(10pi t) + .3 sin(20pi t)
}
DRUM_DISTURBANCE_KINDS = tuple(DRUM_DISTURBANCES)

#: Lowest frequency of the irregular force [Hz] (components lie in (0.1, bandwidth]).
IRREGULAR_MIN_FREQUENCY = 0.1


# --------------------------------------------------------------------------------------
# Argument checks.


def _invalid(owner, name, value, allowed, unit=""):
    unit_text = f" {unit}" if unit else ""
    return ValueError(f"{owner} {name} = {value!r} is invalid: allowed range is "
                      f"{allowed}{unit_text}")


def _check_kind(owner, kind):
    if kind not in DRUM_DISTURBANCES:
        raise ValueError(f"{owner} kind = {kind!r} is invalid: allowed values are "
                         f"{', '.join(repr(k) for k in DRUM_DISTURBANCE_KINDS)}")


def _check_real(owner, name, value, allowed, ok, unit=""):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
            not math.isfinite(value) or not ok(value):
        raise _invalid(owner, name, value, allowed, unit)
    return float(value)


def _check_int(owner, name, value, allowed, ok):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not ok(value):
        raise _invalid(owner, name, value, allowed)
    return int(value)


def _check_scale(owner, scale):
    return _check_real(owner, "scale", scale, "[0, inf)", lambda v: v >= 0)


def _as_time(t):
    """Lists and tuples become float arrays; scalars of any type pass through."""
    return np.asarray(t, dtype=float) if isinstance(t, (list, tuple)) else t


# --------------------------------------------------------------------------------------
# Drum torque disturbances d1, d2.


def drum_disturbance(kind: str, t, scale: float = 1.0):
    """Drum torque d(t) [N m] of paper Section 4.1, times ``scale``.

    ``t`` may be a float, a numpy array (vectorised) or an AutoDiffXd / Expression scalar.
    """
    _check_kind("drum_disturbance", kind)
    t = _as_time(t)
    value = 0.0 * t  # zeros of t's shape and type (t may be a numpy array)
    for amplitude, f in DRUM_DISTURBANCES[kind]:
        value = value + amplitude * np.sin(2 * math.pi * f * t)
    return scale * value


def drum_disturbance_rate(kind: str, t, scale: float = 1.0):
    """Exact time derivative d_dot(t) [N m/s] of :func:`drum_disturbance`."""
    _check_kind("drum_disturbance_rate", kind)
    t = _as_time(t)
    value = 0.0 * t  # zeros of t's shape and type (t may be a numpy array)
    for amplitude, f in DRUM_DISTURBANCES[kind]:
        w = 2 * math.pi * f
        value = value + amplitude * w * np.cos(w * t)
    return scale * value


def max_rate(kind: str, scale: float = 1.0, step: float = 1e-5) -> float:
    """D = max |d_dot| [N m/s] on a grid of spacing ``step`` over one common period (1 s).

    This is the D of the observer's residual bound (docs/model.md R-6): 10 pi for d1,
    13 pi for d2 (both attained at t = 0, which is on the grid).
    """
    _check_kind("max_rate", kind)
    _check_scale("max_rate", scale)
    step = _check_real("max_rate", "step", step, "(0, 0.01] s", lambda v: 0 < v <= 0.01)
    n = int(round(1.0 / step))
    t = np.linspace(0.0, 1.0, n + 1)
    return float(np.max(np.abs(drum_disturbance_rate(kind, t, scale)), initial=0.0))


@template_system("DrumTorqueDisturbance_", __name__)
def DrumTorqueDisturbance_(T):
    class Impl(LeafSystem_[T]):
        """Torque disturbance d at the drum (paper Section 4.1), a source system::

            d1 = sin(10 pi t),   d2 = sin(2 pi t) + 0.5 sin(10 pi t) + 0.3 sin(20 pi t)

        times ``scale``; ``kind="none"`` gives 0.

        Args:
            kind: "none", "d1" or "d2".
            scale: non-negative factor on the disturbance.

        Output ports:
            disturbance (N m): d(t).
            disturbance_rate (N m/s): d_dot(t), the exact time derivative.
        """

        def _construct(self, kind: str = "none", scale: float = 1.0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            _check_kind("DrumTorqueDisturbance", kind)
            self.kind = kind
            self.scale = _check_scale("DrumTorqueDisturbance", scale)
            time_only = {self.time_ticket()}
            self.disturbance_port = self.DeclareVectorOutputPort(
                "disturbance", 1, self._calc_disturbance, time_only)
            self.disturbance_rate_port = self.DeclareVectorOutputPort(
                "disturbance_rate", 1, self._calc_disturbance_rate, time_only)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.kind, other.scale, converter=converter)

        def value(self, t):
            """d(t) [N m] (numpy-vectorised, or any scalar type)."""
            return drum_disturbance(self.kind, t, self.scale)

        def rate(self, t):
            """d_dot(t) [N m/s] (numpy-vectorised, or any scalar type)."""
            return drum_disturbance_rate(self.kind, t, self.scale)

        def max_rate(self) -> float:
            """max |d_dot| [N m/s] (see :func:`max_rate`)."""
            return max_rate(self.kind, self.scale)

        def _calc_disturbance(self, context, output):
            output.SetAtIndex(0, self.value(context.get_time()))

        def _calc_disturbance_rate(self, context, output):
            output.SetAtIndex(0, self.rate(context.get_time()))

    return Impl


DrumTorqueDisturbance = DrumTorqueDisturbance_[None]


# --------------------------------------------------------------------------------------
# Irregular force on the load.


def _irregular_components(peak, bandwidth_hz, seed, duration, n_components):
    """(amplitudes [N], frequencies [Hz], phases [rad], grid step [s]) of the force."""
    rng = np.random.default_rng(seed)
    # Uniform in (0.1, bandwidth]: bandwidth - U[0, bandwidth - 0.1).
    freqs = bandwidth_hz - rng.uniform(0.0, bandwidth_hz - IRREGULAR_MIN_FREQUENCY,
                                       n_components)
    phases = rng.uniform(0.0, 2 * math.pi, n_components)
    amplitudes = 1.0 - rng.uniform(0.0, 1.0, n_components)  # (0, 1]
    # At least 400 samples per period of the highest component (grid max within about
    # (pi/400)^2/2 = 3e-5 relative of the continuous max), never coarser than 1 ms.
    step = min(1e-3, 1.0 / (400.0 * float(np.max(freqs))))
    t = _grid(duration, step)
    raw = np.zeros_like(t)
    for a, f, p in zip(amplitudes, freqs, phases):
        raw += a * np.sin(2 * math.pi * f * t + p)
    raw_peak = float(np.max(np.abs(raw)))
    amplitudes = amplitudes * (peak / raw_peak) if raw_peak > 0 else amplitudes * 0.0
    return amplitudes, freqs, phases, step


def _grid(duration, step):
    n = max(1, int(math.ceil(duration / step)))
    return np.linspace(0.0, duration, n + 1)


@template_system("IrregularForceDisturbance_", __name__)
def IrregularForceDisturbance_(T):
    class Impl(LeafSystem_[T]):
        """Seeded band-limited irregular force on the load (paper Section 5B, "irregular
        disturbances with a peak amplitude of 20 N"), a source system::

            f(t) = sum_i a_i sin(2 pi f_i t + phi_i),   f_i in (0.1 Hz, bandwidth_hz]

        Frequencies, phases and relative amplitudes come from
        ``np.random.default_rng(seed)``; the amplitudes are scaled so that the maximum of
        |f| on the grid :meth:`grid` over [0, duration] equals ``peak`` exactly (the
        continuous maximum exceeds it by at most about 3e-5 relative). Smooth in t; defined
        for every t, the peak holds on [0, duration].

        Args:
            peak: peak |force| over [0, duration] [N], >= 0.
            bandwidth_hz: highest component frequency [Hz], > 0.1.
            seed: non-negative integer seed.
            duration: time span the peak refers to [s], > 0.
            n_components: number of sinusoids, >= 1.

        Output ports:
            disturbance (N): f(t), a force on the load (up positive).
        """

        def _construct(self, peak: float = 20.0, bandwidth_hz: float = 5.0, seed: int = 0,
                       duration: float = 10.0, n_components: int = 24, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            owner = "IrregularForceDisturbance"
            self.peak = _check_real(owner, "peak", peak, "[0, inf)", lambda v: v >= 0, "N")
            self.bandwidth_hz = _check_real(owner, "bandwidth_hz", bandwidth_hz,
                                            f"({IRREGULAR_MIN_FREQUENCY:g}, inf)",
                                            lambda v: v > IRREGULAR_MIN_FREQUENCY, "Hz")
            self.seed = _check_int(owner, "seed", seed, "integers >= 0", lambda v: v >= 0)
            self.duration = _check_real(owner, "duration", duration, "(0, inf)",
                                        lambda v: v > 0, "s")
            self.n_components = _check_int(owner, "n_components", n_components,
                                           "integers >= 1", lambda v: v >= 1)
            (self.amplitudes, self.frequencies, self.phases,
             self.grid_step) = _irregular_components(self.peak, self.bandwidth_hz, self.seed,
                                                     self.duration, self.n_components)
            self.disturbance_port = self.DeclareVectorOutputPort(
                "disturbance", 1, self._calc_disturbance, {self.time_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.peak, other.bandwidth_hz, other.seed, other.duration,
                            other.n_components, converter=converter)

        def grid(self):
            """The times [s] on which the peak is exactly ``peak``."""
            return _grid(self.duration, self.grid_step)

        def value(self, t):
            """f(t) [N] (numpy-vectorised, or any scalar type)."""
            t = _as_time(t)
            total = 0.0 * t  # zeros of t's shape and type
            for a, f, p in zip(self.amplitudes, self.frequencies, self.phases):
                total = total + float(a) * np.sin(2 * math.pi * float(f) * t + float(p))
            return total

        def rate(self, t):
            """f_dot(t) [N/s], the exact time derivative of :meth:`value`."""
            t = _as_time(t)
            total = 0.0 * t  # zeros of t's shape and type
            for a, f, p in zip(self.amplitudes, self.frequencies, self.phases):
                w = 2 * math.pi * float(f)
                total = total + float(a) * w * np.cos(w * t + float(p))
            return total

        def _calc_disturbance(self, context, output):
            output.SetAtIndex(0, self.value(context.get_time()))

    return Impl


IrregularForceDisturbance = IrregularForceDisturbance_[None]
