"""PAM pressure laws of the landing buffering phase.

:class:`PdTLandingPamController` is the paper's PdT sliding-mode law (eqs. 27-29, docs/model.md
R-13, R-14, R-15); :class:`ForceTrackingPamController` is the alternative of
docs/model.md section 4.3 that inverts the force map f_y (eq. 10) for a constant cable force.
"""

import math

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import (ActuatorLimits, LandingControllerParams, OperatingPoint,
                              PamParams, RigParams, SupportParams)
from sgo_drake.scalar import carrying, clip, ite, sign, smax, template_system
from sgo_drake.systems.checks import OPERATING_POINT_HINT, expect_instance, expect_instances
from sgo_drake.systems.landing_support import support_force

PAM_LAW_INPUTS = ("x1", "x1_dot", "x2", "x2_dot")


def static_sag(rig: RigParams, support: SupportParams, a_r: float) -> float:
    """x2_star = -M a_r / k_l [m]: where the support carries M a_r and the PAM F_s (R-14).

    -4.9 mm (Moon) and -11.17 mm (Mars) with the defaults. Raises ValueError if k_l = 0.
    """
    if not support.k_l > 0:
        raise ValueError(f"SupportParams.k_l = {support.k_l!r} is invalid for the shifted "
                         "sliding surface (R-14): the static sag -M a_r / k_l needs k_l > 0 N/m")
    return -rig.M * a_r / support.k_l


def landing_gain(landing: LandingControllerParams) -> float:
    """pi / (eta_L T_d sqrt(alpha beta)) [1/s], the factor of V in eq. (29)."""
    return math.pi / (landing.eta_L * landing.T_d * math.sqrt(landing.alpha * landing.beta))


