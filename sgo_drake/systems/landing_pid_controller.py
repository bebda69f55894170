"""Feedforward PID of the landing buffering phase: the paper's FF-PID baseline after touchdown.

PAM: PID on the load-cell force error for the pressure, about ``u0``. Motor: the
feedforward ``r F_p`` plus PD on the PAM slack ``x1 - x2``. No disturbance observer.
Gains from :func:`landing_pid_gains` (the poles of the PdTRC laws it is compared with).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydrake.systems.framework import LeafSystem_

from sgo_drake.scalar import clip, template_system
from sgo_drake.params import LandingFfPidParams
from sgo_drake.params import (ActuatorLimits, DescentControllerParams, LandingControllerParams,
                              OperatingPoint, RigParams)
from sgo_drake.systems.checks import OPERATING_POINT_HINT, expect_instance, expect_instances
from sgo_drake.systems.pdt_descent_controller import closed_loop_pole


@dataclass(frozen=True)
class LandingPidGains:
    """Gains of :class:`LandingPidController`.

    ``force_kp`` [bar/N], ``force_ki`` [bar/(N s)], ``force_kd`` [bar s/N] act on the force
    error; ``motor_kp`` [N m/m], ``motor_kd`` [N m s/m] on the PAM slack and its rate.
    """

    force_kp: float
    force_ki: float
    force_kd: float
    motor_kp: float
    motor_kd: float


def landing_pid_gains(rig: RigParams = RigParams(),
                      landing: LandingControllerParams = LandingControllerParams(),
                      descent: DescentControllerParams = DescentControllerParams(),
                      pid: LandingFfPidParams = LandingFfPidParams(),
                      operating_point: OperatingPoint | None = None) -> LandingPidGains:
    """The gains of ``pid.rule``.

    ``matched_bandwidth`` (default):

    - Motor PD: ``motor_kp = J_L k_p / R``, ``motor_kd = J_L k_v / R`` (about
      6803 N m/m and 299 N m s/m). With the feedforward ``r F_p`` the drum obeys
      ``x1_ddot = -k_v e_dot - k_p e - (c_r / J_L) x1_dot`` (``e = x1 - x2``): the impedance
      law (eq. 25) without its friction term and without ``d_hat``, i.e. the same poles
      (-32.1 and -77.9 1/s with the defaults) and no disturbance estimate.
    - Force PID: with the ideal pressure (``pam.pressure_time_constant = 0``) the force map
      is static, ``F_p = A(x_p, x_p_dot) + K_c u`` to first order, so under
      ``u = u0 - K_i q``, ``q_dot = e`` the force error obeys ``e_dot = -K_c K_i e + A_dot``:
      one root, at ``-K_c K_i``. The rule puts it at ``-p``, ``p = bandwidth_scale * p_bl``
      with ``p_bl`` the PdTRC boundary-layer pole (about 815.8 1/s, the rule of the descent
      FF-PID): ``K_i = p / K_c`` (about 4.18 bar/(N s) with ``K_c = 195.1 N/bar``).
      ``K_p = K_d = 0``: a proportional term on the unfiltered force would close an
      algebraic loop through the static map (it only rescales ``p`` on a filtered one, and
      a derivative adds a root at the filter pole). Under a valve lag ``T_u > 0`` the
      loop is ``T_u s^2 + s + K_c K_i`` (zeta = 0.1 at ``T_u = 30 ms``): use ``manual``.

    ``manual``: the five gains of ``pid`` as given.

    Raises ValueError if ``operating_point`` is None for ``matched_bandwidth`` (``K_c``).
    """
    if pid.rule == "manual":
        return LandingPidGains(pid.force_kp, pid.force_ki, pid.force_kd, pid.motor_kp,
                               pid.motor_kd)
    if not isinstance(operating_point, OperatingPoint):
        raise ValueError(f"landing_pid_gains operating_point = {operating_point!r} is invalid: "
                         "the matched_bandwidth rule needs the OperatingPoint (K_c)")
    p = -closed_loop_pole(rig, descent) * pid.bandwidth_scale
    inertia = rig.J_L / rig.R
    return LandingPidGains(force_kp=0.0, force_ki=p / operating_point.K_c, force_kd=0.0,
                           motor_kp=inertia * landing.k_p, motor_kd=inertia * landing.k_v)


@template_system("LandingPidController_", __name__)
def LandingPidController_(T):
    class Impl(LeafSystem_[T]):
        """FF-PID after touchdown: force PID on the PAM, slack PD plus ``r F_p`` on the motor.

        With ``e = F_p - F_s`` (``cable_force`` is the measured ``F_p``)::

            tau   = r F_p + tau_w - motor_kp (x1 - x2) - motor_kd (x1_dot - x2_dot)
            u_lin = u0 - force_kp e_f - force_ki q - force_kd (e_f - z) / T_f
            u     = clip(u_lin, u_min, u_max)                         (pressure_command)
            q_dot = e + (u_lin - u_applied) / (force_ki T_t)          (back-calculation)
            e_f_dot = (e - e_f) / T_f,   z_dot = (e_f - z) / T_f

        ``e_f`` is the load-cell error low-passed with ``T_f = pid.filter_time_constant``
        (a state only when ``force_kp > 0`` or ``force_kd > 0``), ``z`` a second stage (only
        when ``force_kd > 0``) so that the derivative ``(e_f - z) / T_f`` has no direct
        feedthrough of the force. ``tau_w = rig.drum_weight_torque`` (R-3).

        ``u_applied`` is the pressure actually commanded to the rig: this law's own output
        in a landing run, ``u0`` before touchdown in a mission. The back-calculation
        (time constant ``T_t = tracking_time_ratio / (K_c force_ki)``, the force loop's own
        time constant by default) bleeds the integrator towards it, so the integrator does
        not wind up at the pressure limits and the switch at touchdown is bumpless. With
        ``force_ki = 0`` there is no integrator state and ``u_applied`` is ignored.

        No torque saturation here (the builder clips it); no observer.

        Args:
            rig: nominal rig (``r``, ``R``, ``J_L``).
            landing: the PdTRC landing parameters (the ``matched_bandwidth`` motor poles).
            descent: the PdTRC descent parameters (the force-loop bandwidth of the rule).
            pid: :class:`~sgo_drake.params.LandingFfPidParams`.
            limits: pressure limits ``u_min``, ``u_max`` (bar).
            operating_point: ``F_s``, ``u0``, ``K_c`` of the gravity target (required).

        Input ports:
            x1 (m), x1_dot (m/s), x2 (m), x2_dot (m/s): drum-side point and load.
            cable_force (N): measured PAM force F_p.
            pressure_applied (bar): pressure commanded to the rig (anti-windup).

        Output ports:
            tau (N m): motor torque (feedthrough of the x inputs and cable_force).
            pressure_command (bar): ``u`` (state only: no direct feedthrough).
            pressure_unsaturated (bar): ``u_lin`` (state only).
            force_error (N): ``e`` (feedthrough of cable_force).

        Supports float, AutoDiffXd, Expression.
        """

        def _construct(self, rig: RigParams = RigParams(),
                       landing: LandingControllerParams = LandingControllerParams(),
                       descent: DescentControllerParams = DescentControllerParams(),
                       pid: LandingFfPidParams = LandingFfPidParams(),
                       limits: ActuatorLimits = ActuatorLimits(),
                       operating_point: OperatingPoint = None, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            name = "LandingPidController"
            expect_instances(name, ("rig", rig, RigParams),
                             ("landing", landing, LandingControllerParams),
                             ("descent", descent, DescentControllerParams),
                             ("pid", pid, LandingFfPidParams),
                             ("limits", limits, ActuatorLimits))
            expect_instance(name, "operating_point", operating_point, OperatingPoint,
                            hint=OPERATING_POINT_HINT)
            op = operating_point
            if not math.isfinite(op.K_c) or op.K_c == 0:
                raise ValueError(f"{name} operating_point.K_c = {op.K_c!r} N/bar is invalid: "
                                 "allowed values are finite and non-zero")
            self.rig, self.landing, self.descent = rig, landing, descent
            self.pid, self.limits, self.operating_point = pid, limits, op
            self.gains = landing_pid_gains(rig, landing, descent, pid, op)
            g = self.gains
            self.has_integral = g.force_ki > 0
            self.has_filter = g.force_kp > 0 or g.force_kd > 0
            self.has_derivative = g.force_kd > 0
            self.tracking_time = (pid.tracking_time_ratio / (abs(op.K_c) * g.force_ki)
                                  if self.has_integral else math.inf)
            # state layout: [q] if integral, then [e_f] if filter, then [z] if derivative
            self._iq = 0 if self.has_integral else None
            self._ief = int(self.has_integral) if self.has_filter else None
            self._iz = (int(self.has_integral) + 1) if self.has_derivative else None
            self.num_states = int(self.has_integral) + int(self.has_filter) + \
                int(self.has_derivative)
            #: names of the continuous states, in order (read by the linear analysis)
            self.state_names = tuple(n for n, on in (("q", self.has_integral),
                                                      ("e_f", self.has_filter),
                                                      ("z", self.has_derivative)) if on)

            self.x1_port = self.DeclareVectorInputPort("x1", 1)
            self.x1_dot_port = self.DeclareVectorInputPort("x1_dot", 1)
            self.x2_port = self.DeclareVectorInputPort("x2", 1)
            self.x2_dot_port = self.DeclareVectorInputPort("x2_dot", 1)
            self.cable_force_port = self.DeclareVectorInputPort("cable_force", 1)
            self.pressure_applied_port = self.DeclareVectorInputPort("pressure_applied", 1)
            if self.num_states:
                self.DeclareContinuousState(self.num_states)

            def tickets(*ports):
                return {self.input_port_ticket(p.get_index()) for p in ports}

            motor = tickets(self.x1_port, self.x1_dot_port, self.x2_port, self.x2_dot_port,
                            self.cable_force_port)
            state = {self.all_state_ticket()}
            self.tau_port = self.DeclareVectorOutputPort("tau", 1, self._calc_tau, motor)
            self.pressure_command_port = self.DeclareVectorOutputPort(
                "pressure_command", 1, self._calc_pressure_command, state)
            self.pressure_unsaturated_port = self.DeclareVectorOutputPort(
                "pressure_unsaturated", 1, self._calc_pressure_unsaturated, state)
            self.force_error_port = self.DeclareVectorOutputPort(
                "force_error", 1, self._calc_force_error, tickets(self.cable_force_port))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.landing, other.descent, other.pid,
                            other.limits, other.operating_point, converter=converter)

        # -- the law ------------------------------------------------------------------

        def _state(self, context, index):
            if index is None:
                return 0.0
            return context.get_continuous_state_vector().GetAtIndex(index)

        def force_error(self, context):
            """e = F_p - F_s [N]."""
            return self.cable_force_port.Eval(context)[0] - self.operating_point.F_s

        def tau(self, context):
            """r F_p + tau_w - motor_kp (x1 - x2) - motor_kd (x1_dot - x2_dot) [N m]."""
            g, rig = self.gains, self.rig
            slack = self.x1_port.Eval(context)[0] - self.x2_port.Eval(context)[0]
            rate = self.x1_dot_port.Eval(context)[0] - self.x2_dot_port.Eval(context)[0]
            return (rig.r * self.cable_force_port.Eval(context)[0] + rig.drum_weight_torque
                    - g.motor_kp * slack - g.motor_kd * rate)

        def pressure_unsaturated(self, context):
            """u0 - force_kp e_f - force_ki q - force_kd (e_f - z) / T_f [bar] (state only)."""
            g = self.gains
            u = self.operating_point.u0
            if self.has_integral:
                u = u - g.force_ki * self._state(context, self._iq)
            if self.has_filter:
                e_f = self._state(context, self._ief)
                u = u - g.force_kp * e_f
                if self.has_derivative:
                    z = self._state(context, self._iz)
                    u = u - g.force_kd * (e_f - z) / self.pid.filter_time_constant
            return u

        def pressure_command(self, context):
            """clip(u_lin, u_min, u_max) [bar]."""
            return clip(self.pressure_unsaturated(context), self.limits.u_min,
                        self.limits.u_max)

        def DoCalcTimeDerivatives(self, context, derivatives):
            if not self.num_states:
                return
            e = self.force_error(context)
            out = derivatives.get_mutable_vector()
            T_f = self.pid.filter_time_constant
            if self.has_integral:
                u_lin = self.pressure_unsaturated(context)
                u_a = self.pressure_applied_port.Eval(context)[0]
                out.SetAtIndex(self._iq, e + (u_lin - u_a) / (self.gains.force_ki
                                                              * self.tracking_time))
            if self.has_filter:
                e_f = self._state(context, self._ief)
                out.SetAtIndex(self._ief, (e - e_f) / T_f)
                if self.has_derivative:
                    out.SetAtIndex(self._iz, (e_f - self._state(context, self._iz)) / T_f)

        # -- outputs ------------------------------------------------------------------

        def _calc_tau(self, context, output):
            output.SetAtIndex(0, self.tau(context))

        def _calc_pressure_command(self, context, output):
            output.SetAtIndex(0, self.pressure_command(context))

        def _calc_pressure_unsaturated(self, context, output):
            output.SetAtIndex(0, self.pressure_unsaturated(context))

        def _calc_force_error(self, context, output):
            output.SetAtIndex(0, self.force_error(context))

    return Impl


LandingPidController = LandingPidController_[None]
