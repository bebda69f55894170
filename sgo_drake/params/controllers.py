"""Parameters of the controllers (the paper's laws and the baselines), the sensors, the
objectives, and :class:`SgoParams`, which gathers them with the rig's."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sgo_drake.params.fields import Validated, check_divisor, fail, p
from sgo_drake.params.rig import SEED_MAX, ActuatorLimits, PamParams, RigParams, SupportParams


@dataclass(frozen=True)
class ObserverParams(Validated):
    """Predefined-time disturbance observer (paper eq. 15)."""

    T_o: float = p(0.02, "s", "paper", "predefined convergence time", lo=0, lo_open=True)
    delta_o: float = p(0.5, "-", "paper", "tuning exponent", lo=0, hi=1, lo_open=True, hi_open=True)
    eps_o: float = p(0.4, "-", "assumed (matches Fig. 3)", "regularisation constant",
                     lo=0, hi=1, lo_open=True, hi_open=True)
    gain_form: str = p("literal", "-", "R-5", "constant gain (literal) or tangent-type gain",
                       choices=("literal", "tangent"))

    @property
    def gain(self) -> float:
        """G = pi / (2 delta_o T_o) (1/eps_o + eps_o) [N m/s] (paper eq. 15)."""
        return math.pi / (2 * self.delta_o * self.T_o) * (1 / self.eps_o + self.eps_o)

    def _check_relations(self) -> None:
        # the law divides by 2 delta_o T_o and eps_o; its linear pole is at most G / eps_o
        inputs = f"T_o = {self.T_o:g}, delta_o = {self.delta_o:g}, eps_o = {self.eps_o:g}"
        check_divisor("ObserverParams", "gain", "pi / (2 delta_o T_o) (1/eps_o + eps_o)",
                      lambda: self.gain, inputs, "N m/s")
        check_divisor("ObserverParams", "gain / eps_o", "G / eps_o (the linear pole bound)",
                      lambda: self.gain / self.eps_o, inputs, "1/s")


@dataclass(frozen=True)
class DescentControllerParams(Validated):
    """Predefined-time robust controller for the descent (paper eqs. 20, 22)."""

    T_p: float = p(0.05, "s", "paper", "predefined convergence time", lo=0, lo_open=True)
    delta: float = p(0.5, "-", "paper", "PdT exponent", lo=0, hi=1, lo_open=True, hi_open=True)
    alpha: float = p(0.9, "-", "paper", "PdT weight alpha", lo=0, lo_open=True)
    beta: float = p(0.9, "-", "paper", "PdT weight beta", lo=0, lo_open=True)
    k: float = p(20.0, "N m", "paper", "robust switching gain", lo=0)
    eta_bl: float = p(0.1, "rad/s", "paper (R-9)", "boundary-layer half width", lo=0, lo_open=True)
    lam: float = p(0.4, "kg m^2", "paper (R-7)", "convergence shaping factor lambda",
                   lo=0, lo_open=True)
    law: str = p("boundary_layer", "-", "R-8", "eq. 22 (boundary_layer) or eq. 20 (strict)",
                 choices=("boundary_layer", "strict"))

    @property
    def c_p(self) -> float:
        """pi / (delta T_p sqrt(alpha beta)) [1/s]."""
        return math.pi / (self.delta * self.T_p * math.sqrt(self.alpha * self.beta))

    def _check_relations(self) -> None:
        # the law divides by delta T_p sqrt(alpha beta) and by eta_bl (eq. 22)
        inputs = (f"T_p = {self.T_p:g}, delta = {self.delta:g}, alpha = {self.alpha:g}, "
                  f"beta = {self.beta:g}")
        check_divisor("DescentControllerParams", "c_p", "pi / (delta T_p sqrt(alpha beta))",
                      lambda: self.c_p, inputs, "1/s")

        def layer_gain():
            dl, eta = self.delta, self.eta_bl
            a = self.alpha * self.lam ** (1.0 - dl / 2.0)
            b = self.beta * self.lam ** (1.0 + dl / 2.0)
            return self.c_p * (a * eta ** (-dl) + b * eta ** dl) + self.k / eta

        check_divisor("DescentControllerParams", "K_bl",
                      "c_p (alpha lam^(1-delta/2) eta_bl^-delta + beta lam^(1+delta/2) "
                      "eta_bl^delta) + k / eta_bl", layer_gain,
                      f"{inputs}, lam = {self.lam:g}, eta_bl = {self.eta_bl:g}, k = {self.k:g}",
                      "N m s/rad", "the boundary-layer gain of eq. 22")


@dataclass(frozen=True)
class LandingControllerParams(Validated):
    """Impedance law for the motor (eqs. 24-26), PdT sliding mode for the PAM (eqs. 27-29)."""

    k_p: float = p(2500.0, "1/s^2", "assumed (overdamped, 50 rad/s)", "impedance stiffness", lo=0)
    k_v: float = p(110.0, "1/s", "assumed (overdamped, 50 rad/s)", "impedance damping", lo=0)
    gamma: float = p(10.0, "1/s", "R-15", "sliding-surface slope", lo=0, lo_open=True)
    eta_L: float = p(0.4, "-", "R-15", "PdT exponent of law (29)", lo=0, hi=1, lo_open=True,
                     hi_open=True)
    alpha: float = p(0.9, "-", "paper", "PdT weight alpha", lo=0, lo_open=True)
    beta: float = p(0.9, "-", "paper", "PdT weight beta", lo=0, lo_open=True)
    T_d: float = p(0.6, "s", "assumed (R-15)", "predefined convergence time", lo=0, lo_open=True)
    shifted_surface: bool = p(True, "-", "R-14", "slide to the static sag x2_star, not 0",
                              choices=(False, True))
    boundary_layer: float = p(0.0, "m/s", "assumed (R-8 analogue)",
                              "boundary layer phi of law (29) in s2; 0: the paper's law", lo=0)

    def _check_relations(self) -> None:
        # law (29) divides by eta_L T_d sqrt(alpha beta)
        check_divisor("LandingControllerParams", "c_L", "pi / (eta_L T_d sqrt(alpha beta))",
                      lambda: math.pi / (self.eta_L * self.T_d
                                         * math.sqrt(self.alpha * self.beta)),
                      f"eta_L = {self.eta_L:g}, T_d = {self.T_d:g}, alpha = {self.alpha:g}, "
                      f"beta = {self.beta:g}", "1/s")


@dataclass(frozen=True)
class SensorParams(Validated):
    """How the controllers see the rig: sampling, noise, the acceleration signal."""

    sample_period: float = p(0.0, "s", "assumed", "controller period (0: continuous)", lo=0)
    omega_noise_std: float = p(0.0, "rad/s", "assumed", "white noise on omega", lo=0)
    force_noise_std: float = p(0.0, "N", "assumed", "white noise on the load-cell force", lo=0)
    noise_seed: int = p(0, "-", "assumed", "seed of the measurement noise", lo=0,
                        hi=SEED_MAX)
    acceleration_source: str = p("plant", "-", "assumed",
                                 "omega_dot from the plant or a filtered derivative",
                                 choices=("plant", "filtered"))
    derivative_time_constant: float = p(1e-3, "s", "assumed",
                                        "time constant of the filtered derivative",
                                        lo=0, lo_open=True)
    saturate_torque: bool = p(True, "-", "assumed", "clip the torque to ActuatorLimits",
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
class FfPidParams(Validated):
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

    rule: str = p("double_pole", "-", "assumed (bandwidth of PdTRC's boundary layer)",
                  "gain rule", choices=FFPID_GAIN_RULES)
    bandwidth_scale: float = p(1.0, "-", "assumed", "multiplies the placed pole(s)",
                               lo=0, lo_open=True)
    kp: float = p(0.0, "N m s/rad", "assumed", "proportional gain (rule manual)", lo=0)
    ki: float = p(0.0, "N m/rad", "assumed", "integral gain (rule manual)", lo=0)
    kd: float = p(0.0, "N m s^2/rad", "assumed", "derivative gain (rule manual)", lo=0)
    derivative_time_constant: float = p(1e-3, "s", "assumed",
                                        "filter T_f of the derivative term (used if kd > 0)",
                                        lo=0, lo_open=True)
    anti_windup: str = p("back_calculation", "-", "assumed",
                         "integrator anti-windup at the torque limits",
                         choices=("back_calculation", "none"))
    tracking_time_ratio: float = p(1.0, "-", "assumed (T_t = T_i, Astrom-Hagglund)",
                                   "back-calculation time T_t as a multiple of T_i = K_p/K_i",
                                   lo=0, lo_open=True)

    def _check_relations(self) -> None:
        # back-calculation divides by K_i T_t, T_t = tracking_time_ratio K_p / K_i
        if self.rule == "manual" and self.anti_windup == "back_calculation" and \
                self.ki > 0 and not self.kp > 0:
            fail("FfPidParams", "kp", self.kp,
                 "(0, inf) N m s/rad with rule = 'manual', ki > 0 and anti_windup = "
                 "'back_calculation' (the tracking time T_t = tracking_time_ratio kp / ki "
                 "would be 0): set kp (before ki, with --set) or anti_windup = 'none'")


@dataclass(frozen=True)
class OfMpcParams(Validated):
    """Output-feedback linear MPC (the paper's OF-MPC baseline [39]).

    Model: the reduced descent model (paper eq. 7) discretised with a zero-order hold at
    ``period``, augmented with a constant drum-torque disturbance. Cost over ``horizon``
    steps: ``tracking_weight * (omega - omega_ref)^2 + torque_rate_weight * (Delta tau)^2``.
    Defaults from the sweep documented in ``OutputFeedbackMpcController``.
    """

    period: float = p(1e-3, "s", "assumed (1 kHz)", "control period h", lo=0, lo_open=True)
    horizon: int = p(20, "-", "assumed", "prediction and control horizon N (steps)", lo=1,
                     hi=500)
    tracking_weight: float = p(1.0, "1/(rad/s)^2", "assumed (normalisation)",
                               "weight q of the squared speed error", lo=0, lo_open=True)
    torque_rate_weight: float = p(1e-6, "1/(N m)^2", "tuned (sweep on d2, see docstring)",
                                  "weight r of the squared torque step", lo=0, lo_open=True)
    observer: str = p("kalman", "-", "assumed", "steady-state Kalman filter or Luenberger",
                      choices=MPC_OBSERVERS)
    omega_noise_std: float = p(1e-4, "rad/s", "assumed (encoder-speed noise floor)",
                               "speed-noise std of the Kalman filter (the descent adder uses "
                               "at least sensors.omega_noise_std)", lo=0, lo_open=True)
    disturbance_rate_std: float = p(13 * math.pi, "N m/s", "d2: max |d_dot| = 13 pi",
                                    "random-walk rate std of the disturbance (Kalman)",
                                    lo=0, lo_open=True)
    observer_pole: float = p(1139.0, "1/s", "assumed (the PdTDO's linear pole)",
                             "both estimator poles at exp(-observer_pole h) (Luenberger)",
                             lo=0, lo_open=True)
    solver: str = p("clarabel", "-", "assumed (interior point: bounds met to 1e-8)",
                    "QP solver", choices=MPC_SOLVERS)

    def _check_relations(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int):
            fail("OfMpcParams", "horizon", self.horizon, "an integer in [1, 500]")


# Landing-phase baselines: OF-MPC and FF-PID after touchdown (same honesty rule).

#: State observers of the landing OF-MPC.
LANDING_MPC_OBSERVERS = ("kalman", "luenberger")


@dataclass(frozen=True)
class LandingOfMpcParams(Validated):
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

    period: float = p(1e-3, "s", "assumed (1 kHz, as the descent OF-MPC)", "control period h",
                      lo=0, lo_open=True)
    horizon: int = p(20, "-", "assumed (as the descent OF-MPC)",
                     "prediction and control horizon N (steps)", lo=1, hi=200)
    force_scale: float = p(30.0, "N", "Bryson: the spec eps_F",
                           "acceptable force error |F_p - F_s|", lo=0, lo_open=True)
    velocity_scale: float = p(2.0, "m/s", "Bryson: about the touchdown speed (1.81 Moon, "
                              "2.73 Mars)", "acceptable |x1_dot|, |x2_dot| in the impact",
                              lo=0, lo_open=True)
    slack_scale: float = p(0.015, "m", "Bryson: x_p0 - valid_length_min",
                           "acceptable PAM slack |x1 - x2| (the fit's valid range)",
                           lo=0, lo_open=True)
    torque_step_scale: float = p(240.0, "N m", "Bryson: the torque range per period",
                                 "acceptable torque step per period", lo=0, lo_open=True)
    pressure_step_scale: float = p(6.0, "bar", "Bryson: the pressure range per period",
                                   "acceptable pressure step per period", lo=0, lo_open=True)
    observer: str = p("kalman", "-", "assumed (as the descent OF-MPC)",
                      "steady-state Kalman filter or Luenberger",
                      choices=LANDING_MPC_OBSERVERS)
    position_noise_std: float = p(1e-5, "m", "assumed (laser displacement sensor)",
                                  "noise std of x1, x2 (Kalman)", lo=0, lo_open=True)
    omega_noise_std: float = p(1e-4, "rad/s", "assumed (as the descent OF-MPC)",
                               "noise std of omega (Kalman; the adder uses at least "
                               "sensors.omega_noise_std)", lo=0, lo_open=True)
    force_noise_std: float = p(0.5, "N", "assumed (load cell)",
                               "noise std of F_p (Kalman; the adder uses at least "
                               "sensors.force_noise_std)", lo=0, lo_open=True)
    drum_disturbance_rate_std: float = p(13 * math.pi, "N m/s", "d2: max |d_dot| = 13 pi",
                                         "random-walk rate std of the drum disturbance "
                                         "(Kalman)", lo=0, lo_open=True)
    load_disturbance_rate_std: float = p(2000.0, "N/s", "assumed",
                                         "random-walk rate std of the load-force "
                                         "disturbance (Kalman)", lo=0, lo_open=True)
    observer_pole: float = p(500.0, "1/s", "assumed", "estimator poles (Luenberger)", lo=0,
                             lo_open=True)
    solver: str = p("clarabel", "-", "assumed (interior point)", "QP solver",
                    choices=MPC_SOLVERS)

    def _check_relations(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int):
            fail("LandingOfMpcParams", "horizon", self.horizon, "an integer in [1, 200]")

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
class LandingFfPidParams(Validated):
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

    rule: str = p("matched_bandwidth", "-", "assumed (the PdTRC poles, as the descent FF-PID)",
                  "gain rule", choices=LANDING_PID_RULES)
    bandwidth_scale: float = p(1.0, "-", "assumed", "multiplies the force-loop pole",
                               lo=0, lo_open=True)
    force_kp: float = p(0.0, "bar/N", "assumed", "proportional gain on e (rule manual)", lo=0)
    force_ki: float = p(0.0, "bar/(N s)", "assumed", "integral gain on e (rule manual)", lo=0)
    force_kd: float = p(0.0, "bar s/N", "assumed", "derivative gain on e (rule manual)", lo=0)
    motor_kp: float = p(0.0, "N m/m", "assumed", "gain on x1 - x2 (rule manual)", lo=0)
    motor_kd: float = p(0.0, "N m s/m", "assumed", "gain on x1_dot - x2_dot (rule manual)",
                        lo=0)
    filter_time_constant: float = p(1e-3, "s", "assumed (as sensors.derivative_time_constant)",
                                    "load-cell filter T_f of the P and D terms (used if "
                                    "force_kp or force_kd > 0)", lo=0, lo_open=True)
    tracking_time_ratio: float = p(1.0, "-", "assumed (T_t = the force loop's time constant)",
                                   "back-calculation time T_t as a multiple of "
                                   "1 / (K_c K_i)", lo=0, lo_open=True)


@dataclass(frozen=True)
class Specs(Validated):
    """Objectives of the paper (Section 2.3, 4)."""

    eps_v: float = p(5e-3, "m/s", "paper", "residual velocity bound", lo=0, lo_open=True)
    eps_F: float = p(30.0, "N", "paper", "residual force bound", lo=0, lo_open=True)
    stroke: float = p(0.08, "m", "paper (R-17)", "allowed support compression", lo=0, lo_open=True)


@dataclass(frozen=True)
class SgoParams(Validated):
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
