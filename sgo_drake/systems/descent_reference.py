"""Descent reference: drum speed, acceleration and cable force (paper Section 3.3, R-2)."""

import math

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import RigParams
from sgo_drake.scalar import template_system
from sgo_drake.systems.checks import expect_instance


@template_system("DescentReference_", __name__)
def DescentReference_(T):
    class Impl(LeafSystem_[T]):
        """Reference of a descent at the simulated gravity ``a_r`` (a source, no inputs).

        With up and hoisting positive (docs/model.md, R-2: the printed ``omega_r = a_r t / R``
        would hoist)::

            omega_ref     = -a_r t / R
            omega_ref_dot = -a_r / R
            force_ref     = F_r = M (g - a_r)

        ``t`` is the context time; the reference starts at rest at ``t = 0``.

        Args:
            rig: rig parameters (``R``, ``M`` and ``g`` are used).
            a_r: magnitude of the simulated gravity [m/s^2], ``0 < a_r < g``.

        Output ports:
            omega_ref (rad/s): reference drum speed (depends on time only).
            omega_ref_dot (rad/s^2): reference drum acceleration (constant).
            force_ref (N): reference cable force F_r (constant).
        """

        def _construct(self, rig: RigParams = RigParams(), a_r: float = RigParams().g / 6.0,
                       converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instance("DescentReference", "rig", rig, RigParams)
            if isinstance(a_r, bool) or not isinstance(a_r, (int, float)) or \
                    not math.isfinite(a_r) or not 0.0 < a_r < rig.g:
                raise ValueError(f"DescentReference a_r = {a_r!r} is invalid: allowed range is "
                                 f"(0, {rig.g:g}) m/s^2 (0 < a_r < g)")
            self.rig = rig
            self.a_r = float(a_r)
            self.omega_ref_port = self.DeclareVectorOutputPort(
                "omega_ref", 1, self._calc_omega_ref, {self.time_ticket()})
            self.omega_ref_dot_port = self.DeclareVectorOutputPort(
                "omega_ref_dot", 1, self._calc_omega_ref_dot, {self.nothing_ticket()})
            self.force_ref_port = self.DeclareVectorOutputPort(
                "force_ref", 1, self._calc_force_ref, {self.nothing_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.a_r, converter=converter)

        # -- the reference -----------------------------------------------------------

        def omega_ref_dot_value(self) -> float:
            """-a_r / R [rad/s^2]."""
            return -self.a_r / self.rig.R

        def force_ref_value(self) -> float:
            """F_r = M (g - a_r) [N]."""
            return self.rig.M * (self.rig.g - self.a_r)

        def _calc_omega_ref(self, context, output):
            output.SetAtIndex(0, self.omega_ref_dot_value() * context.get_time())

        def _calc_omega_ref_dot(self, context, output):
            output.SetAtIndex(0, self.omega_ref_dot_value())

        def _calc_force_ref(self, context, output):
            output.SetAtIndex(0, self.force_ref_value())

    return Impl


DescentReference = DescentReference_[None]
