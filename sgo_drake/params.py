"""Typed, validated parameters of the SGO rig and its controllers.

Every default is in the table of ``docs/model.md`` section 10; each field carries its unit and
source in ``dataclasses.field(metadata=...)`` (see :func:`parameter_table`). Derived
quantities (J, J_L, M, F_s, u0, K_a, K_b, K_c) are computed by properties and
:func:`operating_point`, never typed in.

All parameter classes are frozen dataclasses validated in ``__post_init__``: a bad value
raises ``ValueError`` naming the field, the value and the allowed range. YAML in and out
(:func:`load_yaml`, :func:`dump_yaml`) is one small converter between these dataclasses and
plain YAML data: the text is bounded and parsed, every key and scalar checked against the
field types, then the frozen dataclasses are built again (so their validation runs).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers
import re
import typing
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import SimulatorConfig

G_EARTH = 9.8  # m/s^2; the paper's value (367.5 N = 45 kg * 9.8 * 5/6)

#: Gravity targets by name: fraction of g (paper, Section 4.1).
GRAVITY_TARGETS = {"moon": 1.0 / 6.0, "mars": 0.38}

#: Largest seed: Drake's RandomGenerator takes a 32-bit seed (larger ones wrap silently).
SEED_MAX = 2**32 - 1


# --------------------------------------------------------------------------------------
# Field helpers: one place for unit, source and allowed range.


def _p(default, unit="", source="", doc="", lo=None, hi=None, lo_open=False,
       hi_open=False, choices=None):
    """A parameter field with unit, source and allowed range in its metadata."""
    meta = dict(unit=unit, source=source, doc=doc, lo=lo, hi=hi, lo_open=lo_open,
                hi_open=hi_open, choices=choices)
    return field(default=default, metadata=meta)


def _num_text(v) -> str:
    return str(v) if isinstance(v, int) else f"{v:g}"


def range_text(meta) -> str:
    if meta["choices"] is not None:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta["lo"], meta["hi"]
    left = "-inf" if lo is None else _num_text(lo)
    right = "inf" if hi is None else _num_text(hi)
    lb = "(" if (lo is None or meta["lo_open"]) else "["
    rb = ")" if (hi is None or meta["hi_open"]) else "]"
    return f"{lb}{left}, {right}{rb}"


class ParameterTypeError(TypeError, ValueError):
    """A field holds a value of the wrong kind (e.g. ``SgoParams.rig = None``).

    A TypeError, and also a ValueError so that callers reporting bad input by catching
    ValueError (the CLI) give it one line like any other bad value.
    """


def short_repr(value, limit: int = 80) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _fail(cls_name, name, value, allowed, unit=""):
    unit_text = f" {unit}" if unit and unit != "-" else ""
    raise ValueError(f"{cls_name}.{name} = {short_repr(value)} is invalid: allowed range is "
                     f"{allowed}{unit_text}")


def _fail_type(cls_name, name, value, expected):
    article = "an" if expected.__name__[:1] in "AEIOU" else "a"
    raise ParameterTypeError(
        f"{cls_name}.{name} = {short_repr(value)} is invalid: expected {article} "
        f"{expected.__name__}, got {type(value).__name__}")


def _check_divisor(cls_name, name, formula, compute, inputs, unit="", why=""):
    """Raise ValueError unless the derived quantity ``name`` is finite and > 0.

    For quantities a law divides by (or that must stay finite): ``compute()`` gives the
    value; ``inputs`` lists the fields it is made of, for the message.
    """
    try:
        value = compute()
        value_text = f"{value:g}" + (f" {unit}" if unit else "")
    except (ZeroDivisionError, OverflowError) as err:
        value, value_text = math.nan, ("undefined (overflow)" if isinstance(err, OverflowError)
                                       else "undefined (division by zero)")
    if not (math.isfinite(value) and value > 0):
        unit_text = f" {unit}" if unit else ""
        why_text = f"; {why}" if why else ""
        raise ValueError(f"{cls_name}.{name} = {formula} = {value_text} is invalid: "
                         f"allowed range is a finite number in (0, inf){unit_text} "
                         f"(from {inputs}){why_text}")


def check_choice(name: str, value, allowed) -> None:
    """Raise ValueError naming ``name``, ``value`` and the allowed values if not allowed."""
    allowed = list(allowed)
    if value not in allowed:
        raise ValueError(f"{name} = {value!r} is invalid: allowed values are "
                         f"{', '.join(str(a) for a in allowed)}")


def _is_real(value) -> bool:
    """A real number (int, float, numpy scalars, Fraction), but not a bool / numpy.bool_."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _coerce_number(cls_name, name, value, kind, meta):
    """``value`` as a Python ``kind`` (float or int), or ValueError naming the field."""
    ranged = meta["lo"] is not None or meta["hi"] is not None
    wanted = ("an integer" if kind is int else "a finite number") + \
        (" in " + range_text(meta) if ranged else "")
    if not _is_real(value):
        _fail(cls_name, name, value, wanted, meta["unit"])
    if kind is int and isinstance(value, numbers.Integral):
        return int(value)
    try:
        as_float = float(value)
    except (OverflowError, TypeError, ValueError):
        as_float = math.nan
    if not math.isfinite(as_float):
        _fail(cls_name, name, value, wanted, meta["unit"])
    if kind is int:
        if not as_float.is_integer():
            _fail(cls_name, name, value, wanted + " (no fractional part)", meta["unit"])
        return int(as_float)
    return as_float


def _validate_fields(obj) -> None:
    """Check every field's type and range; store numbers as the declared Python type.

    A dataclass-typed field (and ``SimulatorConfig``) must hold an instance of its class
    (else :class:`ParameterTypeError`). A float field takes any real number (numpy scalars
    included, bools excluded) and stores a Python float; an int field takes an integral
    real number and stores a Python int; bool and str fields store Python bool / str. The
    classes are frozen, so the converted value is set with ``object.__setattr__``.
    """
    cls_name = type(obj).__name__
    hints = _field_types(type(obj))
    for f in dataclasses.fields(obj):
        expected = hints.get(f.name)
        value = getattr(obj, f.name)
        if _is_dataclass_type(expected) or expected is SimulatorConfig:
            if not isinstance(value, expected):
                _fail_type(cls_name, f.name, value, expected)
            continue
        meta = f.metadata
        if not meta:
            continue
        original = value
        if expected is bool:
            if not isinstance(value, (bool, np.bool_)):
                _fail(cls_name, f.name, value, range_text(meta))
            value = bool(value)
        elif expected is str:
            if not isinstance(value, str):
                _fail(cls_name, f.name, value, range_text(meta))
            value = str(value)
        elif expected in (float, int):
            value = _coerce_number(cls_name, f.name, value, expected, meta)
        if type(value) is not type(original):
            object.__setattr__(obj, f.name, value)
        if meta.get("choices") is not None:
            if value not in meta["choices"]:
                _fail(cls_name, f.name, value, range_text(meta))
            continue
        lo, hi = meta["lo"], meta["hi"]
        bad = (lo is not None and (value < lo or (meta["lo_open"] and value == lo))) or \
              (hi is not None and (value > hi or (meta["hi_open"] and value == hi)))
        if bad:
            _fail(cls_name, f.name, value, range_text(meta), meta["unit"])


class _Validated:
    def __post_init__(self):
        _validate_fields(self)
        self._check_relations()

    def _check_relations(self) -> None:
        """Cross-field checks; overridden where needed."""


