"""Predefined-time robust descent controller (paper eqs. 20 and 22; docs/model.md R-7, R-8)."""

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import ActuatorLimits, DescentControllerParams, RigParams
from sgo_drake.scalar import carrying, clip, ite, sign, smax, template_system
from sgo_drake.systems.checks import expect_instances


def _weights(controller: DescentControllerParams):
    """(alpha lam^(1-delta/2), beta lam^(1+delta/2)), the weights of the PdT feedback."""
    lam, dl = controller.lam, controller.delta
    return (controller.alpha * lam ** (1.0 - dl / 2.0),
            controller.beta * lam ** (1.0 + dl / 2.0))


@template_system("PdTDescentController_", __name__)
def PdTDescentController_(T):
    class Impl(LeafSystem_[T]):
        """PdT robust controller (PdTRC) of the descent, with the PdTDO estimate.

        With ``w = omega - omega_ref`` and the nominal model (``rig``: the bars)::

            Y_hat = J omega_ref_dot + c_r omega_ref + M g r + tau_w - d_hat       (eq. 21)
            c_p = pi / (delta T_p sqrt(alpha beta))
            tau = tau1 + tau2 + Y_hat

        ``law="boundary_layer"`` (eq. 22, default; R-8: linear inside the layer with the
        gains taken at ``eta = eta_bl``, continuous at ``|w| = eta``)::

            |w| >= eta: tau1 = -c_p (a |w|^(-delta) + b |w|^delta) w,   tau2 = -k sgn(w)
            |w| <  eta: tau1 = -c_p (a eta^(-delta) + b eta^delta) w,  tau2 = -k w / eta

        i.e. the strict law with ``|w|`` replaced by ``max(|w|, eta)``.

        ``law="strict"`` (eq. 20, the ``eta -> 0`` limit)::

            tau1 = -c_p (a |w|^(1-delta) + b |w|^(1+delta)) sgn(w),   tau2 = -k sgn(w)

        where ``a = alpha lam^(1-delta/2)``, ``b = beta lam^(1+delta/2)`` (R-7: the proof
        needs ``lam >= J/2``). ``tau_w = rig.drum_weight_torque`` (R-3). Inside the layer
        the feedback is linear with gain :func:`boundary_layer_gain` (about 412.5 N m s/rad,
        closed-loop pole near -815 1/s with the defaults, :func:`closed_loop_pole`).

        With ``saturate`` the command ``tau`` is clipped to
        ``[limits.tau_min, limits.tau_max]`` (the rig only lifts, paper's ``tau_min`` note).

        Args:
            rig: nominal rig parameters.
            controller: PdT gains (``T_p``, ``delta``, ``alpha``, ``beta``, ``k``,
                ``eta_bl``, ``lam``, ``law``).
            limits: actuator limits (``tau_min``, ``tau_max``).
            saturate: clip ``tau`` to the limits.

        Input ports:
            omega (rad/s): measured drum speed.
            omega_ref (rad/s): reference drum speed.
            omega_ref_dot (rad/s^2): reference drum acceleration.
            d_hat (N m): disturbance estimate of the observer.

        Output ports:
            tau (N m): torque command at the reducer output, clipped when ``saturate``
                (direct feedthrough of every input).
            tau_unsaturated (N m): the law before clipping (feedthrough of every input).
            omega_error (rad/s): w = omega - omega_ref (feedthrough of omega, omega_ref).
        """

        def _construct(self, rig: RigParams = RigParams(),
                       controller: DescentControllerParams = DescentControllerParams(),
                       limits: ActuatorLimits = ActuatorLimits(), saturate: bool = True,
                       converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instances("PdTDescentController", ("rig", rig, RigParams),
                             ("controller", controller, DescentControllerParams),
                             ("limits", limits, ActuatorLimits))
            if not isinstance(saturate, bool):
                raise ValueError(f"PdTDescentController saturate = {saturate!r} is invalid: "
                                 f"allowed values are False, True")
            self.rig = rig
            self.controller = controller
            self.limits = limits
            self.saturate = saturate
            self.c_p = controller.c_p
            self.weight_a, self.weight_b = _weights(controller)

            self.omega_port = self.DeclareVectorInputPort("omega", 1)
            self.omega_ref_port = self.DeclareVectorInputPort("omega_ref", 1)
            self.omega_ref_dot_port = self.DeclareVectorInputPort("omega_ref_dot", 1)
            self.d_hat_port = self.DeclareVectorInputPort("d_hat", 1)
            all_inputs = {self.all_input_ports_ticket()}
            error_inputs = {self.input_port_ticket(p.get_index())
                            for p in (self.omega_port, self.omega_ref_port)}
            self.tau_port = self.DeclareVectorOutputPort("tau", 1, self._calc_tau, all_inputs)
            self.tau_unsaturated_port = self.DeclareVectorOutputPort(
                "tau_unsaturated", 1, self._calc_tau_unsaturated, all_inputs)
            self.omega_error_port = self.DeclareVectorOutputPort(
                "omega_error", 1, self._calc_omega_error, error_inputs)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.controller, other.limits, other.saturate,
                            converter=converter)

        # -- the law ------------------------------------------------------------------

        def omega_error(self, context):
            """w = omega - omega_ref [rad/s]."""
            return self.omega_port.Eval(context)[0] - self.omega_ref_port.Eval(context)[0]

        def y_hat(self, context):
            """Feedforward Y_hat of eq. (21) [N m]."""
            rig = self.rig
            omega_ref = self.omega_ref_port.Eval(context)[0]
            omega_ref_dot = self.omega_ref_dot_port.Eval(context)[0]
            d_hat = self.d_hat_port.Eval(context)[0]
            return (rig.J * omega_ref_dot + rig.c_r * omega_ref + rig.M * rig.g * rig.r
                    + rig.drum_weight_torque - d_hat)

        def feedback(self, w):
            """tau1 + tau2 as a function of the speed error w [N m] (odd in w)."""
            ctl = self.controller
            dl = ctl.delta
            a, b = self.weight_a, self.weight_b
            if ctl.law == "boundary_layer":
                # max(|w|, eta) is |w| outside the layer and eta inside: eq. (22) exactly,
                # and never a negative power of 0.
                s = smax(abs(w), ctl.eta_bl)
                return -self.c_p * (a * s ** (-dl) + b * s ** dl) * w - ctl.k * w / s
            abs_w = abs(w)
            sgn = sign(w)
            tau1 = -self.c_p * (a * abs_w ** (1.0 - dl) + b * abs_w ** (1.0 + dl)) * sgn
            # At w = 0 the value is 0; the branch keeps AutoDiff derivatives finite there.
            tau1 = ite(abs_w > 0, tau1, carrying(0.0, w))
            return tau1 - ctl.k * sgn

        def tau_unsaturated(self, context):
            """tau1 + tau2 + Y_hat [N m]."""
            return self.feedback(self.omega_error(context)) + self.y_hat(context)

        def tau(self, context):
            """The command, clipped to the limits when ``saturate`` [N m]."""
            tau = self.tau_unsaturated(context)
            if self.saturate:
                tau = clip(tau, self.limits.tau_min, self.limits.tau_max)
            return tau

        # -- outputs ------------------------------------------------------------------

        def _calc_tau(self, context, output):
            output.SetAtIndex(0, self.tau(context))

        def _calc_tau_unsaturated(self, context, output):
            output.SetAtIndex(0, self.tau_unsaturated(context))

        def _calc_omega_error(self, context, output):
            output.SetAtIndex(0, self.omega_error(context))

    return Impl


PdTDescentController = PdTDescentController_[None]


def boundary_layer_gain(rig: RigParams, controller: DescentControllerParams) -> float:
    """Linear feedback gain inside the boundary layer [N m s/rad].

    ``K_bl = c_p (alpha lam^(1-delta/2) eta^(-delta) + beta lam^(1+delta/2) eta^delta)
    + k / eta`` (eq. 22 for ``|w| < eta``); about 412.5 N m s/rad with the defaults.
    ``rig`` is accepted for symmetry with :func:`closed_loop_pole` and not used.
    """
    del rig
    a, b = _weights(controller)
    eta, dl = controller.eta_bl, controller.delta
    return controller.c_p * (a * eta ** (-dl) + b * eta ** dl) + controller.k / eta


def closed_loop_pole(rig: RigParams, controller: DescentControllerParams) -> float:
    """Pole of the reduced plant (eq. 7) with the boundary-layer law, exact d_hat [1/s].

    ``-(K_bl + c_r) / J``: J w_dot + c_r w = -K_bl w inside the layer (about -815.8 1/s
    with the defaults).
    """
    return -(boundary_layer_gain(rig, controller) + rig.c_r) / rig.J

