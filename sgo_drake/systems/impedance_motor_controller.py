"""Impedance law of the torque motor in the landing buffering phase (paper eqs. 24-26, R-11)."""

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import LandingControllerParams, RigParams
from sgo_drake.scalar import template_system
from sgo_drake.systems.checks import expect_instances

IMPEDANCE_INPUTS = ("x1", "x1_dot", "x2", "x2_dot", "cable_force", "d_hat")


@template_system("ImpedanceMotorController_", __name__)
def ImpedanceMotorController_(T):
    class Impl(LeafSystem_[T]):
        """Motor torque after touchdown: the drum follows the load like a spring-damper.

        Eq. (24) is the drum equation (8) solved for the torque with ``omega = x1_dot / R``,
        ``omega_dot = x1_ddot / R``; eq. (25) is the impedance target; eq. (26) their
        combination (R-11 restores the divisions the extracted text lost)::

            x1_ddot_tar = -k_v (x1_dot - x2_dot) - k_p (x1 - x2)                 (eq. 25)
            tau = r F_p + (J_L / R) x1_ddot_tar + (c_r / R) x1_dot - d_hat + tau_w (eq. 26)

        With the nominal model exact (``d_hat = d``) the drum obeys
        ``x1_ddot = x1_ddot_tar``, so relative to the load the slack ``x1 - x2`` obeys
        ``e_ddot + k_v e_dot + k_p e = -x2_ddot``: overdamped with the defaults (50 rad/s,
        zeta 1.1, poles -32.1 and -77.9 1/s), and the PAM length returns to ``x_p0`` once
        the load is at rest. ``tau_w`` is the weight torque of cable and PAM, 0 unless
        ``rig.include_cable_weight`` (R-3).
        At rest (``x1 = x2``, velocities 0, ``d_hat = 0``) the command is ``r F_p + tau_w``.

        No saturation here: the diagram builder clips the torque like every other motor law.

        Args:
            rig: nominal rig parameters (the paper's barred ``J_L``, ``c_r``; ``r``, ``R``).
            landing: ``k_p`` (1/s^2) and ``k_v`` (1/s) of eq. (25).

        Input ports:
            x1 (m): drum-side cable point (up positive, 0 at first contact).
            x1_dot (m/s): its velocity, ``R omega``.
            x2 (m): load position.
            x2_dot (m/s): load velocity.
            cable_force (N): measured PAM force F_p (the load cell).
            d_hat (N m): disturbance estimate at the drum (landing-form observer).

        Output ports:
            tau (N m): torque at the reducer output, positive hoists (direct feedthrough of
                every input).
        """

        def _construct(self, rig: RigParams = RigParams(),
                       landing: LandingControllerParams = LandingControllerParams(),
                       converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instances("ImpedanceMotorController", ("rig", rig, RigParams),
                             ("landing", landing, LandingControllerParams))
            self.rig = rig
            self.landing = landing
            self.x1_port = self.DeclareVectorInputPort("x1", 1)
            self.x1_dot_port = self.DeclareVectorInputPort("x1_dot", 1)
            self.x2_port = self.DeclareVectorInputPort("x2", 1)
            self.x2_dot_port = self.DeclareVectorInputPort("x2_dot", 1)
            self.cable_force_port = self.DeclareVectorInputPort("cable_force", 1)
            self.d_hat_port = self.DeclareVectorInputPort("d_hat", 1)
            self.tau_port = self.DeclareVectorOutputPort(
                "tau", 1, self._calc_tau, {self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.landing, converter=converter)

        # -- the law ------------------------------------------------------------------

        def x1_ddot_target(self, context):
            """Impedance target acceleration of eq. (25) [m/s^2]."""
            ld = self.landing
            slack = self.x1_port.Eval(context)[0] - self.x2_port.Eval(context)[0]
            slack_rate = self.x1_dot_port.Eval(context)[0] - self.x2_dot_port.Eval(context)[0]
            return -ld.k_v * slack_rate - ld.k_p * slack

        def tau(self, context):
            """Torque command of eq. (26) [N m]."""
            rig = self.rig
            x1_dot = self.x1_dot_port.Eval(context)[0]
            f_p = self.cable_force_port.Eval(context)[0]
            d_hat = self.d_hat_port.Eval(context)[0]
            return (rig.r * f_p + rig.J_L / rig.R * self.x1_ddot_target(context)
                    + rig.c_r / rig.R * x1_dot - d_hat + rig.drum_weight_torque)

        def _calc_tau(self, context, output):
            output.SetAtIndex(0, self.tau(context))

    return Impl


ImpedanceMotorController = ImpedanceMotorController_[None]