# --------------------------------------------------------------------------------------
# Physical parameters.


@dataclass(frozen=True)
class RigParams(_Validated):
    """Motor, reducer, drum and suspended masses (paper eqs. 1-9)."""

    g: float = _p(G_EARTH, "m/s^2", "paper", "Earth gravity", lo=0, lo_open=True)
    R: float = _p(0.08, "m", "paper", "drum radius at the reducer output", lo=0, lo_open=True)
    r: float = _p(0.08, "m", "R-1", "torque arm of the cable force (r = R is energy consistent)",
                  lo=0, lo_open=True)
    J_m: float = _p(1.095e-2, "kg m^2", "paper", "motor rotor inertia", lo=0)
    J_r: float = _p(2.259e-3, "kg m^2", "paper", "reducer input shaft inertia", lo=0)
    n: float = _p(4.0, "-", "assumed", "gear reduction ratio (tau = n tau_m)", lo=0, lo_open=True)
    c_r: float = _p(0.05, "N m s/rad", "assumed", "viscous friction at the reducer output", lo=0)
    m_c: float = _p(0.5, "kg", "assumed", "cable mass", lo=0)
    m_p: float = _p(0.5, "kg", "assumed", "PAM mass", lo=0)
    m_l: float = _p(45.0, "kg", "paper", "load mass", lo=0, lo_open=True)
    m_s: float = _p(0.0, "kg", "assumed", "support-side mass moving with the load", lo=0)
    include_cable_weight: bool = _p(False, "-", "R-3",
                                    "add the weight of m_c + m_p on the drum", choices=(False, True))

    @property
    def M(self) -> float:
        """Suspended mass m_l + m_s [kg] (paper eq. 9)."""
        return self.m_l + self.m_s

    @property
    def J_L(self) -> float:
        """Drum-side inertia (J_r + J_m) n^2 + (m_c + m_p) r R [kg m^2] (paper eq. 8)."""
        return (self.J_r + self.J_m) * self.n**2 + (self.m_c + self.m_p) * self.r * self.R

    @property
    def J(self) -> float:
        """Reduced descent inertia, load lumped in [kg m^2] (paper eq. 7)."""
        return self.J_L + self.M * self.r * self.R

    @property
    def drum_weight_torque(self) -> float:
        """Torque of the cable and PAM weight at the drum, if included [N m] (R-3)."""
        return (self.m_c + self.m_p) * self.g * self.r if self.include_cable_weight else 0.0

    def _check_relations(self) -> None:
        # the drum equations divide by J_L (full plant, eq. 8) and J (reduced, eq. 7)
        _check_divisor("RigParams", "J_L", "(J_r + J_m) n^2 + (m_c + m_p) r R", lambda: self.J_L,
                       f"J_r = {self.J_r:g}, J_m = {self.J_m:g}, n = {self.n:g}, "
                       f"m_c = {self.m_c:g}, m_p = {self.m_p:g}, r = {self.r:g}, "
                       f"R = {self.R:g}", "kg m^2",
                       "the drum equation (8) divides by J_L" + (
                           ": make J_r + J_m or m_c + m_p positive"
                           if self.J_r + self.J_m == 0 and self.m_c + self.m_p == 0 else ""))
        _check_divisor("RigParams", "J", "J_L + (m_l + m_s) r R", lambda: self.J,
                       f"J_L = {self.J_L:g}, m_l = {self.m_l:g}, m_s = {self.m_s:g}, "
                       f"r = {self.r:g}, R = {self.R:g}", "kg m^2",
                       "the reduced model (7) divides by J")


@dataclass(frozen=True)
class PamParams(_Validated):
    """Pneumatic artificial muscle force map f_y (paper eq. 10), Festo DMSP-20 fit."""

    x_p0: float = _p(0.25, "m", "paper", "PAM length at the operating point", lo=0, lo_open=True)
    rest_length: float = _p(0.27, "m", "assumed", "PAM rest length", lo=0, lo_open=True)
    f1: float = _p(18554.35, "N", "DMSP-20 fit", "static force, constant part")
    f2: float = _p(-947.186, "N/bar", "DMSP-20 fit", "static force, pressure part")
    k11: float = _p(-155149.6, "N/m", "DMSP-20 fit", "linear stiffness, constant part")
    k12: float = _p(5708.527, "N/(m bar)", "DMSP-20 fit", "linear stiffness, pressure part")
    k21: float = _p(318456.3, "N/m^2", "DMSP-20 fit", "quadratic stiffness, constant part")
    k22: float = _p(-4557.868, "N/(m^2 bar)", "DMSP-20 fit", "quadratic stiffness, pressure part")
    b11: float = _p(200.0, "N s/m", "assumed", "linear damping, constant part", lo=0)
    b12: float = _p(110.0, "N s/(m bar)", "assumed", "linear damping, pressure part", lo=0)
    b21: float = _p(0.0, "N s^2/m^2", "assumed (R-19)", "quadratic damping, constant part")
    b22: float = _p(0.0, "N s^2/(m^2 bar)", "assumed (R-19)", "quadratic damping, pressure part")
    valid_length_min: float = _p(0.235, "m", "DMSP-20 fit", "shortest length the fit is valid for",
                                 lo=0, lo_open=True)
    valid_length_max: float = _p(0.27, "m", "DMSP-20 fit", "longest length the fit is valid for",
                                 lo=0, lo_open=True)
    pressure_time_constant: float = _p(0.0, "s", "assumed",
                                       "first-order valve lag T_u (0: ideal pressure)", lo=0)

    def _check_relations(self) -> None:
        if not self.valid_length_min < self.valid_length_max:
            _fail("PamParams", "valid_length_max", self.valid_length_max,
                  f"({self.valid_length_min:g}, inf) (above valid_length_min)", "m")
        if not self.valid_length_min <= self.x_p0 <= self.valid_length_max:
            _fail("PamParams", "x_p0", self.x_p0,
                  f"[{self.valid_length_min:g}, {self.valid_length_max:g}] (the fit's valid range)",
                  "m")

    def force_unclamped(self, x_p, x_p_dot, u):
        """f_y(x_p, x_p_dot, u) of paper eq. (10) [N]; any scalar type."""
        return ((self.f1 + self.f2 * u)
                + (self.b11 + self.b12 * u) * x_p_dot + (self.b21 + self.b22 * u) * x_p_dot**2
                + (self.k11 + self.k12 * u) * x_p + (self.k21 + self.k22 * u) * x_p**2)

    def static_gain(self, x_p):
        """df_y/du at x_p_dot = 0 [N/bar] (K_c of paper eq. 11, R-12)."""
        return self.f2 + self.k12 * x_p + self.k22 * x_p**2

    def pressure_for_force(self, force, x_p=None):
        """Pressure u [bar] with f_y(x_p, 0, u) = force; x_p defaults to x_p0."""
        x_p = self.x_p0 if x_p is None else x_p
        return (force - self.f1 - self.k11 * x_p - self.k21 * x_p**2) / self.static_gain(x_p)


@dataclass(frozen=True)
class SupportParams(_Validated):
    """One-sided elastic landing support (spring-damper that never pulls)."""

    k_l: float = _p(15000.0, "N/m", "assumed", "support stiffness", lo=0)
    c_l: float = _p(1650.0, "N s/m", "assumed", "support damping", lo=0)


