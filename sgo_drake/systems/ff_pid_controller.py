"""Feedforward PID on the drum speed: the paper's FF-PID baseline (Section 4, ref. [46]).

Nominal-model feedforward from the descent reference plus a PID on the speed error, no
disturbance observer. Gains from :func:`ffpid_gains` (pole placement on the reduced model,
paper eq. 7, at the bandwidth of PdTRC's boundary layer).
"""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import FfPidParams
from sgo_drake.params import ActuatorLimits, DescentControllerParams, ObserverParams, RigParams
from sgo_drake.scalar import clip, template_system
from sgo_drake.systems.checks import expect_instances
from sgo_drake.systems.pdt_descent_controller import closed_loop_pole
from sgo_drake.systems.pdt_observer import linear_gain


def ffpid_gains(rig: RigParams = RigParams(),
                descent: DescentControllerParams = DescentControllerParams(),
                ffpid: FfPidParams = FfPidParams(),
                observer: ObserverParams = ObserverParams()) -> tuple:
    """(K_p [N m s/rad], K_i [N m/rad], K_d [N m s^2/rad]) of the FF-PID.

    With the exact feedforward the speed error ``w = omega - omega_ref`` of the reduced
    model (paper eq. 7) under the PI part obeys, with ``q = integral of w``::

        J w_dot + c_r w = -K_p w - K_i q + d     ->     J s^2 + (c_r + K_p) s + K_i

    and the gains place its two roots (``s_bl = bandwidth_scale``):

    - ``double_pole`` (default): a critically damped pair at ``-p``, ``p = s_bl p_bl`` with
      ``p_bl = (K_bl + c_r) / J`` the PdTRC boundary-layer pole
      (:func:`~sgo_drake.systems.pdt_descent_controller.closed_loop_pole`, about
      815.8 1/s): ``K_p = 2 J p - c_r`` (about 825 N m s/rad), ``K_i = J p^2`` (about
      3.37e5 N m/rad). The dominant closed-loop dynamics are as fast as PdTRC's layer.
    - ``pdtrc_poles``: roots at ``-s_bl p_bl`` and ``-s_bl p_o``, ``p_o`` the PdTDO's linear
      pole (:func:`~sgo_drake.systems.pdt_observer.linear_gain`, about 1139 1/s):
      ``K_p = J (p_bl + p_o) - c_r``, ``K_i = J p_bl p_o``. For small signals this is the
      same linear loop as PdTRC + PdTDO (``w / d = s / ((s + p_o)(J s + K_bl + c_r))``):
      the strongest PI that is still a fair comparison.
    - ``manual``: ``(ffpid.kp, ffpid.ki, ffpid.kd)`` as given.

    The rules return ``K_d = 0``. The plant is of first order in ``w``, so the PI already
    places every root; a derivative of ``w`` is an acceleration term, and on the measured
    ``omega_dot`` (which has direct feedthrough of ``tau`` in the plant) it would close an
    algebraic loop (equivalent to adding ``K_d`` to the inertia). A non-zero ``K_d`` is
    applied to a first-order *filtered* derivative of ``w`` (a state, no feedthrough).

    ``J``, ``c_r`` are the nominal values in ``rig``; ``descent`` and ``observer`` give the
    PdTRC / PdTDO poles the rules refer to.
    """
    if ffpid.rule == "manual":
        return float(ffpid.kp), float(ffpid.ki), float(ffpid.kd)
    p_bl = -closed_loop_pole(rig, descent) * ffpid.bandwidth_scale
    if ffpid.rule == "double_pole":
        p1 = p2 = p_bl
    else:  # pdtrc_poles
        p1, p2 = p_bl, linear_gain(observer) * ffpid.bandwidth_scale
    kp = rig.J * (p1 + p2) - rig.c_r
    ki = rig.J * p1 * p2
    if kp < 0:
        raise ValueError(f"ffpid_gains: the placed poles {p1:g}, {p2:g} 1/s are slower than "
                         f"the open-loop pole c_r / J = {rig.c_r / rig.J:g} 1/s (K_p < 0)")
    return kp, ki, 0.0


