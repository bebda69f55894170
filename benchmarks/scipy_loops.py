"""The closed loops of ``bench_backends.py`` written by hand as ``solve_ivp`` right-hand sides.

Each loop is a class built from a ``RunConfig`` (:func:`sgo_drake.scenarios.resolve_run`)
that reads every number from ``config.params`` / ``config.scenario``, with ``y0()``,
``rhs(t, y)`` and ``grid_signals(t, y)`` (the logged signals on a time grid, for the check
against Drake). The equations are transcribed from the LeafSystems in
``sgo_drake/systems`` (docs/model.md), with their saturations and the one-sided support:

- ``PlainClosedLoop`` (from ``bench_descent``): descent, reduced plant eq. (7), PdTDO
  eq. (15), PdTRC eq. (22), torque saturation, d2.
- :class:`FfPidDescentLoop`: descent, reduced plant eq. (7), FF-PID with back-calculation
  anti-windup, torque saturation, d2.
- :class:`LandingLoop`: landing from touchdown, full plant (eqs. 8-10 and the support),
  impedance motor law eq. (26), PdT PAM law eq. (29), load-cell PdTDO.
- :class:`MissionLoop`: the drop from rest, full plant; PdTRC + PAM at ``u0`` until the
  touchdown event (x2 crossing 0 downward), then the landing laws; one load-cell observer
  for both phases (``build_mission(share_observer=True)``).

Only the options the benchmarked scenarios use are written out (continuous control, no
sensor noise, plant acceleration, no valve lag, no irregular load force, boundary-layer
PdTRC); any other setting is refused with a ValueError instead of being simulated wrongly.

Run ``python benchmarks/scipy_loops.py [LOOP ...]`` from the repository root to print the
differences to Drake's (Python) runs (:func:`check_against_drake`).
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np
from scipy.integrate import OdeSolution, solve_ivp
from scipy.optimize import OptimizeResult

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_descent import PlainClosedLoop  # noqa: E402

from sgo_drake.params import operating_point  # noqa: E402
from sgo_drake.systems.disturbances import DRUM_DISTURBANCES  # noqa: E402
from sgo_drake.systems.ff_pid_controller import ffpid_gains  # noqa: E402

__all__ = ["PlainClosedLoop", "FfPidDescentLoop", "LandingLoop", "MissionLoop", "LOOPS",
           "loop_config", "run", "check_against_drake"]


# --------------------------------------------------------------------------------------
# Shared pieces.


def _refuse_unsupported(config, plant: str, uses_pdtrc: bool = False) -> None:
    """ValueError for settings these hand-written loops do not implement."""
    p, sc = config.params, config.scenario
    s = p.sensors
    problems = []
    if config.plant != plant:
        problems.append(f"plant = {config.plant!r} (written for {plant!r})")
    if s.sample_period != 0:
        problems.append("sensors.sample_period > 0 (sampled control)")
    if s.omega_noise_std != 0 or s.force_noise_std != 0:
        problems.append("sensor noise")
    if s.acceleration_source != "plant":
        problems.append("sensors.acceleration_source = filtered")
    if p.pam.pressure_time_constant != 0:
        problems.append("pam.pressure_time_constant > 0 (valve lag)")
    if sc.disturbance.kind == "irregular":
        problems.append("the irregular load force")
    if uses_pdtrc and p.descent.law != "boundary_layer":
        problems.append("descent.law = strict")
    if problems:
        raise ValueError("scipy_loops implements the default sensing only; refused: "
                         + "; ".join(problems))


class _Rig:
    """Numbers of the rig, the actuators and the drum disturbance, as plain floats."""

    def _read_rig(self, config):
        p = config.params
        rig, lim = p.rig, p.limits
        self.R, self.r, self.c_r, self.M, self.g = rig.R, rig.r, rig.c_r, rig.M, rig.g
        self.J_L = (rig.J_r + rig.J_m) * rig.n ** 2 + (rig.m_c + rig.m_p) * rig.r * rig.R  # eq. 8
        self.J = self.J_L + rig.M * rig.r * rig.R  # eq. 7, load lumped in
        # the weight torque of cable and PAM, only if asked for
        self.tau_w = (rig.m_c + rig.m_p) * rig.g * rig.r if rig.include_cable_weight else 0.0
        self.tau_min, self.tau_max = lim.tau_min, lim.tau_max
        self.u_min, self.u_max = lim.u_min, lim.u_max
        self.saturate_torque = p.sensors.saturate_torque
        dist = config.scenario.disturbance
        kind = dist.kind if dist.kind in ("d1", "d2") else "none"
        # d = scale * sum A sin(2 pi f t), paper Section 4.1
        self.drum_terms = [(dist.scale * a, 2.0 * math.pi * f) for a, f in DRUM_DISTURBANCES[kind]]
        self.a_r = config.scenario.a_r
        self.h = config.scenario.h
        self.nfev = 0

    def disturbance(self, t):
        d = 0.0
        for amplitude, w in self.drum_terms:
            d += amplitude * math.sin(w * t)
        return d

    def saturated_torque(self, tau):
        """The builder's Saturation block (sensors.saturate_torque)."""
        if self.saturate_torque:
            return min(max(tau, self.tau_min), self.tau_max)
        return tau