@dataclass(frozen=True)
class ActuatorLimits(_Validated):
    """Torque and pressure limits."""

    tau_min: float = _p(0.0, "N m", "paper (tau_min > 0 note)", "lowest reducer torque")
    tau_max: float = _p(240.0, "N m", "assumed (motor 60 N m peak, n = 4)", "highest reducer torque")
    u_min: float = _p(0.0, "bar", "R-18", "lowest PAM gauge pressure", lo=0)
    u_max: float = _p(6.0, "bar", "Festo DMSP limit (R-18)", "highest PAM gauge pressure",
                      lo=0, lo_open=True)

    def _check_relations(self) -> None:
        if not self.tau_min < self.tau_max:
            _fail("ActuatorLimits", "tau_max", self.tau_max, f"({self.tau_min:g}, inf)", "N m")
        if not self.u_min < self.u_max:
            _fail("ActuatorLimits", "u_max", self.u_max, f"({self.u_min:g}, inf)", "bar")


@dataclass(frozen=True)
class ObserverParams(_Validated):
    """Predefined-time disturbance observer (paper eq. 15)."""

    T_o: float = _p(0.02, "s", "paper", "predefined convergence time", lo=0, lo_open=True)
    delta_o: float = _p(0.5, "-", "paper", "tuning exponent", lo=0, hi=1, lo_open=True, hi_open=True)
    eps_o: float = _p(0.4, "-", "assumed (matches Fig. 3)", "regularisation constant",
                      lo=0, hi=1, lo_open=True, hi_open=True)
    gain_form: str = _p("literal", "-", "R-5", "constant gain (literal) or tangent-type gain",
                        choices=("literal", "tangent"))

    @property
    def gain(self) -> float:
        """G = pi / (2 delta_o T_o) (1/eps_o + eps_o) [N m/s] (paper eq. 15)."""
        return math.pi / (2 * self.delta_o * self.T_o) * (1 / self.eps_o + self.eps_o)

    def _check_relations(self) -> None:
        # the law divides by 2 delta_o T_o and eps_o; its linear pole is at most G / eps_o
        inputs = f"T_o = {self.T_o:g}, delta_o = {self.delta_o:g}, eps_o = {self.eps_o:g}"
        _check_divisor("ObserverParams", "gain", "pi / (2 delta_o T_o) (1/eps_o + eps_o)",
                       lambda: self.gain, inputs, "N m/s")
        _check_divisor("ObserverParams", "gain / eps_o", "G / eps_o (the linear pole bound)",
                       lambda: self.gain / self.eps_o, inputs, "1/s")


@dataclass(frozen=True)
class DescentControllerParams(_Validated):
    """Predefined-time robust controller for the descent (paper eqs. 20, 22)."""

    T_p: float = _p(0.05, "s", "paper", "predefined convergence time", lo=0, lo_open=True)
    delta: float = _p(0.5, "-", "paper", "PdT exponent", lo=0, hi=1, lo_open=True, hi_open=True)
    alpha: float = _p(0.9, "-", "paper", "PdT weight alpha", lo=0, lo_open=True)
    beta: float = _p(0.9, "-", "paper", "PdT weight beta", lo=0, lo_open=True)
    k: float = _p(20.0, "N m", "paper", "robust switching gain", lo=0)
    eta_bl: float = _p(0.1, "rad/s", "paper (R-9)", "boundary-layer half width", lo=0, lo_open=True)
    lam: float = _p(0.4, "kg m^2", "paper (R-7)", "convergence shaping factor lambda",
                    lo=0, lo_open=True)
    law: str = _p("boundary_layer", "-", "R-8", "eq. 22 (boundary_layer) or eq. 20 (strict)",
                  choices=("boundary_layer", "strict"))

    @property
    def c_p(self) -> float:
        """pi / (delta T_p sqrt(alpha beta)) [1/s]."""
        return math.pi / (self.delta * self.T_p * math.sqrt(self.alpha * self.beta))

    def _check_relations(self) -> None:
        # the law divides by delta T_p sqrt(alpha beta) and by eta_bl (eq. 22)
        inputs = (f"T_p = {self.T_p:g}, delta = {self.delta:g}, alpha = {self.alpha:g}, "
                  f"beta = {self.beta:g}")
        _check_divisor("DescentControllerParams", "c_p", "pi / (delta T_p sqrt(alpha beta))",
                       lambda: self.c_p, inputs, "1/s")

        def layer_gain():
            dl, eta = self.delta, self.eta_bl
            a = self.alpha * self.lam ** (1.0 - dl / 2.0)
            b = self.beta * self.lam ** (1.0 + dl / 2.0)
            return self.c_p * (a * eta ** (-dl) + b * eta ** dl) + self.k / eta

        _check_divisor("DescentControllerParams", "K_bl",
                       "c_p (alpha lam^(1-delta/2) eta_bl^-delta + beta lam^(1+delta/2) "
                       "eta_bl^delta) + k / eta_bl", layer_gain,
                       f"{inputs}, lam = {self.lam:g}, eta_bl = {self.eta_bl:g}, k = {self.k:g}",
                       "N m s/rad", "the boundary-layer gain of eq. 22")


@dataclass(frozen=True)
class LandingControllerParams(_Validated):
    """Impedance law for the motor (eqs. 24-26), PdT sliding mode for the PAM (eqs. 27-29)."""

    k_p: float = _p(2500.0, "1/s^2", "assumed (overdamped, 50 rad/s)", "impedance stiffness", lo=0)
    k_v: float = _p(110.0, "1/s", "assumed (overdamped, 50 rad/s)", "impedance damping", lo=0)
    gamma: float = _p(10.0, "1/s", "R-15", "sliding-surface slope", lo=0, lo_open=True)
    eta_L: float = _p(0.4, "-", "R-15", "PdT exponent of law (29)", lo=0, hi=1, lo_open=True,
                      hi_open=True)
    alpha: float = _p(0.9, "-", "paper", "PdT weight alpha", lo=0, lo_open=True)
    beta: float = _p(0.9, "-", "paper", "PdT weight beta", lo=0, lo_open=True)
    T_d: float = _p(0.6, "s", "assumed (R-15)", "predefined convergence time", lo=0, lo_open=True)
    shifted_surface: bool = _p(True, "-", "R-14", "slide to the static sag x2_star, not 0",
                               choices=(False, True))
    boundary_layer: float = _p(0.0, "m/s", "assumed (R-8 analogue)",
                               "boundary layer phi of law (29) in s2; 0: the paper's law", lo=0)

    def _check_relations(self) -> None:
        # law (29) divides by eta_L T_d sqrt(alpha beta)
        _check_divisor("LandingControllerParams", "c_L", "pi / (eta_L T_d sqrt(alpha beta))",
                       lambda: math.pi / (self.eta_L * self.T_d
                                          * math.sqrt(self.alpha * self.beta)),
                       f"eta_L = {self.eta_L:g}, T_d = {self.T_d:g}, alpha = {self.alpha:g}, "
                       f"beta = {self.beta:g}", "1/s")


