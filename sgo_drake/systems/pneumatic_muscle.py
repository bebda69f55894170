"""Pneumatic artificial muscle between the cable and the load (paper eq. 10)."""

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import PamParams
from sgo_drake.scalar import smax, template_system
from sgo_drake.systems.checks import expect_instance


def pam_force(pam: PamParams, x1, x1_dot, x2, x2_dot, u):
    """F_p = max(0, f_y(x_p, x_p_dot, u)) [N] with x_p = x_p0 + x1 - x2 (paper eq. 10).

    Any scalar type (float, AutoDiffXd, Expression). A PAM never pushes: where the fit
    f_y is negative (a slack muscle) the force is exactly 0.
    """
    x_p = pam.x_p0 + (x1 - x2)
    x_p_dot = x1_dot - x2_dot
    return smax(pam.force_unclamped(x_p, x_p_dot, u), 0.0)


@template_system("PneumaticMuscle_", __name__)
def PneumaticMuscle_(T):
    class Impl(LeafSystem_[T]):
        """PAM force from its length, length rate and pressure (paper eq. 10)::

            x_p = x_p0 + (x1 - x2),   x_p_dot = x1_dot - x2_dot
            F_p = max(0, f_y(x_p, x_p_dot, u))          (a PAM cannot push)
            f_y = (f1 + f2 u) + sum_i (b_i1 + b_i2 u) x_p_dot^i + sum_i (k_i1 + k_i2 u) x_p^i

        With ``pam.pressure_time_constant = T_u > 0`` the acting pressure is a first-order
        valve lag (docs/model.md section 2.4, an option)::

            u_dot = (u_cmd - u) / T_u

        with one continuous state ``u`` (bar, default 0; see :meth:`set_pressure`), and the
        force has no direct feedthrough from ``pressure_command``. With ``T_u = 0`` (default)
        there is no state and ``u = u_cmd``.

        Input ports:
            x1 (m): cable point on the drum side.
            x1_dot (m/s): its velocity.
            x2 (m): load position.
            x2_dot (m/s): load velocity.
            pressure_command (bar): commanded gauge pressure u_cmd.

        Output ports:
            force (N): F_p (feedthrough of the x inputs; of ``pressure_command`` only
                without lag).
            pressure (bar): the pressure acting, u (``u_cmd`` without lag, else the state).
            length (m): x_p (feedthrough of x1, x2).
        """

        #: names of the continuous states, in order (the acting pressure, with a valve lag)
        state_names = ("u",)

        def _construct(self, pam: PamParams = PamParams(), converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instance("PneumaticMuscle", "pam", pam, PamParams)
            self.pam = pam
            self.time_constant = pam.pressure_time_constant
            self.has_pressure_lag = self.time_constant > 0
            self.x1_port = self.DeclareVectorInputPort("x1", 1)
            self.x1_dot_port = self.DeclareVectorInputPort("x1_dot", 1)
            self.x2_port = self.DeclareVectorInputPort("x2", 1)
            self.x2_dot_port = self.DeclareVectorInputPort("x2_dot", 1)
            self.pressure_command_port = self.DeclareVectorInputPort("pressure_command", 1)
            if self.has_pressure_lag:
                self.DeclareContinuousState(1)  # u (bar)
                pressure_ticket = self.all_state_ticket()
            else:
                pressure_ticket = self.input_port_ticket(
                    self.pressure_command_port.get_index())
            x_tickets = {self.input_port_ticket(p.get_index()) for p in (
                self.x1_port, self.x1_dot_port, self.x2_port, self.x2_dot_port)}
            self.force_port = self.DeclareVectorOutputPort(
                "force", 1, self._calc_force, x_tickets | {pressure_ticket})
            self.pressure_port = self.DeclareVectorOutputPort(
                "pressure", 1, self._calc_pressure, {pressure_ticket})
            self.length_port = self.DeclareVectorOutputPort(
                "length", 1, self._calc_length,
                {self.input_port_ticket(self.x1_port.get_index()),
                 self.input_port_ticket(self.x2_port.get_index())})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.pam, converter=converter)

        # -- the law ------------------------------------------------------------------

        def force_from(self, x1, x1_dot, x2, x2_dot, u):
            """F_p [N] from numbers (any scalar type); same law as the ``force`` port."""
            return pam_force(self.pam, x1, x1_dot, x2, x2_dot, u)

        def set_pressure(self, context, u):
            """Set the pressure state u [bar] (only with a pressure lag)."""
            if not self.has_pressure_lag:
                raise ValueError("PneumaticMuscle has no pressure state: "
                                 "pam.pressure_time_constant = 0")
            context.get_mutable_continuous_state_vector().SetAtIndex(0, u)

        def pressure(self, context):
            """The pressure acting on the muscle [bar]."""
            if self.has_pressure_lag:
                return context.get_continuous_state_vector().GetAtIndex(0)
            return self.pressure_command_port.Eval(context)[0]

        def length(self, context):
            """x_p = x_p0 + (x1 - x2) [m]."""
            return self.pam.x_p0 + (self.x1_port.Eval(context)[0]
                                    - self.x2_port.Eval(context)[0])

        def force(self, context):
            """F_p [N] of paper eq. (10), clamped at 0."""
            return self.force_from(self.x1_port.Eval(context)[0],
                                   self.x1_dot_port.Eval(context)[0],
                                   self.x2_port.Eval(context)[0],
                                   self.x2_dot_port.Eval(context)[0],
                                   self.pressure(context))

        def DoCalcTimeDerivatives(self, context, derivatives):
            if not self.has_pressure_lag:
                return
            u = context.get_continuous_state_vector().GetAtIndex(0)
            u_cmd = self.pressure_command_port.Eval(context)[0]
            derivatives.get_mutable_vector().SetAtIndex(0, (u_cmd - u) / self.time_constant)

        # -- outputs ------------------------------------------------------------------

        def _calc_force(self, context, output):
            output.SetAtIndex(0, self.force(context))

        def _calc_pressure(self, context, output):
            output.SetAtIndex(0, self.pressure(context))

        def _calc_length(self, context, output):
            output.SetAtIndex(0, self.length(context))

    return Impl


PneumaticMuscle = PneumaticMuscle_[None]