class _FullPlantLaws(_Rig):
    """Full plant (eqs. 8, 9, 10, support), load-cell PdTDO, and the landing laws."""

    def _read_full(self, config):
        self._read_rig(config)
        p = config.params
        pam, sup, obs, ld = p.pam, p.support, p.observer, p.landing
        # PAM force map f_y, eq. (10)
        self.x_p0 = pam.x_p0
        self.f1, self.f2 = pam.f1, pam.f2
        self.b11, self.b12, self.b21, self.b22 = pam.b11, pam.b12, pam.b21, pam.b22
        self.k11, self.k12, self.k21, self.k22 = pam.k11, pam.k12, pam.k21, pam.k22
        # one-sided support (docs/model.md 2.3); the PAM law's nominal support is the same
        self.k_l, self.c_l = sup.k_l, sup.c_l
        # PdTDO, eq. (15): literal constant gain G or the tangent-type gain
        self.obs_base = math.pi / (2.0 * obs.delta_o * obs.T_o)
        self.obs_G = self.obs_base * (1.0 / obs.eps_o + obs.eps_o)
        self.eps_o = obs.eps_o
        self.tangent_gain = obs.gain_form == "tangent"
        # impedance law, eqs. (25), (26)
        self.k_p, self.k_v = ld.k_p, ld.k_v
        # PdT PAM law, eqs. (28), (29), R-13 .. R-15
        op = operating_point(p, self.a_r)  # F_s, u0, K_a, K_b, K_c of eq. (11)
        self.F_s, self.u0 = op.F_s, op.u0
        self.K_a, self.K_b, self.K_c = op.K_a, op.K_b, op.K_c
        self.gamma = ld.gamma
        self.c_L = math.pi / (ld.eta_L * ld.T_d * math.sqrt(ld.alpha * ld.beta))
        self.V_lo, self.V_hi = 1.0 - ld.eta_L / 2.0, 1.0 + ld.eta_L / 2.0
        self.V_alpha, self.V_beta = ld.alpha, ld.beta
        self.phi = ld.boundary_layer
        self.x2_star = -self.M * self.a_r / self.k_l if ld.shifted_surface else 0.0

    # -- plant ----------------------------------------------------------------------

    def pam_force(self, x1, x1_dot, x2, x2_dot, u):
        """F_p = max(0, f_y(x_p, x_p_dot, u)), x_p = x_p0 + x1 - x2 (eq. 10)."""
        x_p = self.x_p0 + (x1 - x2)
        v = x1_dot - x2_dot
        f_y = ((self.f1 + self.f2 * u) + (self.b11 + self.b12 * u) * v
               + (self.b21 + self.b22 * u) * v * v
               + (self.k11 + self.k12 * u) * x_p + (self.k21 + self.k22 * u) * x_p * x_p)
        return f_y if f_y > 0.0 else 0.0

    def support_force(self, x2, x2_dot):
        """F_g = max(0, -k_l x2 - c_l x2_dot) if x2 < 0 else 0: never pulls."""
        if x2 < 0.0:
            push = -self.k_l * x2 - self.c_l * x2_dot
            return push if push > 0.0 else 0.0
        return 0.0

    def observer_rate(self, d_hat, d_ap):
        """d_hat_dot of eq. (15) for e = d_hat - d_ap."""
        e = d_hat - d_ap
        shape = e / (abs(e) + self.eps_o)
        if self.tangent_gain:
            return -self.obs_base * (1.0 / self.eps_o + self.eps_o * e * e) * shape
        return -self.obs_G * shape

    # -- landing laws -----------------------------------------------------------------

    def impedance_torque(self, x1, x1_dot, x2, x2_dot, F_p, d_hat):
        """Eq. (26) with the target of eq. (25) (R-11), before saturation."""
        x1_ddot_target = -self.k_v * (x1_dot - x2_dot) - self.k_p * (x1 - x2)
        return (self.r * F_p + self.J_L / self.R * x1_ddot_target
                + self.c_r / self.R * x1_dot - d_hat + self.tau_w)

    def pdt_pam_pressure(self, x1, x1_dot, x2, x2_dot):
        """Eq. (29) with R-13 and the shifted surface s2 of eq. (28), clipped to the limits."""
        s2 = x2_dot + self.gamma * (x2 - self.x2_star)
        if self.phi > 0.0:  # boundary layer: the value at phi times s2 / phi inside
            m = max(abs(s2), self.phi)
            reaching = self.c_L * (self.V_alpha * m ** self.V_lo
                                   + self.V_beta * m ** self.V_hi) * s2 / m
        elif s2 != 0.0:
            a = abs(s2)
            reaching = self.c_L * (self.V_alpha * a ** self.V_lo
                                   + self.V_beta * a ** self.V_hi) * math.copysign(1.0, s2)
        else:
            reaching = 0.0
        f_g_bar = self.support_force(x2, x2_dot)
        M = self.M
        du = (M * self.g - self.F_s - self.K_a * (x1 - x2) - self.K_b * (x1_dot - x2_dot)
              - f_g_bar - M * self.gamma * x2_dot - M * reaching) / self.K_c
        return min(max(self.u0 + du, self.u_min), self.u_max)

    def landing_commands(self, t, x1, omega, x2, x2_dot, d_hat):
        """(tau applied, u, F_p) of the landing laws at a state."""
        x1_dot = self.R * omega
        u = self.pdt_pam_pressure(x1, x1_dot, x2, x2_dot)
        F_p = self.pam_force(x1, x1_dot, x2, x2_dot, u)
        tau = self.saturated_torque(self.impedance_torque(x1, x1_dot, x2, x2_dot, F_p, d_hat))
        return tau, u, F_p

    def full_rates(self, t, y, tau, u, F_p):
        """(y_dot, omega_dot, F_g) of the full plant and the load-cell observer."""
        x1, omega, x2, x2_dot, d_hat = y
        F_g = self.support_force(x2, x2_dot)
        d = self.disturbance(t)
        omega_dot = (tau + d - self.c_r * omega - self.tau_w - self.r * F_p) / self.J_L  # eq. 8
        x2_ddot = (F_p + F_g) / self.M - self.g  # eq. 9, no load force
        # load-cell observer (docs/model.md 3.2): the plant's omega_dot, F_p and applied tau
        d_ap = self.J_L * omega_dot + self.c_r * omega + self.r * F_p + self.tau_w - tau
        y_dot = np.array([self.R * omega, omega_dot, x2_dot, x2_ddot,
                          self.observer_rate(d_hat, d_ap)])
        return y_dot, omega_dot, F_g