@dataclass(frozen=True)
class SensorParams(_Validated):
    """How the controllers see the rig: sampling, noise, the acceleration signal."""

    sample_period: float = _p(0.0, "s", "assumed", "controller period (0: continuous)", lo=0)
    omega_noise_std: float = _p(0.0, "rad/s", "assumed", "white noise on omega", lo=0)
    force_noise_std: float = _p(0.0, "N", "assumed", "white noise on the load-cell force", lo=0)
    noise_seed: int = _p(0, "-", "assumed", "seed of the measurement noise", lo=0,
                         hi=SEED_MAX)
    acceleration_source: str = _p("plant", "-", "assumed",
                                  "omega_dot from the plant or a filtered derivative",
                                  choices=("plant", "filtered"))
    derivative_time_constant: float = _p(1e-3, "s", "assumed",
                                         "time constant of the filtered derivative",
                                         lo=0, lo_open=True)
    saturate_torque: bool = _p(True, "-", "assumed", "clip the torque to ActuatorLimits",
                               choices=(False, True))


# Baselines of the paper (Section 4): FF-PID [46] and OF-MPC [39]. "Tuned honestly":
# every default follows a stated rule, not a value picked to make a baseline look weak.

#: Rules of :func:`sgo_drake.systems.ff_pid_controller.ffpid_gains`.
FFPID_GAIN_RULES = ("double_pole", "pdtrc_poles", "manual")

#: QP solvers of the OF-MPC (Drake's ``ClarabelSolver`` and ``OsqpSolver``).
MPC_SOLVERS = ("clarabel", "osqp")

#: State observers of the OF-MPC.
MPC_OBSERVERS = ("kalman", "luenberger")


@dataclass(frozen=True)
class FfPidParams(_Validated):
    """Feedforward PID on the drum-speed error (the paper's FF-PID baseline [46]).

    ``rule`` picks the gains (``ffpid_gains``): ``double_pole`` places both roots of the
    PI error dynamics ``J s^2 + (c_r + K_p) s + K_i`` at ``-bandwidth_scale * p_bl``, where
    ``p_bl = (K_bl + c_r) / J`` (about 815.8 1/s) is the PdTRC boundary-layer pole;
    ``pdtrc_poles`` places them at ``-p_bl`` and ``-p_o`` (the PdTDO linear pole, about
    1139 1/s), i.e. the same linear closed loop as PdTRC + PdTDO; ``manual`` uses ``kp``,
    ``ki``, ``kd``. The rules give ``K_d = 0``: the error dynamics of the reduced model are
    of first order in ``w``, so the PI places both closed-loop roots and a derivative term
    would only act on the acceleration (see the controller's docstring).
    """

    rule: str = _p("double_pole", "-", "assumed (bandwidth of PdTRC's boundary layer)",
                   "gain rule", choices=FFPID_GAIN_RULES)
    bandwidth_scale: float = _p(1.0, "-", "assumed", "multiplies the placed pole(s)",
                                lo=0, lo_open=True)
    kp: float = _p(0.0, "N m s/rad", "assumed", "proportional gain (rule manual)", lo=0)
    ki: float = _p(0.0, "N m/rad", "assumed", "integral gain (rule manual)", lo=0)
    kd: float = _p(0.0, "N m s^2/rad", "assumed", "derivative gain (rule manual)", lo=0)
    derivative_time_constant: float = _p(1e-3, "s", "assumed",
                                         "filter T_f of the derivative term (used if kd > 0)",
                                         lo=0, lo_open=True)
    anti_windup: str = _p("back_calculation", "-", "assumed",
                          "integrator anti-windup at the torque limits",
                          choices=("back_calculation", "none"))
    tracking_time_ratio: float = _p(1.0, "-", "assumed (T_t = T_i, Astrom-Hagglund)",
                                    "back-calculation time T_t as a multiple of T_i = K_p/K_i",
                                    lo=0, lo_open=True)

    def _check_relations(self) -> None:
        # back-calculation divides by K_i T_t, T_t = tracking_time_ratio K_p / K_i
        if self.rule == "manual" and self.anti_windup == "back_calculation" and \
                self.ki > 0 and not self.kp > 0:
            _fail("FfPidParams", "kp", self.kp,
                  "(0, inf) N m s/rad with rule = 'manual', ki > 0 and anti_windup = "
                  "'back_calculation' (the tracking time T_t = tracking_time_ratio kp / ki "
                  "would be 0): set kp (before ki, with --set) or anti_windup = 'none'")


@dataclass(frozen=True)
class OfMpcParams(_Validated):
    """Output-feedback linear MPC (the paper's OF-MPC baseline [39]).

    Model: the reduced descent model (paper eq. 7) discretised with a zero-order hold at
    ``period``, augmented with a constant drum-torque disturbance. Cost over ``horizon``
    steps: ``tracking_weight * (omega - omega_ref)^2 + torque_rate_weight * (Delta tau)^2``.
    Defaults from the sweep documented in ``OutputFeedbackMpcController``.
    """

    period: float = _p(1e-3, "s", "assumed (1 kHz)", "control period h", lo=0, lo_open=True)
    horizon: int = _p(20, "-", "assumed", "prediction and control horizon N (steps)", lo=1,
                      hi=500)
    tracking_weight: float = _p(1.0, "1/(rad/s)^2", "assumed (normalisation)",
                                "weight q of the squared speed error", lo=0, lo_open=True)
    torque_rate_weight: float = _p(1e-6, "1/(N m)^2", "tuned (sweep on d2, see docstring)",
                                   "weight r of the squared torque step", lo=0, lo_open=True)
    observer: str = _p("kalman", "-", "assumed", "steady-state Kalman filter or Luenberger",
                       choices=MPC_OBSERVERS)
    omega_noise_std: float = _p(1e-4, "rad/s", "assumed (encoder-speed noise floor)",
                                "speed-noise std of the Kalman filter (the descent adder uses "
                                "at least sensors.omega_noise_std)", lo=0, lo_open=True)
    disturbance_rate_std: float = _p(13 * math.pi, "N m/s", "d2: max |d_dot| = 13 pi",
                                     "random-walk rate std of the disturbance (Kalman)",
                                     lo=0, lo_open=True)
    observer_pole: float = _p(1139.0, "1/s", "assumed (the PdTDO's linear pole)",
                              "both estimator poles at exp(-observer_pole h) (Luenberger)",
                              lo=0, lo_open=True)
    solver: str = _p("clarabel", "-", "assumed (interior point: bounds met to 1e-8)",
                     "QP solver", choices=MPC_SOLVERS)

    def _check_relations(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int):
            _fail("OfMpcParams", "horizon", self.horizon, "an integer in [1, 500]")


# Landing-phase baselines: OF-MPC and FF-PID after touchdown (same honesty rule).

#: State observers of the landing OF-MPC.
LANDING_MPC_OBSERVERS = ("kalman", "luenberger")


