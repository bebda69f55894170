"""Physical parameters of the SGO rig: motor, drum, masses, PAM, support, limits."""

from __future__ import annotations

from dataclasses import dataclass

from sgo_drake.params.fields import Validated, check_divisor, fail, p

G_EARTH = 9.8  # m/s^2; the paper's value (367.5 N = 45 kg * 9.8 * 5/6)

#: Gravity targets by name: fraction of g (paper, Section 4.1).
GRAVITY_TARGETS = {"moon": 1.0 / 6.0, "mars": 0.38}

#: Largest seed: Drake's RandomGenerator takes a 32-bit seed (larger ones wrap silently).
SEED_MAX = 2**32 - 1


# --------------------------------------------------------------------------------------
# Physical parameters.


@dataclass(frozen=True)
class RigParams(Validated):
    """Motor, reducer, drum and suspended masses (paper eqs. 1-9)."""

    g: float = p(G_EARTH, "m/s^2", "paper", "Earth gravity", lo=0, lo_open=True)
    R: float = p(0.08, "m", "paper", "drum radius at the reducer output", lo=0, lo_open=True)
    r: float = p(0.08, "m", "R-1", "torque arm of the cable force (r = R is energy consistent)",
                 lo=0, lo_open=True)
    J_m: float = p(1.095e-2, "kg m^2", "paper", "motor rotor inertia", lo=0)
    J_r: float = p(2.259e-3, "kg m^2", "paper", "reducer input shaft inertia", lo=0)
    n: float = p(4.0, "-", "assumed", "gear reduction ratio (tau = n tau_m)", lo=0, lo_open=True)
    c_r: float = p(0.05, "N m s/rad", "assumed", "viscous friction at the reducer output", lo=0)
    m_c: float = p(0.5, "kg", "assumed", "cable mass", lo=0)
    m_p: float = p(0.5, "kg", "assumed", "PAM mass", lo=0)
    m_l: float = p(45.0, "kg", "paper", "load mass", lo=0, lo_open=True)
    m_s: float = p(0.0, "kg", "assumed", "support-side mass moving with the load", lo=0)
    include_cable_weight: bool = p(False, "-", "R-3",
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
        check_divisor("RigParams", "J_L", "(J_r + J_m) n^2 + (m_c + m_p) r R", lambda: self.J_L,
                      f"J_r = {self.J_r:g}, J_m = {self.J_m:g}, n = {self.n:g}, "
                      f"m_c = {self.m_c:g}, m_p = {self.m_p:g}, r = {self.r:g}, "
                      f"R = {self.R:g}", "kg m^2",
                      "the drum equation (8) divides by J_L" + (
                          ": make J_r + J_m or m_c + m_p positive"
                          if self.J_r + self.J_m == 0 and self.m_c + self.m_p == 0 else ""))
        check_divisor("RigParams", "J", "J_L + (m_l + m_s) r R", lambda: self.J,
                      f"J_L = {self.J_L:g}, m_l = {self.m_l:g}, m_s = {self.m_s:g}, "
                      f"r = {self.r:g}, R = {self.R:g}", "kg m^2",
                      "the reduced model (7) divides by J")


@dataclass(frozen=True)
class PamParams(Validated):
    """Pneumatic artificial muscle force map f_y (paper eq. 10), Festo DMSP-20 fit."""

    x_p0: float = p(0.25, "m", "paper", "PAM length at the operating point", lo=0, lo_open=True)
    rest_length: float = p(0.27, "m", "assumed", "PAM rest length", lo=0, lo_open=True)
    f1: float = p(18554.35, "N", "DMSP-20 fit", "static force, constant part")
    f2: float = p(-947.186, "N/bar", "DMSP-20 fit", "static force, pressure part")
    k11: float = p(-155149.6, "N/m", "DMSP-20 fit", "linear stiffness, constant part")
    k12: float = p(5708.527, "N/(m bar)", "DMSP-20 fit", "linear stiffness, pressure part")
    k21: float = p(318456.3, "N/m^2", "DMSP-20 fit", "quadratic stiffness, constant part")
    k22: float = p(-4557.868, "N/(m^2 bar)", "DMSP-20 fit", "quadratic stiffness, pressure part")
    b11: float = p(200.0, "N s/m", "assumed", "linear damping, constant part", lo=0)
    b12: float = p(110.0, "N s/(m bar)", "assumed", "linear damping, pressure part", lo=0)
    b21: float = p(0.0, "N s^2/m^2", "assumed (R-19)", "quadratic damping, constant part")
    b22: float = p(0.0, "N s^2/(m^2 bar)", "assumed (R-19)", "quadratic damping, pressure part")
    valid_length_min: float = p(0.235, "m", "DMSP-20 fit", "shortest length the fit is valid for",
                                lo=0, lo_open=True)
    valid_length_max: float = p(0.27, "m", "DMSP-20 fit", "longest length the fit is valid for",
                                lo=0, lo_open=True)
    pressure_time_constant: float = p(0.0, "s", "assumed",
                                      "first-order valve lag T_u (0: ideal pressure)", lo=0)

    def _check_relations(self) -> None:
        if not self.valid_length_min < self.valid_length_max:
            fail("PamParams", "valid_length_max", self.valid_length_max,
                 f"({self.valid_length_min:g}, inf) (above valid_length_min)", "m")
        if not self.valid_length_min <= self.x_p0 <= self.valid_length_max:
            fail("PamParams", "x_p0", self.x_p0,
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
class SupportParams(Validated):
    """One-sided elastic landing support (spring-damper that never pulls)."""

    k_l: float = p(15000.0, "N/m", "assumed", "support stiffness", lo=0)
    c_l: float = p(1650.0, "N s/m", "assumed", "support damping", lo=0)


@dataclass(frozen=True)
class ActuatorLimits(Validated):
    """Torque and pressure limits."""

    tau_min: float = p(0.0, "N m", "paper (tau_min > 0 note)", "lowest reducer torque")
    tau_max: float = p(240.0, "N m", "assumed (motor 60 N m peak, n = 4)", "highest reducer torque")
    u_min: float = p(0.0, "bar", "R-18", "lowest PAM gauge pressure", lo=0)
    u_max: float = p(6.0, "bar", "Festo DMSP limit (R-18)", "highest PAM gauge pressure",
                     lo=0, lo_open=True)

    def _check_relations(self) -> None:
        if not self.tau_min < self.tau_max:
            fail("ActuatorLimits", "tau_max", self.tau_max, f"({self.tau_min:g}, inf)", "N m")
        if not self.u_min < self.u_max:
            fail("ActuatorLimits", "u_max", self.u_max, f"({self.u_min:g}, inf)", "bar")