def _pdtrc_numbers(obj, config):
    """PdTRC (eq. 22) gains of config onto obj: c_p, the weights a, b, delta, k, eta."""
    ctl = config.params.descent
    obj.c_p = math.pi / (ctl.delta * ctl.T_p * math.sqrt(ctl.alpha * ctl.beta))
    obj.pdt_a = ctl.alpha * ctl.lam ** (1.0 - ctl.delta / 2.0)
    obj.pdt_b = ctl.beta * ctl.lam ** (1.0 + ctl.delta / 2.0)
    obj.delta, obj.k_sw, obj.eta_bl = ctl.delta, ctl.k, ctl.eta_bl


def _pdtrc_torque(obj, omega, omega_ref, omega_ref_dot, d_hat):
    """Eq. (22), |w| -> max(|w|, eta_bl) (R-8), plus Y_hat of eq. (21) (reduced J), unclipped."""
    w = omega - omega_ref
    s = max(abs(w), obj.eta_bl)
    feedback = (-obj.c_p * (obj.pdt_a * s ** -obj.delta + obj.pdt_b * s ** obj.delta) * w
                - obj.k_sw * w / s)
    y_hat = (obj.J * omega_ref_dot + obj.c_r * omega_ref + obj.M * obj.g * obj.r + obj.tau_w
             - d_hat)
    return feedback + y_hat