@dataclass(frozen=True)
class LandingOfMpcParams(_Validated):
    """Linear MPC of the landing buffering phase (the paper's OF-MPC [39] after touchdown).

    Model: the full plant (paper eqs. 8-10) linearised about the landing rest point (load
    at the static sag, PAM at ``x_p0`` and ``u0``: ``K_a``, ``K_b``, ``K_c``; support
    ``k_l``, ``c_l``), zero-order hold at ``period``, inputs ``tau`` and ``u``, augmented
    with a constant drum-torque and a constant load-force disturbance.

    Weights by Bryson's rule: each cost term is its signal divided by the largest value
    acceptable for it (the ``*_scale`` fields), squared::

        ((F_p - F_s) / force_scale)^2 + (x1_dot^2 + x2_dot^2) / velocity_scale^2
        + ((x1 - x2) / slack_scale)^2 + (dtau / torque_step_scale)^2
        + (du / pressure_step_scale)^2

    with ``dtau``, ``du`` the input steps per period. The sweep behind the defaults is in
    ``LandingMpcController``'s docstring.
    """

    period: float = _p(1e-3, "s", "assumed (1 kHz, as the descent OF-MPC)", "control period h",
                       lo=0, lo_open=True)
    horizon: int = _p(20, "-", "assumed (as the descent OF-MPC)",
                      "prediction and control horizon N (steps)", lo=1, hi=200)
    force_scale: float = _p(30.0, "N", "Bryson: the spec eps_F",
                            "acceptable force error |F_p - F_s|", lo=0, lo_open=True)
    velocity_scale: float = _p(2.0, "m/s", "Bryson: about the touchdown speed (1.81 Moon, "
                               "2.73 Mars)", "acceptable |x1_dot|, |x2_dot| in the impact",
                               lo=0, lo_open=True)
    slack_scale: float = _p(0.015, "m", "Bryson: x_p0 - valid_length_min",
                            "acceptable PAM slack |x1 - x2| (the fit's valid range)",
                            lo=0, lo_open=True)
    torque_step_scale: float = _p(240.0, "N m", "Bryson: the torque range per period",
                                  "acceptable torque step per period", lo=0, lo_open=True)
    pressure_step_scale: float = _p(6.0, "bar", "Bryson: the pressure range per period",
                                    "acceptable pressure step per period", lo=0, lo_open=True)
    observer: str = _p("kalman", "-", "assumed (as the descent OF-MPC)",
                       "steady-state Kalman filter or Luenberger",
                       choices=LANDING_MPC_OBSERVERS)
    position_noise_std: float = _p(1e-5, "m", "assumed (laser displacement sensor)",
                                   "noise std of x1, x2 (Kalman)", lo=0, lo_open=True)
    omega_noise_std: float = _p(1e-4, "rad/s", "assumed (as the descent OF-MPC)",
                                "noise std of omega (Kalman; the adder uses at least "
                                "sensors.omega_noise_std)", lo=0, lo_open=True)
    force_noise_std: float = _p(0.5, "N", "assumed (load cell)",
                                "noise std of F_p (Kalman; the adder uses at least "
                                "sensors.force_noise_std)", lo=0, lo_open=True)
    drum_disturbance_rate_std: float = _p(13 * math.pi, "N m/s", "d2: max |d_dot| = 13 pi",
                                          "random-walk rate std of the drum disturbance "
                                          "(Kalman)", lo=0, lo_open=True)
    load_disturbance_rate_std: float = _p(2000.0, "N/s", "assumed",
                                          "random-walk rate std of the load-force "
                                          "disturbance (Kalman)", lo=0, lo_open=True)
    observer_pole: float = _p(500.0, "1/s", "assumed", "estimator poles (Luenberger)", lo=0,
                              lo_open=True)
    solver: str = _p("clarabel", "-", "assumed (interior point)", "QP solver",
                     choices=MPC_SOLVERS)

    def _check_relations(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int):
            _fail("LandingOfMpcParams", "horizon", self.horizon, "an integer in [1, 200]")

    def weights(self) -> tuple:
        """(Q, S): output weights ``[force, x1_dot, x2_dot, slack]`` and input-step weights
        ``[tau, u]``, normalised so the force weight is 1 (Bryson's rule)."""
        f = self.force_scale
        Q = ((f / f) ** 2, (f / self.velocity_scale) ** 2, (f / self.velocity_scale) ** 2,
             (f / self.slack_scale) ** 2)
        S = ((f / self.torque_step_scale) ** 2, (f / self.pressure_step_scale) ** 2)
        return Q, S


#: Gain rules of :func:`sgo_drake.systems.landing_pid_controller.landing_pid_gains`.
LANDING_PID_RULES = ("matched_bandwidth", "manual")


@dataclass(frozen=True)
class LandingFfPidParams(_Validated):
    """FF-PID of the landing phase (the paper's FF-PID [46] after touchdown).

    PAM: PID on the force error ``e = F_p - F_s`` about ``u0``. Motor: feedforward
    ``r F_p + tau_w`` plus PD on the PAM slack ``x1 - x2``. No observer.

    ``rule = "matched_bandwidth"`` (see ``landing_pid_gains``): the motor PD gets the
    impedance law's closed-loop poles (``K_p = J_L k_p / R``, ``K_d = J_L k_v / R`` from
    ``LandingControllerParams``), and the force loop's root sits at ``bandwidth_scale``
    times the PdTRC boundary-layer pole (about 815.8 1/s, the rule of the descent FF-PID):
    with the ideal pressure the force map is static, so the integral term alone places
    it (``K_i = p / K_c``) and ``K_p = K_d = 0``. ``manual`` uses the gains below.
    """

    rule: str = _p("matched_bandwidth", "-", "assumed (the PdTRC poles, as the descent FF-PID)",
                   "gain rule", choices=LANDING_PID_RULES)
    bandwidth_scale: float = _p(1.0, "-", "assumed", "multiplies the force-loop pole",
                                lo=0, lo_open=True)
    force_kp: float = _p(0.0, "bar/N", "assumed", "proportional gain on e (rule manual)", lo=0)
    force_ki: float = _p(0.0, "bar/(N s)", "assumed", "integral gain on e (rule manual)", lo=0)
    force_kd: float = _p(0.0, "bar s/N", "assumed", "derivative gain on e (rule manual)", lo=0)
    motor_kp: float = _p(0.0, "N m/m", "assumed", "gain on x1 - x2 (rule manual)", lo=0)
    motor_kd: float = _p(0.0, "N m s/m", "assumed", "gain on x1_dot - x2_dot (rule manual)",
                         lo=0)
    filter_time_constant: float = _p(1e-3, "s", "assumed (as sensors.derivative_time_constant)",
                                     "load-cell filter T_f of the P and D terms (used if "
                                     "force_kp or force_kd > 0)", lo=0, lo_open=True)
    tracking_time_ratio: float = _p(1.0, "-", "assumed (T_t = the force loop's time constant)",
                                    "back-calculation time T_t as a multiple of "
                                    "1 / (K_c K_i)", lo=0, lo_open=True)


@dataclass(frozen=True)
class Specs(_Validated):
    """Objectives of the paper (Section 2.3, 4)."""

    eps_v: float = _p(5e-3, "m/s", "paper", "residual velocity bound", lo=0, lo_open=True)
    eps_F: float = _p(30.0, "N", "paper", "residual force bound", lo=0, lo_open=True)
    stroke: float = _p(0.08, "m", "paper (R-17)", "allowed support compression", lo=0, lo_open=True)