@template_system("FeedforwardPidController_", __name__)
def FeedforwardPidController_(T):
    class Impl(LeafSystem_[T]):
        """FF-PID: nominal-model feedforward plus PID on the speed error (no observer).

        With ``w = omega - omega_ref`` and the nominal model (``rig``: the paper's bars)::

            tau_ff = J omega_ref_dot + c_r omega_ref + M g r + tau_w     (eq. 21, d_hat = 0)
            tau    = tau_ff - (K_p w + K_i q + K_d (w - z) / T_f)

        ``tau_w = rig.drum_weight_torque`` (R-3). States: ``q`` (rad), the integral of
        ``w``, and, only when ``K_d > 0``, ``z`` (rad/s), the low-passed error whose rate
        ``(w - z) / T_f`` is the filtered derivative ``s / (T_f s + 1) w``::

            q_dot = w - (tau_applied - tau_unsaturated) / (K_i T_t)     (back-calculation)
            z_dot = (w - z) / T_f

        The derivative never uses the measured ``omega_dot``: in the plant that signal has
        direct feedthrough of ``tau``, so ``K_d`` on it would be an algebraic loop.

        Anti-windup (``ffpid.anti_windup = "back_calculation"``, Astrom-Hagglund): while the
        applied torque differs from the law's value (the builder's Saturation clips it to
        ``[tau_min, tau_max]``) the integrator is bled with time constant
        ``T_t = tracking_time_ratio * K_p / K_i``. With ``"none"`` (or ``K_i = 0``) the
        ``tau_applied`` input is ignored. Sampled runs (a ZeroOrderHold after ``tau``) also
        feed the hold's error into the bleed; it averages out over a period.

        Gains: :func:`ffpid_gains` (``double_pole`` default: both roots at the PdTRC
        boundary-layer pole, about -815.8 1/s). Supports float, AutoDiffXd, Expression.

        Args:
            rig: nominal rig parameters.
            descent: PdTRC parameters (the gain rule's bandwidth).
            ffpid: FF-PID options (gain rule, filter, anti-windup).
            observer: PdTDO parameters (the ``pdtrc_poles`` rule only).
            limits: actuator limits (``tau`` is clipped to them when ``saturate``).
            saturate: clip ``tau`` to the limits.

        Input ports:
            omega (rad/s): measured drum speed.
            omega_ref (rad/s): reference drum speed.
            omega_ref_dot (rad/s^2): reference drum acceleration.
            tau_applied (N m): torque actually applied (after saturation), for anti-windup.

        Output ports:
            tau (N m): torque command, clipped when ``saturate`` (feedthrough of omega,
                omega_ref, omega_ref_dot; never of tau_applied).
            tau_unsaturated (N m): the law before clipping (same feedthrough).
            tau_feedforward (N m): tau_ff (feedthrough of omega_ref, omega_ref_dot).
            omega_error (rad/s): w (feedthrough of omega, omega_ref).
        """

        #: names of the continuous states, in order (integral, derivative filter (if any))
        state_names = ("q", "z")

        def _construct(self, rig: RigParams = RigParams(),
                       descent: DescentControllerParams = DescentControllerParams(),
                       ffpid: FfPidParams = FfPidParams(),
                       observer: ObserverParams = ObserverParams(),
                       limits: ActuatorLimits = ActuatorLimits(), saturate: bool = True,
                       converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instances("FeedforwardPidController", ("rig", rig, RigParams),
                             ("descent", descent, DescentControllerParams),
                             ("ffpid", ffpid, FfPidParams),
                             ("observer", observer, ObserverParams),
                             ("limits", limits, ActuatorLimits))
            if not isinstance(saturate, bool):
                raise ValueError(f"FeedforwardPidController saturate = {saturate!r} is "
                                 f"invalid: allowed values are False, True")
            self.rig = rig
            self.descent = descent
            self.ffpid = ffpid
            self.observer = observer
            self.limits = limits
            self.saturate = saturate
            self.kp, self.ki, self.kd = ffpid_gains(rig, descent, ffpid, observer)
            self.has_derivative = self.kd > 0.0
            self.back_calculation = ffpid.anti_windup == "back_calculation" and self.ki > 0.0
            self.tracking_time = (ffpid.tracking_time_ratio * self.kp / self.ki
                                  if self.ki > 0.0 else float("inf"))

            self.omega_port = self.DeclareVectorInputPort("omega", 1)
            self.omega_ref_port = self.DeclareVectorInputPort("omega_ref", 1)
            self.omega_ref_dot_port = self.DeclareVectorInputPort("omega_ref_dot", 1)
            self.tau_applied_port = self.DeclareVectorInputPort("tau_applied", 1)
            self.DeclareContinuousState(2 if self.has_derivative else 1)

            def tickets(*ports):
                return {self.input_port_ticket(p.get_index()) for p in ports}

            law = tickets(self.omega_port, self.omega_ref_port, self.omega_ref_dot_port) | \
                {self.xc_ticket()}
            self.tau_port = self.DeclareVectorOutputPort("tau", 1, self._calc_tau, law)
            self.tau_unsaturated_port = self.DeclareVectorOutputPort(
                "tau_unsaturated", 1, self._calc_tau_unsaturated, law)
            self.tau_feedforward_port = self.DeclareVectorOutputPort(
                "tau_feedforward", 1, self._calc_tau_feedforward,
                tickets(self.omega_ref_port, self.omega_ref_dot_port))
            self.omega_error_port = self.DeclareVectorOutputPort(
                "omega_error", 1, self._calc_omega_error,
                tickets(self.omega_port, self.omega_ref_port))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.descent, other.ffpid, other.observer,
                            other.limits, other.saturate, converter=converter)

        # -- the law ------------------------------------------------------------------

        def omega_error(self, context):
            """w = omega - omega_ref [rad/s]."""
            return self.omega_port.Eval(context)[0] - self.omega_ref_port.Eval(context)[0]

        def tau_feedforward(self, context):
            """Nominal-model feedforward J omega_ref_dot + c_r omega_ref + M g r + tau_w."""
            rig = self.rig
            omega_ref = self.omega_ref_port.Eval(context)[0]
            omega_ref_dot = self.omega_ref_dot_port.Eval(context)[0]
            return (rig.J * omega_ref_dot + rig.c_r * omega_ref + rig.M * rig.g * rig.r
                    + rig.drum_weight_torque)

        def _integral(self, context):
            return context.get_continuous_state_vector().GetAtIndex(0)

        def filtered_derivative(self, context, w=None):
            """(w - z) / T_f [rad/s^2]; 0 without a derivative term."""
            if not self.has_derivative:
                return 0.0
            w = self.omega_error(context) if w is None else w
            z = context.get_continuous_state_vector().GetAtIndex(1)
            return (w - z) / self.ffpid.derivative_time_constant

        def feedback(self, context):
            """-(K_p w + K_i q + K_d w_f_dot) [N m]."""
            w = self.omega_error(context)
            fb = -(self.kp * w + self.ki * self._integral(context))
            if self.has_derivative:
                fb = fb - self.kd * self.filtered_derivative(context, w)
            return fb

        def tau_unsaturated(self, context):
            """tau_ff + feedback [N m]."""
            return self.tau_feedforward(context) + self.feedback(context)

        def tau(self, context):
            """The command, clipped to the limits when ``saturate`` [N m]."""
            tau = self.tau_unsaturated(context)
            if self.saturate:
                tau = clip(tau, self.limits.tau_min, self.limits.tau_max)
            return tau

        def DoCalcTimeDerivatives(self, context, derivatives):
            w = self.omega_error(context)
            q_dot = w
            if self.back_calculation:
                tau_a = self.tau_applied_port.Eval(context)[0]
                # the integral torque -K_i q moves towards tau_a at the rate 1 / T_t
                q_dot = q_dot - (tau_a - self.tau_unsaturated(context)) / (
                    self.ki * self.tracking_time)
            out = derivatives.get_mutable_vector()
            out.SetAtIndex(0, q_dot)
            if self.has_derivative:
                out.SetAtIndex(1, self.filtered_derivative(context, w))

        # -- outputs ------------------------------------------------------------------

        def _calc_tau(self, context, output):
            output.SetAtIndex(0, self.tau(context))

        def _calc_tau_unsaturated(self, context, output):
            output.SetAtIndex(0, self.tau_unsaturated(context))

        def _calc_tau_feedforward(self, context, output):
            output.SetAtIndex(0, self.tau_feedforward(context))

        def _calc_omega_error(self, context, output):
            output.SetAtIndex(0, self.omega_error(context))

    return Impl


FeedforwardPidController = FeedforwardPidController_[None]