# --------------------------------------------------------------------------------------
# The loops.


class FfPidDescentLoop(_Rig):
    """Descent: reduced plant (eq. 7), FF-PID, back-calculation anti-windup, saturation.

    State y = [x1 (m), omega (rad/s), q (rad)] (+ z (rad/s) when K_d > 0).
    """

    def __init__(self, config):
        _refuse_unsupported(config, "reduced")
        self._read_rig(config)
        p = config.params
        f = p.ffpid
        # the gain rule's numbers (ffpid_gains: poles placed from the PdTRC / PdTDO poles)
        self.kp, self.ki, self.kd = ffpid_gains(p.rig, p.descent, f, p.observer)
        self.has_derivative = self.kd > 0.0
        self.T_f = f.derivative_time_constant
        self.back_calculation = f.anti_windup == "back_calculation" and self.ki > 0.0
        self.T_t = f.tracking_time_ratio * self.kp / self.ki if self.ki > 0.0 else math.inf
        self.omega_ref_dot = -self.a_r / self.R  # up positive, the load goes down

    def y0(self):
        # descent equilibrium: at rest at h, integrator 0 (and z = omega = 0)
        return np.array([self.h, 0.0, 0.0] + ([0.0] if self.has_derivative else []))

    def laws(self, t, y):
        """(omega_dot, tau applied, tau unsaturated, w, filtered derivative)."""
        omega = y[1]
        omega_ref = self.omega_ref_dot * t
        w = omega - omega_ref
        tau_ff = (self.J * self.omega_ref_dot + self.c_r * omega_ref + self.M * self.g * self.r
                  + self.tau_w)
        w_rate = (w - y[3]) / self.T_f if self.has_derivative else 0.0
        tau_unsat = tau_ff - (self.kp * w + self.ki * y[2] + self.kd * w_rate)
        tau = self.saturated_torque(tau_unsat)
        # eq. (7), no load force
        omega_dot = (tau + self.disturbance(t) - self.c_r * omega - self.M * self.g * self.r
                     - self.tau_w) / self.J
        return omega_dot, tau, tau_unsat, w, w_rate

    def rhs(self, t, y):
        self.nfev += 1
        omega_dot, tau, tau_unsat, w, w_rate = self.laws(t, y)
        q_dot = w
        if self.back_calculation:  # bleed the integral while the torque is clipped
            q_dot -= (tau - tau_unsat) / (self.ki * self.T_t)
        rates = [self.R * y[1], omega_dot, q_dot]
        if self.has_derivative:
            rates.append(w_rate)
        return np.array(rates)

    def grid_signals(self, t, y):
        out = {"x1": y[0], "omega": y[1], "omega_dot": [], "F_p": [], "tau": []}
        for ti, yi in zip(t, y.T):
            omega_dot, tau, *_ = self.laws(ti, yi)
            out["omega_dot"].append(omega_dot)
            out["F_p"].append(self.M * (self.g + self.R * omega_dot))  # load cell, no d_load
            out["tau"].append(tau)
        return {k: np.asarray(v, float) for k, v in out.items()}