@dataclass(frozen=True)
class SgoParams(_Validated):
    """Everything about the rig and its controllers, independent of the run."""

    rig: RigParams = field(default_factory=RigParams)
    pam: PamParams = field(default_factory=PamParams)
    support: SupportParams = field(default_factory=SupportParams)
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)
    observer: ObserverParams = field(default_factory=ObserverParams)
    descent: DescentControllerParams = field(default_factory=DescentControllerParams)
    landing: LandingControllerParams = field(default_factory=LandingControllerParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    ffpid: FfPidParams = field(default_factory=FfPidParams)
    ofmpc: OfMpcParams = field(default_factory=OfMpcParams)
    landing_ofmpc: LandingOfMpcParams = field(default_factory=LandingOfMpcParams)
    landing_ffpid: LandingFfPidParams = field(default_factory=LandingFfPidParams)
    specs: Specs = field(default_factory=Specs)


# --------------------------------------------------------------------------------------
# The run.


def simulator_config_fields() -> tuple:
    """The field names of Drake's ``SimulatorConfig`` in the installed Drake.

    Read from the struct's own ``__fields__`` (the serialisation list pydrake publishes),
    never listed by hand: the fields differ between releases (``publish_every_time_step``
    was removed in Drake 1.54).
    """
    return tuple(f.name for f in SimulatorConfig.__fields__)


def copy_simulator_config(config: SimulatorConfig) -> SimulatorConfig:
    """An independent copy of ``config`` with every field the installed Drake has."""
    return copy.deepcopy(config)


def _default_simulator_config() -> SimulatorConfig:
    return SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=1e-3,
                           accuracy=1e-6, use_error_control=True)


INTEGRATION_SCHEMES = ("bogacki_shampine3", "explicit_euler", "implicit_euler", "radau1",
                       "radau3", "runge_kutta2", "runge_kutta3", "runge_kutta5",
                       "semi_explicit_euler", "velocity_implicit_euler")


@dataclass(frozen=True)
class DisturbanceParams(_Validated):
    """External disturbances (paper Section 4.1 and 5B)."""

    kind: str = _p("none", "-", "paper", "none, d1, d2 (drum torque) or irregular (force on load)",
                   choices=("none", "d1", "d2", "irregular"))
    scale: float = _p(1.0, "-", "assumed", "multiplies d1 or d2", lo=0)
    irregular_peak: float = _p(20.0, "N", "paper (Section 5B)", "peak of the irregular force",
                               lo=0)
    irregular_bandwidth: float = _p(5.0, "Hz", "assumed", "cut-off of the irregular force",
                                    lo=0.1, lo_open=True)
    irregular_seed: int = _p(0, "-", "assumed", "seed of the irregular force", lo=0,
                             hi=SEED_MAX)


#: Initial states of a run (``Scenario.start``); which phases accept which: the builders.
SCENARIO_STARTS = ("equilibrium", "hang", "rest")


@dataclass(frozen=True)
class Scenario(_Validated):
    """One run: gravity target, drop height, disturbance, time span and integrator."""

    target: str = _p("moon", "-", "paper", "gravity target", choices=tuple(GRAVITY_TARGETS))
    h: float = _p(1.0, "m", "paper", "drop height of the load above the support", lo=0)
    start: str = _p("equilibrium", "-", "R-4",
                    "initial state: descent equilibrium (x_p0, u0; a landing run: touchdown "
                    "after an ideal descent from h), a 1 g hang at u0 (descent, mission), or "
                    "rest on the support at the static sag (landing)",
                    choices=SCENARIO_STARTS)
    t_final: float = _p(0.5, "s", "assumed", "simulated time span", lo=0, lo_open=True)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    simulator_config: SimulatorConfig = field(default_factory=_default_simulator_config)

    def _check_relations(self) -> None:
        cfg = self.simulator_config
        if not isinstance(cfg, SimulatorConfig):
            _fail_type("Scenario", "simulator_config", cfg, SimulatorConfig)
        if cfg.integration_scheme not in INTEGRATION_SCHEMES:
            _fail("Scenario", "simulator_config.integration_scheme", cfg.integration_scheme,
                  "one of " + ", ".join(INTEGRATION_SCHEMES))
        fields = simulator_config_fields()  # never listed by hand: they vary with Drake
        if not (math.isfinite(cfg.max_step_size) and cfg.max_step_size > 0):
            _fail("Scenario", "simulator_config.max_step_size", cfg.max_step_size,
                  "a finite number in (0, inf)", "s")
        if not (math.isfinite(cfg.accuracy) and 0 < cfg.accuracy <= 1):
            _fail("Scenario", "simulator_config.accuracy", cfg.accuracy,
                  "a finite number in (0, 1]")
        if "start_time" in fields and cfg.start_time != 0:
            _fail("Scenario", "simulator_config.start_time", cfg.start_time,
                  "[0, 0] s (the builders set the initial state and start the reference and "
                  "the disturbances at t = 0)")
        if "target_realtime_rate" in fields and not (
                math.isfinite(cfg.target_realtime_rate) and cfg.target_realtime_rate >= 0):
            _fail("Scenario", "simulator_config.target_realtime_rate",
                  cfg.target_realtime_rate, "a finite number in [0, inf) (0: as fast as "
                  "possible)")
        for name in fields:  # any other float field of the installed Drake's config
            value = getattr(cfg, name)
            if isinstance(value, float) and not math.isfinite(value):
                _fail("Scenario", f"simulator_config.{name}", value, "a finite number")

    def __eq__(self, other):  # SimulatorConfig (pybind11) has no value equality
        if not isinstance(other, Scenario):
            return NotImplemented
        return dump_yaml(self) == dump_yaml(other)

    def __hash__(self):  # equal scenarios hash equal: both read the same YAML
        return hash(dump_yaml(self))

    @property
    def a_r(self) -> float:
        """Target gravity magnitude a_r [m/s^2] for g = 9.8."""
        return GRAVITY_TARGETS[self.target] * G_EARTH


# --------------------------------------------------------------------------------------
# Derived quantities.


@dataclass(frozen=True)
class OperatingPoint:
    """PAM operating point for a gravity target (paper eq. 11, R-12).

    F_s = M (g - a_r) is the force the PAM holds; u0 the pressure that gives it at
    (x_p0, 0); K_a, K_b, K_c the partial derivatives of f_y there.
    """

    a_r: float
    F_s: float
    u0: float
    K_a: float
    K_b: float
    K_c: float


def operating_point(params: SgoParams, a_r: float) -> OperatingPoint:
    """Operating point of the PAM for gravity target a_r [m/s^2].

    Raises ValueError if u0 lies outside [u_min, u_max] or the static gain K_c vanishes.
    """
    rig, pam, lim = params.rig, params.pam, params.limits
    if not 0 < a_r < rig.g:
        raise ValueError(f"a_r = {a_r!r} is invalid: allowed range is (0, {rig.g:g}) m/s^2")
    F_s = rig.M * (rig.g - a_r)
    K_c = pam.static_gain(pam.x_p0)
    if abs(K_c) < 1e-9:
        raise ValueError(f"PamParams: the static gain K_c = {K_c!r} N/bar at x_p0 = {pam.x_p0} m "
                         "vanishes; no operating pressure exists")
    u0 = pam.pressure_for_force(F_s)
    if not lim.u_min <= u0 <= lim.u_max:
        raise ValueError(
            f"PamParams: the operating pressure u0 = {u0:.4g} bar (holding F_s = {F_s:.4g} N at "
            f"x_p0 = {pam.x_p0} m) is outside the allowed range "
            f"[{lim.u_min:g}, {lim.u_max:g}] bar of ActuatorLimits.u_min/u_max")
    K_a = (pam.k11 + pam.k12 * u0) + 2 * (pam.k21 + pam.k22 * u0) * pam.x_p0
    K_b = pam.b11 + pam.b12 * u0
    return OperatingPoint(a_r=a_r, F_s=F_s, u0=u0, K_a=K_a, K_b=K_b, K_c=K_c)


