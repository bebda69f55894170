"""The run (:class:`Scenario`: target, drop height, disturbance, integrator) and the
derived PAM operating point (:func:`operating_point`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pydrake.systems.analysis import SimulatorConfig

from sgo_drake.params.controllers import SgoParams
from sgo_drake.params.fields import Validated, fail, fail_type, p
from sgo_drake.params.rig import G_EARTH, GRAVITY_TARGETS, SEED_MAX
from sgo_drake.params.simulator import simulator_config_fields
from sgo_drake.params.yaml_io import dump_yaml


# --------------------------------------------------------------------------------------
# The run.


def _default_simulator_config() -> SimulatorConfig:
    return SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=1e-3,
                           accuracy=1e-6, use_error_control=True)


INTEGRATION_SCHEMES = ("bogacki_shampine3", "explicit_euler", "implicit_euler", "radau1",
                       "radau3", "runge_kutta2", "runge_kutta3", "runge_kutta5",
                       "semi_explicit_euler", "velocity_implicit_euler")


@dataclass(frozen=True)
class DisturbanceParams(Validated):
    """External disturbances (paper Section 4.1 and 5B)."""

    kind: str = p("none", "-", "paper", "none, d1, d2 (drum torque) or irregular (force on load)",
                  choices=("none", "d1", "d2", "irregular"))
    scale: float = p(1.0, "-", "assumed", "multiplies d1 or d2", lo=0)
    irregular_peak: float = p(20.0, "N", "paper (Section 5B)", "peak of the irregular force",
                              lo=0)
    irregular_bandwidth: float = p(5.0, "Hz", "assumed", "cut-off of the irregular force",
                                   lo=0.1, lo_open=True)
    irregular_seed: int = p(0, "-", "assumed", "seed of the irregular force", lo=0,
                            hi=SEED_MAX)


#: Initial states of a run (``Scenario.start``); which phases accept which: the builders.
SCENARIO_STARTS = ("equilibrium", "hang", "rest")


@dataclass(frozen=True)
class Scenario(Validated):
    """One run: gravity target, drop height, disturbance, time span and integrator."""

    target: str = p("moon", "-", "paper", "gravity target", choices=tuple(GRAVITY_TARGETS))
    h: float = p(1.0, "m", "paper", "drop height of the load above the support", lo=0)
    start: str = p("equilibrium", "-", "R-4",
                   "initial state: descent equilibrium (x_p0, u0; a landing run: touchdown "
                   "after an ideal descent from h), a 1 g hang at u0 (descent, mission), or "
                   "rest on the support at the static sag (landing)",
                   choices=SCENARIO_STARTS)
    t_final: float = p(0.5, "s", "assumed", "simulated time span", lo=0, lo_open=True)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    simulator_config: SimulatorConfig = field(default_factory=_default_simulator_config)

    def _check_relations(self) -> None:
        cfg = self.simulator_config
        if not isinstance(cfg, SimulatorConfig):
            fail_type("Scenario", "simulator_config", cfg, SimulatorConfig)
        if cfg.integration_scheme not in INTEGRATION_SCHEMES:
            fail("Scenario", "simulator_config.integration_scheme", cfg.integration_scheme,
                 "one of " + ", ".join(INTEGRATION_SCHEMES))
        fields = simulator_config_fields()  # never listed by hand: they vary with Drake
        if not (math.isfinite(cfg.max_step_size) and cfg.max_step_size > 0):
            fail("Scenario", "simulator_config.max_step_size", cfg.max_step_size,
                 "a finite number in (0, inf)", "s")
        if not (math.isfinite(cfg.accuracy) and 0 < cfg.accuracy <= 1):
            fail("Scenario", "simulator_config.accuracy", cfg.accuracy,
                 "a finite number in (0, 1]")
        if "start_time" in fields and cfg.start_time != 0:
            fail("Scenario", "simulator_config.start_time", cfg.start_time,
                 "[0, 0] s (the builders set the initial state and start the reference and "
                 "the disturbances at t = 0)")
        if "target_realtime_rate" in fields and not (
                math.isfinite(cfg.target_realtime_rate) and cfg.target_realtime_rate >= 0):
            fail("Scenario", "simulator_config.target_realtime_rate",
                 cfg.target_realtime_rate, "a finite number in [0, inf) (0: as fast as "
                 "possible)")
        for name in fields:  # any other float field of the installed Drake's config
            value = getattr(cfg, name)
            if isinstance(value, float) and not math.isfinite(value):
                fail("Scenario", f"simulator_config.{name}", value, "a finite number")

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