class LandingLoop(_FullPlantLaws):
    """Landing from touchdown: full plant, impedance law (26), PdT PAM law (29), PdTDO.

    State y = [x1 (m), omega (rad/s), x2 (m), x2_dot (m/s), d_hat (N m)]; the run starts
    at ``touchdown_state``: x1 = x2 = 0, both moving down at sqrt(2 a_r h), d_hat = 0.
    """

    def __init__(self, config):
        _refuse_unsupported(config, "full")
        if config.pam_law != "pdt":
            raise ValueError("LandingLoop implements pam_law = 'pdt' (eq. 29) only")
        if config.scenario.start == "rest":
            raise ValueError("LandingLoop starts at touchdown, not at rest on the support")
        self._read_full(config)

    def y0(self):
        v = math.sqrt(2.0 * self.a_r * self.h)  # touchdown speed of an ideal descent
        return np.array([0.0, -v / self.R, 0.0, -v, 0.0])

    def rhs(self, t, y):
        self.nfev += 1
        tau, u, F_p = self.landing_commands(t, y[0], y[1], y[2], y[3], y[4])
        return self.full_rates(t, y, tau, u, F_p)[0]

    def commands(self, t, y):
        return self.landing_commands(t, y[0], y[1], y[2], y[3], y[4])

    def grid_signals(self, t, y):
        return _full_grid_signals(self, t, y)


class MissionLoop(_FullPlantLaws):
    """The drop mission: descent laws until touchdown, then the landing laws.

    Descent: PdTRC (eq. 22, reference omega_ref = -a_r t / R) fed by the load-cell
    observer, PAM held at u0. Touchdown: x2 crossing 0 downward (:meth:`touchdown`, a
    terminal event); :func:`run` then restarts with ``landed = True`` (impedance law and
    PdT PAM law, the same observer state). State as :class:`LandingLoop`; the run starts
    at the descent equilibrium (R-4): at rest at h, x1 = x2 = h, d_hat = 0.
    """

    def __init__(self, config):
        _refuse_unsupported(config, "full", uses_pdtrc=True)
        if config.pam_law != "pdt":
            raise ValueError("MissionLoop implements pam_law = 'pdt' (eq. 29) only")
        if config.scenario.start != "equilibrium":
            raise ValueError("MissionLoop starts at the descent equilibrium only")
        self._read_full(config)
        _pdtrc_numbers(self, config)
        self.omega_ref_dot = -self.a_r / self.R
        self.landed = False
        self.touchdown_time = None

    def y0(self):
        return np.array([self.h, 0.0, self.h, 0.0, 0.0])

    def touchdown(self, t, y):
        """Event: x2, crossing 0 downward ends the descent."""
        return y[2]

    touchdown.terminal = True
    touchdown.direction = -1

    def events(self):
        return [] if self.landed else [self.touchdown]

    def descent_commands(self, t, x1, omega, x2, x2_dot, d_hat):
        """(tau applied, u, F_p) of the descent: PdTRC on the shared d_hat, PAM at u0."""
        tau = self.saturated_torque(
            _pdtrc_torque(self, omega, self.omega_ref_dot * t, self.omega_ref_dot, d_hat))
        u = self.u0
        F_p = self.pam_force(x1, self.R * omega, x2, x2_dot, u)
        return tau, u, F_p

    def rhs(self, t, y):
        self.nfev += 1
        if self.landed:
            tau, u, F_p = self.landing_commands(t, y[0], y[1], y[2], y[3], y[4])
        else:
            tau, u, F_p = self.descent_commands(t, y[0], y[1], y[2], y[3], y[4])
        return self.full_rates(t, y, tau, u, F_p)[0]

    def commands(self, t, y):
        landed = self.touchdown_time is not None and t > self.touchdown_time
        law = self.landing_commands if landed else self.descent_commands
        return law(t, y[0], y[1], y[2], y[3], y[4])

    def grid_signals(self, t, y):
        return _full_grid_signals(self, t, y)


def _full_grid_signals(model, t, y):
    """Logged signals of a full-plant loop on the grid t (y: the states there)."""
    out = {"x1": y[0], "omega": y[1], "x2": y[2], "x2_dot": y[3], "d_hat": y[4],
           "omega_dot": [], "F_p": [], "F_g": [], "tau": [], "u": []}
    for ti, yi in zip(t, y.T):
        tau, u, F_p = model.commands(ti, yi)
        _, omega_dot, F_g = model.full_rates(ti, yi, tau, u, F_p)
        for name, value in (("omega_dot", omega_dot), ("F_p", F_p), ("F_g", F_g),
                            ("tau", tau), ("u", u)):
            out[name].append(value)
    return {k: np.asarray(v, float) for k, v in out.items()}