# --------------------------------------------------------------------------------------
# YAML in and out: plain YAML data <-> the frozen dataclasses, checked on the way in.


def _is_dataclass_type(tp) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


_FIELD_TYPES: dict = {}


def _field_types(cls) -> dict:
    """The resolved type hints of ``cls`` (cached; every construction validates)."""
    if cls not in _FIELD_TYPES:
        _FIELD_TYPES[cls] = typing.get_type_hints(cls)
    return _FIELD_TYPES[cls]


#: A number spelt as a YAML string for a float field: YAML 1.1 reads ``1e-05``, ``1E+3``,
#: ``.5e2`` or ``+1e300`` (no dot, or no exponent sign) as strings.
_NUMBER_TEXT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _check_yaml_scalar(where: str, value, expected) -> None:
    """Raise ValueError naming ``where`` unless ``value`` reads faithfully as ``expected``
    (float, int, bool or str; :func:`_scalar` converts it).

    A float field also takes a string that looks like a number and parses to a finite
    float (YAML 1.1 reads ``1e-05`` as a string; converted with ``float()``); an int field
    takes an integral float (``3.0`` is stored as 3). Non-finite numbers (``.inf``,
    ``'1e400'``, ``'nan'``) are refused: every float parameter must be finite.
    """
    name = expected.__name__
    if expected is float and isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            number = None
        if number is not None and not math.isfinite(number):
            raise ValueError(f"{where} = {short_repr(value)} in YAML is invalid: expected a "
                             f"finite float (it reads as {number!r})")
        if number is not None and _NUMBER_TEXT.fullmatch(value.strip()):
            return
    elif expected in (float, int) and isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} in YAML is invalid: expected a finite "
                             f"{name}")
        if expected is float or value.is_integer():
            return
        raise ValueError(f"{where} = {value!r} in YAML is invalid: expected an int (an "
                         "integral number)")
    ok = isinstance(value, expected) and not (expected is not bool and isinstance(value, bool))
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok:
        raise ValueError(f"{where} = {short_repr(value)} in YAML has the wrong type: "
                         f"expected {name}")


def _check_keys(cls, data, path: str) -> None:
    """Reject unknown keys and values of the wrong type with their full path, before any
    dataclass is built."""
    if data is None:
        return
    if not isinstance(data, dict):
        raise ValueError(f"{path or cls.__name__} must be a mapping of fields, got "
                         f"{short_repr(data)}")
    hints = _field_types(cls)
    for key, value in data.items():
        where = f"{path}.{key}" if path else key
        if key not in hints:
            raise ValueError(f"unknown key '{where}' in YAML: allowed keys of {cls.__name__} "
                             f"are {', '.join(sorted(hints))}")
        expected = hints[key]
        if (_is_dataclass_type(expected) or expected is SimulatorConfig) and value is None:
            raise ValueError(f"{where} = null in YAML is invalid: expected a mapping of "
                             f"{expected.__name__} fields (or leave the key out)")
        if _is_dataclass_type(expected):
            _check_keys(expected, value, where)
        elif expected in (float, int, bool, str):
            _check_yaml_scalar(where, value, expected)
        elif expected is SimulatorConfig:
            if not isinstance(value, dict):
                raise ValueError(f"{where} must be a mapping of fields, got "
                                 f"{short_repr(value)}")
            types = {f.name: f.type for f in SimulatorConfig.__fields__}
            for sub, sub_value in value.items():
                if sub not in types:
                    raise ValueError(f"unknown key '{where}.{sub}' in YAML: allowed keys of "
                                     f"SimulatorConfig are {', '.join(sorted(types))}")
                if types[sub] in (float, int, bool, str):
                    _check_yaml_scalar(f"{where}.{sub}", sub_value, types[sub])


def _to_plain(obj):
    """``obj`` (a parameter dataclass, a SimulatorConfig or a scalar) as plain YAML data:
    mappings in field order."""
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, SimulatorConfig):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in SimulatorConfig.__fields__}
    return obj


def _scalar(value, expected):
    """A YAML scalar that :func:`_check_yaml_scalar` accepted, as the field stores it: a
    float field takes ints and number strings, an int field integral floats."""
    if expected is float:
        return float(value)
    if expected is int:
        return int(value)
    return value


def _from_plain(cls, data, base):
    """``base`` (a ``cls``) with the fields that the checked YAML ``data`` names replaced;
    every dataclass is built again, so its validation runs."""
    if not data:
        return base
    hints = _field_types(cls)
    changes = {}
    for key, value in data.items():
        expected, current = hints[key], getattr(base, key)
        if _is_dataclass_type(expected):
            changes[key] = _from_plain(expected, value, current)
        elif expected is SimulatorConfig:
            config = copy_simulator_config(current)
            types = {f.name: f.type for f in SimulatorConfig.__fields__}
            for sub, sub_value in value.items():
                setattr(config, sub, _scalar(sub_value, types[sub]))
            changes[key] = config
        else:
            changes[key] = _scalar(value, expected)
    return dataclasses.replace(base, **changes)


#: Bounds of a YAML parameter input (a ``params.yaml`` is about 4 KiB, 400 YAML events and
#: 5 levels deep): larger or deeper input is refused before it is parsed.
MAX_YAML_BYTES = 1 << 20
MAX_YAML_EVENTS = 20_000
MAX_YAML_DEPTH = 32


class YamlInputError(ValueError):
    """YAML input that is refused before it is loaded: unreadable, too large, not valid
    YAML, or using aliases, anchors or tags. ``reason`` is the message without its source."""

    def __init__(self, source: str, reason: str, message: str | None = None):
        self.source, self.reason = source, reason
        super().__init__(message or f"{source}: {reason}")


def _mark_text(mark) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}"


def read_yaml_text(filename) -> str:
    """The text of the YAML file ``filename``, read without trusting it.

    Raises :class:`YamlInputError` (a ValueError) naming the file for a missing or
    unreadable file, a folder, more than :data:`MAX_YAML_BYTES` bytes or text that is not
    UTF-8. At most that many bytes (+1) are read: a device or pipe cannot make it read on.
    """
    import os

    source = os.fspath(filename)
    if os.path.isdir(source):
        raise YamlInputError(source, "is a folder, not a YAML file")
    try:
        with open(source, "rb") as fh:
            raw = fh.read(MAX_YAML_BYTES + 1)
    except OSError as err:
        raise YamlInputError(source, f"cannot be read: {err.strerror or err}") from None
    if len(raw) > MAX_YAML_BYTES:
        raise YamlInputError(source, f"is larger than {MAX_YAML_BYTES} bytes (1 MiB), the "
                             "limit of a parameter file (a params.yaml is about 4 KiB)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise YamlInputError(source, f"is not UTF-8 text: byte 0x{raw[err.start]:02x} at "
                             f"offset {err.start} (a parameter file is YAML text)") from None