@template_system("PdTLandingPamController_", __name__)
def PdTLandingPamController_(T):
    class Impl(LeafSystem_[T]):
        """PdT sliding-mode pressure law of the PAM after touchdown (paper eqs. 27-29).

        The load equation (27), linearised about the PAM operating point (eq. 11), is
        ``M x2_ddot = F_s + K_a dx_p + K_b dx_p_dot + K_c du + F_g - M g``. With the sliding
        variable (eq. 28; R-14: shifted to the static sag when ``landing.shifted_surface``)::

            s2 = x2_dot + gamma (x2 - x2_star),  x2_star = -M a_r / kbar_l  (0 if unshifted)

        the law (29), with the ``M / K_c`` factor and the ``gamma x2_dot`` term of
        ``s2_dot`` restored (R-13), makes ``s2_dot = -V sgn(s2)`` on the nominal model::

            V  = c_L (alpha |s2|^(1 - eta_L/2) + beta |s2|^(1 + eta_L/2)),
            c_L = pi / (eta_L T_d sqrt(alpha beta))                     (:func:`landing_gain`)
            du = [M g - F_s - K_a dx_p - K_b dx_p_dot - Fbar_g - M gamma x2_dot
                  - M V sgn(s2)] / K_c
            u  = clip(u0 + du, u_min, u_max)

        with ``dx_p = x1 - x2`` (PAM length minus ``x_p0``), ``dx_p_dot = x1_dot - x2_dot``
        and the nominal support force ``Fbar_g = max(0, -kbar_l x2 - cbar_l x2_dot)`` for
        ``x2 < 0``, else 0. R-15 reads the paper's "lambda = 0.4, k = 10" as
        ``eta_L = 0.4``, ``gamma = 10 1/s``.

        Rest point (velocities 0, ``x1 = x2`` as the impedance law enforces): ``s2 = 0`` at
        ``x2 = x2_star`` where the law gives exactly ``u = u0`` (``F_p = F_s``, the support
        carries ``M a_r = -kbar_l x2_star``). With the printed surface (``shifted_surface =
        False``) the rest is ``x2 = 0`` and ``u = u0 + M a_r / K_c`` (PAM carries ``M g``,
        force error ``M a_r``). Both are static equilibria ``M g = F_p + F_g`` of the plant.

        ``boundary_layer = phi > 0`` replaces ``V sgn(s2)`` inside ``|s2| < phi`` by its
        value at ``phi`` times ``s2 / phi`` (as R-8 does for the descent law): continuous,
        linear near 0 with slope ``c_L (alpha phi^(-eta_L/2) + beta phi^(eta_L/2))``, so the
        law can be linearised. ``phi = 0`` (default) is the paper's law: ``|s2|^(1-eta_L/2)``
        has an infinite slope at ``s2 = 0``, where AutoDiffXd reports a zero derivative
        (the value is right; the slope is not: do not linearise it there).

        Args:
            rig: nominal rig (``M = m_l + m_s``, ``g``).
            landing: ``gamma``, ``eta_L``, ``alpha``, ``beta``, ``T_d``, ``shifted_surface``.
            support: nominal support (``kbar_l``, ``cbar_l``) for ``Fbar_g`` and ``x2_star``.
            limits: pressure limits ``u_min``, ``u_max`` (bar).
            operating_point: ``a_r``, ``F_s = f_p0``, ``u0``, ``K_a``, ``K_b``, ``K_c`` of the
                gravity target (:func:`sgo_drake.params.operating_point`; required, and
                it must belong to ``rig``: ``F_s = M (g - a_r)``).
            boundary_layer: ``phi`` (m/s), 0 for the strict law.

        Input ports:
            x1 (m), x1_dot (m/s): drum-side cable point and its velocity.
            x2 (m), x2_dot (m/s): load position (0 at first contact) and velocity.

        Output ports:
            pressure_command (bar): ``u`` clipped to ``[u_min, u_max]`` (direct feedthrough
                of every input).
            pressure_unsaturated (bar): ``u0 + du`` before clipping (feedthrough of every
                input).
            sliding_variable (m/s): ``s2`` (feedthrough of x2, x2_dot).
        """

        def _construct(self, rig: RigParams = RigParams(),
                       landing: LandingControllerParams = LandingControllerParams(),
                       support: SupportParams = SupportParams(),
                       limits: ActuatorLimits = ActuatorLimits(),
                       operating_point: OperatingPoint = None, boundary_layer: float = 0.0,
                       converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            name = "PdTLandingPamController"
            expect_instances(name, ("rig", rig, RigParams),
                             ("landing", landing, LandingControllerParams),
                             ("support", support, SupportParams),
                             ("limits", limits, ActuatorLimits))
            expect_instance(name, "operating_point", operating_point, OperatingPoint,
                            hint=OPERATING_POINT_HINT)
            op = operating_point
            if not math.isclose(op.F_s, rig.M * (rig.g - op.a_r), rel_tol=1e-9, abs_tol=1e-9):
                raise ValueError(
                    f"{name} operating_point.F_s = {op.F_s!r} N does not belong to this rig: "
                    f"M (g - a_r) = {rig.M * (rig.g - op.a_r)!r} N; compute it with "
                    "sgo_drake.params.operating_point from the same parameters")
            if op.K_c == 0 or not math.isfinite(op.K_c):
                raise ValueError(f"{name} operating_point.K_c = {op.K_c!r} N/bar is invalid: "
                                 "allowed values are finite and non-zero")
            if isinstance(boundary_layer, bool) or not isinstance(boundary_layer, (int, float)) \
                    or not math.isfinite(boundary_layer) or boundary_layer < 0:
                raise ValueError(f"{name} boundary_layer = {boundary_layer!r} is invalid: "
                                 "allowed range is [0, inf) m/s")
            self.rig = rig
            self.landing = landing
            self.support = support
            self.limits = limits
            self.operating_point = op
            self.boundary_layer = float(boundary_layer)
            self.x2_star = static_sag(rig, support, op.a_r) if landing.shifted_surface else 0.0
            self.gain = landing_gain(landing)

            self.x1_port = self.DeclareVectorInputPort("x1", 1)
            self.x1_dot_port = self.DeclareVectorInputPort("x1_dot", 1)
            self.x2_port = self.DeclareVectorInputPort("x2", 1)
            self.x2_dot_port = self.DeclareVectorInputPort("x2_dot", 1)
            all_inputs = {self.all_input_ports_ticket()}
            load_inputs = {self.input_port_ticket(p.get_index())
                           for p in (self.x2_port, self.x2_dot_port)}
            self.pressure_command_port = self.DeclareVectorOutputPort(
                "pressure_command", 1, self._calc_pressure_command, all_inputs)
            self.pressure_unsaturated_port = self.DeclareVectorOutputPort(
                "pressure_unsaturated", 1, self._calc_pressure_unsaturated, all_inputs)
            self.sliding_variable_port = self.DeclareVectorOutputPort(
                "sliding_variable", 1, self._calc_sliding_variable, load_inputs)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.landing, other.support, other.limits,
                            other.operating_point, other.boundary_layer, converter=converter)

        # -- the law ------------------------------------------------------------------

        def sliding_variable(self, context):
            """s2 = x2_dot + gamma (x2 - x2_star) [m/s] (eq. 28, R-14)."""
            x2 = self.x2_port.Eval(context)[0]
            x2_dot = self.x2_dot_port.Eval(context)[0]
            return x2_dot + self.landing.gamma * (x2 - self.x2_star)

        def reaching_term(self, s2):
            """V sgn(s2) [m/s^2] of eq. (29), or its boundary-layer version; odd in s2."""
            ld = self.landing
            lo, hi = 1.0 - ld.eta_L / 2.0, 1.0 + ld.eta_L / 2.0
            phi = self.boundary_layer
            if phi > 0:
                # max(|s2|, phi) is |s2| outside the layer and phi inside: there the
                # values at phi, times s2 / phi.
                m = smax(abs(s2), phi)
                return self.gain * (ld.alpha * m ** lo + ld.beta * m ** hi) * s2 / m
            abs_s = abs(s2)
            nonzero = abs_s > 0
            # a base of 1 where s2 = 0 keeps 0^(1 - eta_L/2) out of the AutoDiff chain rule
            base = ite(nonzero, abs_s, carrying(1.0, s2))
            term = self.gain * (ld.alpha * base ** lo + ld.beta * base ** hi) * sign(s2)
            return ite(nonzero, term, carrying(0.0, s2))

        def pressure_increment(self, context):
            """du of eq. (29) with R-13 [bar]."""
            rig, op, gamma = self.rig, self.operating_point, self.landing.gamma
            x1 = self.x1_port.Eval(context)[0]
            x1_dot = self.x1_dot_port.Eval(context)[0]
            x2 = self.x2_port.Eval(context)[0]
            x2_dot = self.x2_dot_port.Eval(context)[0]
            dx_p, dx_p_dot = x1 - x2, x1_dot - x2_dot
            s2 = x2_dot + gamma * (x2 - self.x2_star)
            f_g_bar = support_force(self.support, x2, x2_dot)
            M = rig.M
            wanted = (M * rig.g - op.F_s - op.K_a * dx_p - op.K_b * dx_p_dot - f_g_bar
                      - M * gamma * x2_dot - M * self.reaching_term(s2))
            return wanted / op.K_c

        def pressure_unsaturated(self, context):
            """u0 + du [bar]."""
            return self.operating_point.u0 + self.pressure_increment(context)

        def pressure_command(self, context):
            """u0 + du clipped to [u_min, u_max] [bar]."""
            return clip(self.pressure_unsaturated(context), self.limits.u_min,
                        self.limits.u_max)

        # -- outputs ------------------------------------------------------------------

        def _calc_pressure_command(self, context, output):
            output.SetAtIndex(0, self.pressure_command(context))

        def _calc_pressure_unsaturated(self, context, output):
            output.SetAtIndex(0, self.pressure_unsaturated(context))

        def _calc_sliding_variable(self, context, output):
            output.SetAtIndex(0, self.sliding_variable(context))

    return Impl