def _plain_grid_signals(model, t, y):
    """Logged signals of bench_descent's PlainClosedLoop on the grid t."""
    out = {"x1": y[0], "omega": y[1], "d_hat": y[2], "omega_dot": [], "tau": []}
    for ti, yi in zip(t, y.T):
        omega_dot, tau = model.signals(ti, yi[1], yi[2])
        out["omega_dot"].append(omega_dot)
        out["tau"].append(tau)
    out = {k: np.asarray(v, float) for k, v in out.items()}
    out["F_p"] = model.M * (model.g + model.R * out["omega_dot"])
    return out


# --------------------------------------------------------------------------------------
# Running them.


def run(model, t_final, rtol=1e-6, atol=1e-6, method="RK45", max_step=np.inf):
    """solve_ivp of ``model`` from its y0 over [0, t_final], dense output on.

    A :class:`MissionLoop` is integrated in two pieces, as Drake's PhaseSupervisor switches:
    the descent until the touchdown event, then the landing laws from the event's state.
    The result's ``sol`` covers both, ``t_events`` holds the touchdown time, ``nfev`` counts
    both pieces. Raises RuntimeError if solve_ivp fails.
    """
    model.nfev = 0
    options = dict(method=method, rtol=rtol, atol=atol, max_step=max_step, dense_output=True)
    if not isinstance(model, MissionLoop):
        sol = solve_ivp(model.rhs, (0.0, t_final), model.y0(), **options)
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed: {sol.message}")
        return sol
    model.landed, model.touchdown_time = False, None
    descent = solve_ivp(model.rhs, (0.0, t_final), model.y0(), events=model.events(),
                        **options)
    if not descent.success:
        raise RuntimeError(f"solve_ivp {method} (descent) failed: {descent.message}")
    if descent.status != 1:  # no touchdown before t_final
        return descent
    t_td = float(descent.t_events[0][0])
    model.landed, model.touchdown_time = True, t_td
    landing = solve_ivp(model.rhs, (t_td, t_final), descent.y_events[0][0], **options)
    model.landed = False
    if not landing.success:
        raise RuntimeError(f"solve_ivp {method} (landing) failed: {landing.message}")
    pieces = (descent.sol, landing.sol)
    ts = np.concatenate([descent.sol.ts, landing.sol.ts[1:]])
    dense = OdeSolution(ts, [i for s in pieces for i in s.interpolants])
    return OptimizeResult(
        t=np.concatenate([descent.t, landing.t[1:]]),
        y=np.concatenate([descent.y, landing.y[:, 1:]], axis=1), sol=dense,
        t_events=[np.array([t_td])], nfev=descent.nfev + landing.nfev,
        njev=descent.njev + landing.njev, nlu=descent.nlu + landing.nlu,
        status=landing.status, message=landing.message, success=True)


#: loop name -> (scenario, controller, plant, disturbance or None: the scenario's, class)
LOOPS = {
    "descent-moon pdtrc reduced d2": ("descent-moon", "pdtrc", "reduced", "d2", PlainClosedLoop),
    "landing-moon pdtrc full": ("landing-moon", "pdtrc", "full", None, LandingLoop),
    "mission-moon pdtrc full": ("mission-moon", "pdtrc", "full", None, MissionLoop),
    "descent-moon ffpid reduced d2": ("descent-moon", "ffpid", "reduced", "d2",
                                      FfPidDescentLoop),
}

#: signals compared with Drake's log
CHECKED_SIGNALS = ("x1", "omega", "x2", "x2_dot", "d_hat", "F_p", "tau", "u")


def loop_config(name, t_final=None, overrides=()):
    """The RunConfig of loop ``name`` (a key of :data:`LOOPS`)."""
    from sgo_drake.scenarios import resolve_run

    scenario, controller, plant, disturbance, _ = LOOPS[name]
    return resolve_run(scenario, controller=controller, plant=plant, disturbance=disturbance,
                       t_final=t_final, overrides=list(overrides))


def make_model(name, config):
    return LOOPS[name][4](config)


def model_signals(model, t, y):
    if isinstance(model, PlainClosedLoop):
        return _plain_grid_signals(model, t, y)
    return model.grid_signals(t, y)