def check_yaml_text(text: str, source: str = "YAML text") -> None:
    """Refuse YAML ``text`` that could be expensive or ambiguous to load, before loading.

    The text is parsed into events only (libyaml's parser where PyYAML has it; nothing is
    constructed): a syntax error, aliases and anchors (``&a``, ``*a``: a few hundred
    bytes of nested aliases expand to gigabytes, the "billion laughs"), tags (``!!python/
    object``, ``!foo``), a key given twice in one mapping (YAML keeps the last silently),
    more than :data:`MAX_YAML_EVENTS` events or more than
    :data:`MAX_YAML_DEPTH` nesting levels raise :class:`YamlInputError` naming ``source``
    and the line and column.
    """
    import yaml

    if not isinstance(text, str):
        raise ParameterTypeError(f"YAML data = {short_repr(text)} is invalid: expected a "
                                 f"str, got {type(text).__name__}")
    if len(text) > MAX_YAML_BYTES:
        raise YamlInputError(source, f"is larger than {MAX_YAML_BYTES} characters (1 MiB), "
                             "the limit of a parameter file")
    loader = getattr(yaml, "CSafeLoader", None) or yaml.SafeLoader
    depth = events = 0
    stack = []  # per open collection: [is_mapping, next node is a key, keys seen]
    try:
        for event in yaml.parse(text, Loader=loader):
            events += 1
            where = _mark_text(event.start_mark)
            if isinstance(event, yaml.NodeEvent) and stack and stack[-1][0]:
                parent = stack[-1]
                if parent[1] and isinstance(event, yaml.ScalarEvent):
                    if event.value in parent[2]:
                        raise YamlInputError(source, f"has the key {event.value!r} twice in "
                                             f"one mapping at {where}")
                    parent[2].add(event.value)
                parent[1] = not parent[1]
            if isinstance(event, yaml.AliasEvent):
                raise YamlInputError(source, f"YAML aliases are not allowed in parameter "
                                     f"files: alias *{event.anchor} at {where}")
            if getattr(event, "anchor", None) is not None:
                raise YamlInputError(source, f"YAML aliases are not allowed in parameter "
                                     f"files: anchor &{event.anchor} at {where}")
            if getattr(event, "tag", None) is not None:
                tag = event.tag.replace("tag:yaml.org,2002:", "!!")
                raise YamlInputError(source, f"YAML tags are not allowed in parameter files: "
                                     f"{short_repr(tag, 60)} at {where}")
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                stack.append([isinstance(event, yaml.MappingStartEvent), True, set()])
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise YamlInputError(source, f"is nested more than {MAX_YAML_DEPTH} "
                                         f"levels deep at {where}")
            elif isinstance(event, yaml.CollectionEndEvent):
                stack.pop()
                depth -= 1
            if events > MAX_YAML_EVENTS:
                raise YamlInputError(source, f"has more than {MAX_YAML_EVENTS} YAML nodes "
                                     f"(at {where}; a params.yaml has about 400)")
    except yaml.YAMLError as err:
        raise YamlInputError(source, f"is not valid YAML: {_yaml_error_text(err)}") from None


def _yaml_error_text(err) -> str:
    """PyYAML's error on one line: the problem, where, and the context it was in."""
    import yaml

    if not isinstance(err, yaml.MarkedYAMLError):
        return " ".join(str(err).split())
    text = err.problem or "syntax error"
    if err.problem_mark is not None:
        text += f" at {_mark_text(err.problem_mark)}"
    if err.context:
        text += f" ({err.context}"
        if err.context_mark is not None:
            text += f" at {_mark_text(err.context_mark)}"
        text += ")"
    return text


def parse_yaml(text: str, source: str = "YAML text"):
    """The raw data (dicts, lists, scalars) of YAML ``text`` after :func:`check_yaml_text`.

    Root-level keys starting with ``_`` are kept (pydrake's ``yaml_load`` would drop them
    silently), so that :func:`load_yaml` reports them as unknown keys.
    """
    import yaml
    from pydrake.common.yaml import yaml_load

    check_yaml_text(text, source)
    if not text.strip():
        return None  # no data
    try:
        return yaml_load(data=text, private=True)
    except (ArithmeticError, LookupError, RecursionError, TypeError, ValueError,
            yaml.YAMLError) as err:
        raise YamlInputError(source, f"cannot be loaded as YAML: {_yaml_error_text(err)}"
                             ) from None


def load_yaml(cls, *, data: str | None = None, filename=None, defaults=None,
              source: str | None = None):
    """Load an instance of the frozen dataclass ``cls`` from YAML text or a file.

    Fields missing from the YAML keep ``defaults`` (or the class defaults). Unknown keys and
    values of the wrong type or range raise ``ValueError`` naming the field.

    The input is bounded and checked before it is loaded (:func:`read_yaml_text`,
    :func:`check_yaml_text`): at most 1 MiB, valid YAML, no aliases, anchors or tags, not
    empty; these raise :class:`YamlInputError` (a ValueError). Every error about a file
    starts with its name (or ``source``, which names ``data`` for messages).
    """
    if (data is None) == (filename is None):
        raise ValueError("load_yaml needs exactly one of data= or filename=")
    if source is None and filename is not None:
        source = str(filename)
    text = read_yaml_text(filename) if filename is not None else data
    where = source or "YAML text"
    raw = parse_yaml(text, where)
    if raw is None:
        raise YamlInputError(where, f"is empty: expected a mapping of {cls.__name__} fields")
    try:
        _check_keys(cls, raw, "")
        return _from_plain(cls, raw, defaults if defaults is not None else cls())
    except ValueError as err:
        if source is None:
            raise
        kind = ParameterTypeError if isinstance(err, ParameterTypeError) else ValueError
        raise kind(f"{source}: {err}") from err


def dump_yaml(obj) -> str:
    """YAML text of a parameter dataclass (every field, reloadable by :func:`load_yaml`)."""
    import yaml

    return yaml.safe_dump(_to_plain(obj), sort_keys=False, default_flow_style=False)


def save_yaml(obj, filename) -> None:
    """Write :func:`dump_yaml` of ``obj`` to ``filename``."""
    from pathlib import Path

    Path(filename).write_text(dump_yaml(obj))


def replace_path(obj, dotted_key: str, value):
    """Copy of ``obj`` with the field at ``dotted_key`` (e.g. ``"rig.m_l"``) set to ``value``.

    Raises ValueError for an unknown key (listing the valid ones) or a value out of range.
    """
    head, _, rest = dotted_key.partition(".")
    names = [f.name for f in dataclasses.fields(obj)]
    if head not in names:
        raise ValueError(f"unknown key '{dotted_key}': valid keys of {type(obj).__name__} are "
                         f"{', '.join(names)}")
    current = getattr(obj, head)
    if rest:
        if dataclasses.is_dataclass(current):
            return dataclasses.replace(obj, **{head: replace_path(current, rest, value)})
        if isinstance(current, SimulatorConfig):
            cfg = copy_simulator_config(current)
            if rest not in simulator_config_fields():
                raise ValueError(f"unknown key '{dotted_key}' in SimulatorConfig: allowed keys "
                                 f"are {', '.join(simulator_config_fields())}")
            try:
                setattr(cfg, rest, value)
            except TypeError as err:
                raise ValueError(f"{dotted_key} = {value!r} has the wrong type: {err}") from err
            return dataclasses.replace(obj, **{head: cfg})
        raise ValueError(f"unknown key '{dotted_key}': '{head}' has no sub-fields")
    return dataclasses.replace(obj, **{head: value})


def parameter_table(obj, prefix: str = "") -> list[dict]:
    """Rows (key, value, unit, source, doc) of every field, for documentation."""
    rows = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            rows.extend(parameter_table(value, key + "."))
        elif f.metadata:
            rows.append(dict(key=key, value=value, unit=f.metadata["unit"],
                             source=f.metadata["source"], doc=f.metadata["doc"]))
    return rows
