"""The suspended load (paper eq. 9)."""

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import RigParams
from sgo_drake.scalar import template_system
from sgo_drake.systems.checks import expect_instance


@template_system("SuspendedLoad_", __name__)
def SuspendedLoad_(T):
    class Impl(LeafSystem_[T]):
        """Load of mass ``M = m_l + m_s`` hanging on the PAM (paper eq. 9)::

            M x2_ddot = F_p + F_g - M g + d_load

        Up is positive; ``x2 = 0`` where the load just touches the support.

        State: ``[x2 (m), x2_dot (m/s)]``.

        Input ports:
            cable_force (N): PAM force F_p, pulling up.
            support_force (N): landing-support force F_g, pushing up.
            load_disturbance (N): external force d_load on the load.

        Output ports:
            state (2): [x2 (m), x2_dot (m/s)].
            x2 (m), x2_dot (m/s): state only.
            x2_ddot (m/s^2): direct feedthrough of the inputs.
        """

        #: names of the continuous states, in order (load position (q) and velocity (v))
        state_names = ("x2", "x2_dot")

        def _construct(self, rig: RigParams = RigParams(), converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instance("SuspendedLoad", "rig", rig, RigParams)
            self.rig = rig
            self.mass = rig.M
            self.cable_force_port = self.DeclareVectorInputPort("cable_force", 1)
            self.support_force_port = self.DeclareVectorInputPort("support_force", 1)
            self.load_disturbance_port = self.DeclareVectorInputPort("load_disturbance", 1)
            self.DeclareContinuousState(1, 1, 0)  # q = x2, v = x2_dot
            state_only = {self.all_state_ticket()}
            self.state_port = self.DeclareVectorOutputPort("state", 2, self._calc_state,
                                                           state_only)
            self.x2_output_port = self.DeclareVectorOutputPort("x2", 1, self._calc_x2,
                                                               state_only)
            self.x2_dot_output_port = self.DeclareVectorOutputPort(
                "x2_dot", 1, self._calc_x2_dot, state_only)
            self.x2_ddot_output_port = self.DeclareVectorOutputPort(
                "x2_ddot", 1, self._calc_x2_ddot, {self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, converter=converter)

        # -- the law ------------------------------------------------------------------

        def x2_ddot(self, context):
            """Load acceleration from eq. (9) [m/s^2]."""
            F_p = self.cable_force_port.Eval(context)[0]
            F_g = self.support_force_port.Eval(context)[0]
            d = self.load_disturbance_port.Eval(context)[0]
            return (F_p + F_g + d) / self.mass - self.rig.g

        def DoCalcTimeDerivatives(self, context, derivatives):
            x2_dot = context.get_continuous_state_vector().GetAtIndex(1)
            derivatives.get_mutable_vector().SetAtIndex(0, x2_dot)
            derivatives.get_mutable_vector().SetAtIndex(1, self.x2_ddot(context))

        # -- outputs ------------------------------------------------------------------

        def _state(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def _calc_state(self, context, output):
            output.SetFromVector(self._state(context))

        def _calc_x2(self, context, output):
            output.SetAtIndex(0, self._state(context)[0])

        def _calc_x2_dot(self, context, output):
            output.SetAtIndex(0, self._state(context)[1])

        def _calc_x2_ddot(self, context, output):
            output.SetAtIndex(0, self.x2_ddot(context))

    return Impl


SuspendedLoad = SuspendedLoad_[None]