def compare_with_result(model, sol, result) -> dict:
    """signal -> (max |scipy - Drake| on Drake's log grid, the signal's range in Drake)."""
    t = result.t
    ours = model_signals(model, t, sol.sol(t))
    out = {}
    for name in CHECKED_SIGNALS:
        if name in ours and name in result:
            drake = result[name]
            span = float(np.max(drake) - np.min(drake))
            out[name] = (float(np.max(np.abs(ours[name] - drake))), span)
    return out


def check_against_drake(name, t_final=None, rtol=1e-6, atol=1e-6, method="RK45",
                        max_step=np.inf) -> dict:
    """Simulate loop ``name`` with Drake (python backend) and with solve_ivp; print and
    return the largest differences on Drake's 1 ms log grid.

    Two pairs of runs: *default* (Drake at the scenario's SimulatorConfig, runge_kutta3 at
    accuracy 1e-6; solve_ivp ``method`` at ``rtol``/``atol``), where the difference is
    mostly the two integrators' errors, and *tight* (Drake runge_kutta5 at accuracy 1e-10;
    solve_ivp DOP853 at rtol = atol = 1e-10), where what is left is a difference of the
    equations. The tight solve_ivp run is also the reference the default runs are measured
    against (which of the two integrators the default difference comes from).

    Returns signal -> dict(range, default, tight, drake_error, scipy_error): max abs values.
    """
    from sgo_drake.analysis.simulate import simulate
    from sgo_drake.params import copy_simulator_config
    from sgo_drake.scenarios import build

    config = loop_config(name, t_final)
    start = time.perf_counter()
    drake = simulate(build(config), backend="python")
    drake_wall = time.perf_counter() - start
    tight_config = copy_simulator_config(config.scenario.simulator_config)
    tight_config.integration_scheme, tight_config.accuracy = "runge_kutta5", 1e-10
    drake_tight = simulate(build(config), config=tight_config, backend="python")
    tf = drake.info["t_final"]
    model = make_model(name, config)
    start = time.perf_counter()
    sol = run(model, tf, rtol=rtol, atol=atol, method=method, max_step=max_step)
    scipy_wall = time.perf_counter() - start
    touchdown = sol.t_events[0][0] if isinstance(model, MissionLoop) else None
    tight = run(model, tf, rtol=1e-10, atol=1e-10, method="DOP853")
    t = drake.t
    ours = model_signals(model, t, sol.sol(t))
    reference = model_signals(model, t, tight.sol(t))
    ours_tight = model_signals(model, drake_tight.t, tight.sol(drake_tight.t))
    print(f"## {name}: Drake python {drake_wall:.2f} s, solve_ivp {method} {scipy_wall:.2f} s "
          f"(rtol {rtol:g}, atol {atol:g}, max_step {max_step:g}); max abs differences "
          f"on Drake's log grid\n")
    if touchdown is not None:
        from sgo_drake.analysis.landing_metrics import find_touchdown

        print(f"touchdown: solve_ivp event {touchdown:.9f} s, DOP853 1e-10 event "
              f"{tight.t_events[0][0]:.9f} s, Drake (from its log) "
              f"{find_touchdown(drake):.9f} s\n")
    diffs = {}
    rows = []
    for k in CHECKED_SIGNALS:
        if k not in ours or k not in drake:
            continue
        span = float(np.max(drake[k]) - np.min(drake[k]))
        row = dict(range=span,
                   default=float(np.max(np.abs(ours[k] - drake[k]))),
                   tight=float(np.max(np.abs(ours_tight[k] - drake_tight[k]))),
                   drake_error=float(np.max(np.abs(drake[k] - reference[k]))),
                   scipy_error=float(np.max(np.abs(ours[k] - reference[k]))))
        diffs[k] = row
        relative = f"{row['default'] / span:.1e}" if span > 1e-9 else "n/a (constant)"
        rows.append([k, f"{span:.4g}", f"{row['default']:.2e}", relative,
                     f"{row['tight']:.2e}", f"{row['drake_error']:.2e}",
                     f"{row['scipy_error']:.2e}"])
    header = ["signal", "range in Drake", "default: scipy - Drake", "/ range",
              "tight: scipy - Drake", "Drake default - ref", "scipy default - ref"]
    print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()
    return diffs


if __name__ == "__main__":
    for loop in (sys.argv[1:] or LOOPS):
        check_against_drake(loop)
