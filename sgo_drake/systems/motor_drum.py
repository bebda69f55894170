"""Torque motor, reducer and drum (paper eqs. 7 and 8)."""

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import RigParams
from sgo_drake.scalar import template_system
from sgo_drake.systems.checks import expect_instance

MOTOR_DRUM_VARIANTS = ("full", "reduced")


@template_system("MotorDrum_", __name__)
def MotorDrum_(T):
    class Impl(LeafSystem_[T]):
        """Drum side of the rig, driven by the reducer-output torque.

        ``variant="full"`` (paper eq. 8, the two-DOF rig), with ``J_L`` and the measured
        cable force F_p as an input::

            J_L omega_dot = tau - r F_p - c_r omega + d - tau_w

        ``variant="reduced"`` (paper eq. 7, rigid PAM, the load lumped in), with
        ``J = J_L + M r R`` and a force ``d_load`` on the load as an input::

            J omega_dot = tau + d + r d_load - c_r omega - M g r - tau_w

        and the load-cell force ``F = M (g + R omega_dot) - d_load`` as an output. Here
        ``tau_w`` is the weight torque of cable and PAM, 0 unless ``include_cable_weight``
        (R-3). In both, ``x1_dot = R omega``; up and hoisting are positive.

        State: ``[x1 (m), omega (rad/s)]``.

        Input ports:
            tau (N m): torque at the reducer output.
            cable_force (N): PAM force F_p on the cable (``full`` only).
            drum_disturbance (N m): torque disturbance d = r d_l at the drum.
            load_disturbance (N): external force on the load (``reduced`` only).

        Output ports:
            state (2), x1 (m), x1_dot (m/s), omega (rad/s),
            omega_dot (rad/s^2, direct feedthrough of the inputs),
            cable_force (N, ``reduced`` only; feedthrough).
        """

        #: names of the continuous states, in order (drum position (q) and speed (v))
        state_names = ("x1", "omega")

        def _construct(self, rig: RigParams = RigParams(), variant: str = "full",
                       converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instance("MotorDrum", "rig", rig, RigParams)
            if variant not in MOTOR_DRUM_VARIANTS:
                raise ValueError(f"MotorDrum variant = {variant!r} is invalid: allowed "
                                 f"values are {', '.join(MOTOR_DRUM_VARIANTS)}")
            self.rig = rig
            self.variant = variant
            self.inertia = rig.J_L if variant == "full" else rig.J
            self.tau_port = self.DeclareVectorInputPort("tau", 1)
            if variant == "full":
                self.cable_force_port = self.DeclareVectorInputPort("cable_force", 1)
            self.drum_disturbance_port = self.DeclareVectorInputPort("drum_disturbance", 1)
            if variant == "reduced":
                self.load_disturbance_port = self.DeclareVectorInputPort("load_disturbance", 1)
            self.DeclareContinuousState(1, 1, 0)  # q = x1, v = omega
            state_only = {self.all_state_ticket()}
            self.DeclareVectorOutputPort("state", 2, self._calc_state, state_only)
            self.DeclareVectorOutputPort("x1", 1, self._calc_x1, state_only)
            self.DeclareVectorOutputPort("x1_dot", 1, self._calc_x1_dot, state_only)
            self.DeclareVectorOutputPort("omega", 1, self._calc_omega, state_only)
            self.DeclareVectorOutputPort("omega_dot", 1, self._calc_omega_dot,
                                         {self.all_state_ticket(), self.all_input_ports_ticket()})
            if variant == "reduced":
                self.DeclareVectorOutputPort(
                    "cable_force", 1, self._calc_cable_force,
                    {self.all_state_ticket(), self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.variant, converter=converter)

        # -- the law ------------------------------------------------------------------

        def omega_dot(self, context):
            """Angular acceleration from eq. (8) or (7) [rad/s^2]."""
            rig = self.rig
            omega = context.get_continuous_state_vector().GetAtIndex(1)
            tau = self.tau_port.Eval(context)[0]
            d = self.drum_disturbance_port.Eval(context)[0]
            net = tau + d - rig.c_r * omega - rig.drum_weight_torque
            if self.variant == "full":
                net = net - rig.r * self.cable_force_port.Eval(context)[0]
            else:
                net = net + rig.r * self.load_disturbance_port.Eval(context)[0] \
                    - rig.M * rig.g * rig.r
            return net / self.inertia

        def DoCalcTimeDerivatives(self, context, derivatives):
            omega = context.get_continuous_state_vector().GetAtIndex(1)
            derivatives.get_mutable_vector().SetAtIndex(0, self.rig.R * omega)
            derivatives.get_mutable_vector().SetAtIndex(1, self.omega_dot(context))

        # -- outputs ------------------------------------------------------------------

        def _state(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def _calc_state(self, context, output):
            output.SetFromVector(self._state(context))

        def _calc_x1(self, context, output):
            output.SetAtIndex(0, self._state(context)[0])

        def _calc_x1_dot(self, context, output):
            output.SetAtIndex(0, self.rig.R * self._state(context)[1])

        def _calc_omega(self, context, output):
            output.SetAtIndex(0, self._state(context)[1])

        def _calc_omega_dot(self, context, output):
            output.SetAtIndex(0, self.omega_dot(context))

        def _calc_cable_force(self, context, output):
            rig = self.rig
            x2_ddot = rig.R * self.omega_dot(context)
            d_load = self.load_disturbance_port.Eval(context)[0]
            output.SetAtIndex(0, rig.M * (rig.g + x2_ddot) - d_load)

    return Impl


MotorDrum = MotorDrum_[None]
