"""One-sided elastic landing support under the load (docs/model.md section 2.3)."""

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import SupportParams
from sgo_drake.scalar import ite, smax, template_system
from sgo_drake.systems.checks import expect_instance


def support_force(support: SupportParams, x2, x2_dot):
    """F_g = max(0, -k_l x2 - c_l x2_dot) if x2 < 0 else 0 [N]; any scalar type."""
    pushing = smax(-support.k_l * x2 - support.c_l * x2_dot, 0.0)
    return ite(x2 < 0, pushing, 0.0)


@template_system("LandingSupport_", __name__)
def LandingSupport_(T):
    class Impl(LeafSystem_[T]):
        """Spring-damper support that only pushes (the F_g of paper eq. 9)::

            F_g = max(0, -k_l x2 - c_l x2_dot)  if x2 < 0,  else 0

        It is zero above the ground (``x2 >= 0``) and never pulls, also when the load
        rebounds fast out of the compression.

        Input ports:
            x2 (m): load position (0 at first contact, negative in compression).
            x2_dot (m/s): load velocity.

        Output ports:
            force (N): F_g, pushing up (direct feedthrough of both inputs).
        """

        def _construct(self, support: SupportParams = SupportParams(), converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instance("LandingSupport", "support", support, SupportParams)
            self.support = support
            self.x2_port = self.DeclareVectorInputPort("x2", 1)
            self.x2_dot_port = self.DeclareVectorInputPort("x2_dot", 1)
            self.force_port = self.DeclareVectorOutputPort(
                "force", 1, self._calc_force, {self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.support, converter=converter)

        def force_from(self, x2, x2_dot):
            """F_g [N] from numbers (any scalar type); same law as the ``force`` port."""
            return support_force(self.support, x2, x2_dot)

        def _calc_force(self, context, output):
            output.SetAtIndex(0, self.force_from(self.x2_port.Eval(context)[0],
                                                 self.x2_dot_port.Eval(context)[0]))

    return Impl


LandingSupport = LandingSupport_[None]