PdTLandingPamController = PdTLandingPamController_[None]


def boundary_layer_slope(landing: LandingControllerParams, boundary_layer: float) -> float:
    """d(V sgn(s2))/d s2 inside the layer [1/s^2]: c_L (alpha phi^(-eta_L/2) + beta phi^(eta_L/2)).

    The pressure law's slope in s2 there is ``-M`` times this over ``K_c``.
    """
    if not boundary_layer > 0:
        raise ValueError(f"boundary_layer = {boundary_layer!r} is invalid: allowed range is "
                         "(0, inf) m/s")
    e = landing.eta_L
    return landing_gain(landing) * (landing.alpha * boundary_layer ** (-e / 2)
                                    + landing.beta * boundary_layer ** (e / 2))


#: |df_y/du| below this [N/bar] counts as zero in ForceTrackingPamController.
MIN_PRESSURE_GAIN = 1e-9


@template_system("ForceTrackingPamController_", __name__)
def ForceTrackingPamController_(T):
    class Impl(LeafSystem_[T]):
        """PAM pressure that makes f_y equal a force set point (docs/model.md section 4.3).

        f_y of eq. (10) is affine in ``u``, ``f_y = A + B u``; the law solves ``f_y = F_s``
        at the measured length ``x_p = x_p0 + x1 - x2`` and rate ``xpd = x1_dot - x2_dot``::

            A = f1 + b11 xpd + b21 xpd^2 + k11 x_p + k21 x_p^2
            B = f2 + b12 xpd + b22 xpd^2 + k12 x_p + k22 x_p^2            (df_y/du, N/bar)
            u = clip((F_s - A) / B, u_min, u_max)

        Because f_y is affine in ``u``, the clipped root is the admissible pressure closest
        to the set point for either sign of ``B``. ``B`` changes sign when the PAM stretches
        fast enough (``xpd`` about -1.77 m/s with the defaults, reached in a hard impact
        as the drum keeps going while the load stops); there the force cannot be
        controlled: if ``|B| < MIN_PRESSURE_GAIN`` the law uses ``B = MIN_PRESSURE_GAIN``
        (any pressure is as good; this one avoids a division by zero and saturates).
        The PAM cannot push: a set point below ``f_y`` at ``u_max`` is not reachable and
        the command saturates.

        Args:
            pam: PAM force map (nominal).
            limits: pressure limits ``u_min``, ``u_max`` (bar).
            force_setpoint: ``F_s`` (N), e.g. ``operating_point(...).F_s`` (required).

        Input ports:
            x1 (m), x1_dot (m/s), x2 (m), x2_dot (m/s).

        Output ports:
            pressure_command (bar): clipped (direct feedthrough of every input).
        """

        def _construct(self, pam: PamParams = PamParams(),
                       limits: ActuatorLimits = ActuatorLimits(),
                       force_setpoint: float = None, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            name = "ForceTrackingPamController"
            expect_instances(name, ("pam", pam, PamParams), ("limits", limits, ActuatorLimits))
            if isinstance(force_setpoint, bool) or \
                    not isinstance(force_setpoint, (int, float)) or \
                    not math.isfinite(force_setpoint) or force_setpoint < 0:
                raise ValueError(f"{name} force_setpoint = {force_setpoint!r} is invalid: "
                                 "allowed range is [0, inf) N")
            self.pam = pam
            self.limits = limits
            self.force_setpoint = float(force_setpoint)
            self.x1_port = self.DeclareVectorInputPort("x1", 1)
            self.x1_dot_port = self.DeclareVectorInputPort("x1_dot", 1)
            self.x2_port = self.DeclareVectorInputPort("x2", 1)
            self.x2_dot_port = self.DeclareVectorInputPort("x2_dot", 1)
            self.pressure_command_port = self.DeclareVectorOutputPort(
                "pressure_command", 1, self._calc_pressure_command,
                {self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.pam, other.limits, other.force_setpoint,
                            converter=converter)

        def pressure_gain(self, x_p, x_p_dot):
            """B = df_y/du [N/bar] at length x_p and rate x_p_dot."""
            p = self.pam
            return (p.f2 + p.b12 * x_p_dot + p.b22 * x_p_dot ** 2 + p.k12 * x_p
                    + p.k22 * x_p ** 2)

        def pressure_command(self, context):
            """clip((F_s - A) / B, u_min, u_max) [bar]."""
            p = self.pam
            x_p = p.x_p0 + self.x1_port.Eval(context)[0] - self.x2_port.Eval(context)[0]
            xpd = self.x1_dot_port.Eval(context)[0] - self.x2_dot_port.Eval(context)[0]
            a = p.f1 + p.b11 * xpd + p.b21 * xpd ** 2 + p.k11 * x_p + p.k21 * x_p ** 2
            b = self.pressure_gain(x_p, xpd)
            b = ite(abs(b) < MIN_PRESSURE_GAIN, MIN_PRESSURE_GAIN, b)
            return clip((self.force_setpoint - a) / b, self.limits.u_min, self.limits.u_max)

        def _calc_pressure_command(self, context, output):
            output.SetAtIndex(0, self.pressure_command(context))

    return Impl


ForceTrackingPamController = ForceTrackingPamController_[None]
