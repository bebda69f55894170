"""Predefined-time disturbance observer (paper eq. 15; docs/model.md R-5, R-6)."""

import math

from pydrake.systems.framework import LeafSystem_

from sgo_drake.params import ObserverParams, RigParams
from sgo_drake.scalar import template_system
from sgo_drake.systems.checks import expect_instances

OBSERVER_FORMS = ("descent", "load_cell")


def _base_gain(observer: ObserverParams) -> float:
    """pi / (2 delta_o T_o) [1/s], the factor common to both gain forms."""
    return math.pi / (2.0 * observer.delta_o * observer.T_o)


#: What to do when Linearize meets a sampled law's discrete state (the sampled observer's,
#: a zero-order hold's).
SAMPLED_LINEARIZATION_HINT = (
    "linearise the sampled controller's continuous counterpart "
    "(params.sensors.sample_period = 0: continuous observer, no torque hold)")


@template_system("PdTDisturbanceObserver_", __name__)
def PdTDisturbanceObserver_(T):
    class Impl(LeafSystem_[T]):
        """Predefined-time disturbance observer (PdTDO) of paper eq. (15).

        The observer drives its estimate ``d_hat`` of the drum torque disturbance towards
        the *apparent* disturbance ``d_ap`` computed from the measurements and the nominal
        model (``rig`` holds the nominal values, the bars of the paper)::

            e = d_hat - d_ap
            d_hat_dot = -G e / (|e| + eps_o)                                  (literal)
            d_hat_dot = -pi/(2 delta_o T_o) (1/eps_o + eps_o e^2) e/(|e| + eps_o)  (tangent)
            G = pi / (2 delta_o T_o) (1/eps_o + eps_o)

        ``observer.gain_form`` selects the gain (R-5: the literal constant gain converges
        only practically in predefined time, about ``|e0| / (G - D)``; the tangent-type gain
        settles within ``delta_o T_o`` whatever ``e0``).

        ``form="descent"`` (paper eq. 15, reduced model eq. 7, load lumped in)::

            d_ap = J omega_dot + c_r omega + M g r + tau_w - tau_a

        ``form="load_cell"`` (docs/model.md section 3.2; full plant eq. 8, valid in both
        phases) with the measured cable force ``F_p``::

            d_ap = J_L omega_dot + c_r omega + r F_p + tau_w - tau_a

        with ``J = rig.J``, ``J_L = rig.J_L`` and ``tau_w = rig.drum_weight_torque`` (R-3).

        Inside ``|e| << eps_o`` the literal law is linear with pole ``-G/eps_o`` (about
        -1139 1/s with the defaults, :func:`linear_gain`): the loop is stiff.

        ``sample_period > 0`` makes ``d_hat`` a *discrete* state, updated by forward Euler
        ``d_hat[k+1] = d_hat[k] + sample_period * d_hat_dot(d_hat[k], inputs[k])`` by a
        periodic discrete-update event (offset 0). Forward Euler of the linear part is
        stable only for ``sample_period < 2 / linear_gain(observer)`` (1.76 ms with the
        defaults, :func:`max_sample_period`); the system accepts any period (to show the
        instability), the diagram builders refuse one past the bound
        (:func:`check_sample_period`). With ``sample_period = 0`` (default) ``d_hat`` is a
        continuous state.

        State: ``d_hat`` (N m), continuous or discrete; initial value 0
        (:meth:`set_initial_estimate` changes it in a context).

        Args:
            rig: nominal rig parameters.
            observer: observer gains (``T_o``, ``delta_o``, ``eps_o``, ``gain_form``).
            form: ``"descent"`` or ``"load_cell"``.
            sample_period: 0 for a continuous observer, else the update period [s].

        Input ports:
            omega (rad/s): measured drum speed.
            omega_dot (rad/s^2): measured drum acceleration.
            tau_applied (N m): applied (measured) torque tau_a at the reducer output.
            cable_force (N): measured cable force F_p (``load_cell`` only).

        Output ports:
            d_hat (N m): disturbance estimate (state only, no direct feedthrough).
            d_ap (N m): apparent disturbance (direct feedthrough of the inputs).
        """

        #: what to do when Linearize meets this system's discrete state
        linearization_hint = SAMPLED_LINEARIZATION_HINT

        #: names of the continuous states, in order (the estimate, continuous form)
        state_names = ("d_hat",)

        def _construct(self, rig: RigParams = RigParams(),
                       observer: ObserverParams = ObserverParams(), form: str = "descent",
                       sample_period: float = 0.0, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            expect_instances("PdTDisturbanceObserver", ("rig", rig, RigParams),
                             ("observer", observer, ObserverParams))
            if form not in OBSERVER_FORMS:
                raise ValueError(f"PdTDisturbanceObserver form = {form!r} is invalid: allowed "
                                 f"values are {', '.join(OBSERVER_FORMS)}")
            if isinstance(sample_period, bool) or \
                    not isinstance(sample_period, (int, float)) or \
                    not math.isfinite(sample_period) or sample_period < 0:
                raise ValueError(f"PdTDisturbanceObserver sample_period = {sample_period!r} is "
                                 f"invalid: allowed range is [0, inf) s (0: continuous)")
            self.rig = rig
            self.observer = observer
            self.form = form
            self.sample_period = float(sample_period)
            self.inertia = rig.J if form == "descent" else rig.J_L
            self.base_gain = _base_gain(observer)  # pi / (2 delta_o T_o)
            self.gain = observer.gain  # G

            self.omega_port = self.DeclareVectorInputPort("omega", 1)
            self.omega_dot_port = self.DeclareVectorInputPort("omega_dot", 1)
            self.tau_applied_port = self.DeclareVectorInputPort("tau_applied", 1)
            input_tickets = {self.input_port_ticket(p.get_index()) for p in
                             (self.omega_port, self.omega_dot_port, self.tau_applied_port)}
            if form == "load_cell":
                self.cable_force_port = self.DeclareVectorInputPort("cable_force", 1)
                input_tickets.add(self.input_port_ticket(self.cable_force_port.get_index()))

            # its only event is the periodic update: the compiled backend may copy it to C++
            self.sampled_law = self.is_discrete
            if self.is_discrete:
                self.DeclareDiscreteState(1)
                self.DeclarePeriodicDiscreteUpdateEvent(self.sample_period, 0.0,
                                                        self._discrete_update)
                state_ticket = self.xd_ticket()
            else:
                self.DeclareContinuousState(1)
                state_ticket = self.xc_ticket()
            self.d_hat_port = self.DeclareVectorOutputPort("d_hat", 1, self._calc_d_hat,
                                                           {state_ticket})
            self.d_ap_port = self.DeclareVectorOutputPort("d_ap", 1, self._calc_d_ap,
                                                          input_tickets)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.rig, other.observer, other.form, other.sample_period,
                            converter=converter)

        @property
        def is_discrete(self) -> bool:
            """True when ``d_hat`` is a discrete state (``sample_period > 0``)."""
            return self.sample_period > 0.0

        # -- the law ------------------------------------------------------------------

        def d_hat_value(self, context):
            """The state d_hat [N m]."""
            if self.is_discrete:
                return context.get_discrete_state_vector().GetAtIndex(0)
            return context.get_continuous_state_vector().GetAtIndex(0)

        def d_ap(self, context):
            """Apparent disturbance from the measurements and the nominal model [N m]."""
            rig = self.rig
            omega = self.omega_port.Eval(context)[0]
            omega_dot = self.omega_dot_port.Eval(context)[0]
            tau_a = self.tau_applied_port.Eval(context)[0]
            if self.form == "descent":
                load_torque = rig.M * rig.g * rig.r
            else:
                load_torque = rig.r * self.cable_force_port.Eval(context)[0]
            return (self.inertia * omega_dot + rig.c_r * omega + load_torque
                    + rig.drum_weight_torque - tau_a)

        def rate(self, e):
            """d_hat_dot as a function of the error e = d_hat - d_ap [N m/s]."""
            eps = self.observer.eps_o
            shape = e / (abs(e) + eps)
            if self.observer.gain_form == "literal":
                return -self.gain * shape
            return -self.base_gain * (1.0 / eps + eps * e * e) * shape

        def d_hat_dot(self, context):
            """The observer law of eq. (15) [N m/s]."""
            return self.rate(self.d_hat_value(context) - self.d_ap(context))

        def DoCalcTimeDerivatives(self, context, derivatives):
            if self.is_discrete:  # no continuous state: nothing to write
                return
            derivatives.get_mutable_vector().SetAtIndex(0, self.d_hat_dot(context))

        def _discrete_update(self, context, discrete_state):
            d_next = self.d_hat_value(context) + self.sample_period * self.d_hat_dot(context)
            discrete_state.get_mutable_vector().SetAtIndex(0, d_next)

        def set_initial_estimate(self, context, value) -> None:
            """Set d_hat [N m] in this system's ``context``."""
            if self.is_discrete:
                context.get_mutable_discrete_state_vector().SetAtIndex(0, value)
            else:
                context.get_mutable_continuous_state_vector().SetAtIndex(0, value)

        # -- outputs ------------------------------------------------------------------

        def _calc_d_hat(self, context, output):
            output.SetAtIndex(0, self.d_hat_value(context))

        def _calc_d_ap(self, context, output):
            output.SetAtIndex(0, self.d_ap(context))

    return Impl


PdTDisturbanceObserver = PdTDisturbanceObserver_[None]


def _effective_gain(observer: ObserverParams) -> float:
    """Smallest gain of the observer's nonlinearity near e = 0 [N m/s].

    Literal form: G. Tangent form: pi/(2 delta_o T_o) / eps_o, the minimum over e of
    pi/(2 delta_o T_o) (1/eps_o + eps_o e^2).
    """
    if observer.gain_form == "literal":
        return observer.gain
    return _base_gain(observer) / observer.eps_o


def residual_radius(observer: ObserverParams, max_disturbance_rate: float,
                    model_error_bound: float = 0.0) -> float:
    """Radius eps_d of the set |d_hat - d| converges into (R-6, from the proof of Theorem 1).

    ``eps_d = (Delta_d (G + D) + D eps_o) / (G - D)`` with ``D = max |d_dot|`` [N m/s]
    (``max_disturbance_rate``) and ``Delta_d >= |d_ap - d|`` [N m] (``model_error_bound``).
    For the tangent gain form, G is replaced by its smallest value near the residual set,
    ``pi / (2 delta_o T_o eps_o)`` (conservative). Raises ValueError if ``G <= D``.

    With eps_o = 0.4, delta_o = 0.5, T_o = 0.02 s: 0.030 N m for d1 (D = 10 pi) and
    0.039 N m for d2 (D = 13 pi).
    """
    D = float(max_disturbance_rate)
    delta_d = float(model_error_bound)
    if not math.isfinite(D) or D < 0:
        raise ValueError(f"residual_radius max_disturbance_rate = {max_disturbance_rate!r} is "
                         f"invalid: allowed range is [0, inf) N m/s")
    if not math.isfinite(delta_d) or delta_d < 0:
        raise ValueError(f"residual_radius model_error_bound = {model_error_bound!r} is "
                         f"invalid: allowed range is [0, inf) N m")
    G = _effective_gain(observer)
    if not G > D:
        raise ValueError(f"residual_radius: observer gain G = {G:g} N m/s must exceed "
                         f"max_disturbance_rate D = {D:g} N m/s (no residual set otherwise)")
    return (delta_d * (G + D) + D * observer.eps_o) / (G - D)


def linear_gain(observer: ObserverParams) -> float:
    """Slope of -d_hat_dot in e at e = 0 [1/s]: the observer's pole inside |e| << eps_o.

    Literal form: ``G / eps_o`` (about 1139 1/s with the defaults). Tangent form:
    ``pi / (2 delta_o T_o) / eps_o^2``.
    """
    if observer.gain_form == "literal":
        return observer.gain / observer.eps_o
    return _base_gain(observer) / observer.eps_o**2


def max_sample_period(observer: ObserverParams) -> float:
    """Stability bound of the sampled (forward Euler) observer [s]: ``2 / linear_gain``.

    Near ``e = 0`` the update ``d_hat[k+1] = d_hat[k] + h d_hat_dot[k]`` is, for the error
    against a constant ``d_ap``, ``e[k+1] = (1 - h k) e[k]`` with ``k = linear_gain(observer)``:
    it decays only for ``0 < h < 2 / k``. Literal form: ``2 eps_o / G`` (1.756 ms with the
    defaults); tangent form: ``2 eps_o^2 / (pi / (2 delta_o T_o))`` (2.037 ms). Past the
    bound a small error grows (by ``|1 - h k| > 1`` a sample) until the saturation of
    ``e / (|e| + eps_o)`` stops it: the literal law chatters at the Nyquist rate with
    ``|e| = h G / 2 - eps_o``, which the torque loop amplifies (hundreds of N of load-cell
    force at 3 ms on the reduced descent). The tangent gain grows like ``e^2``, so there
    the bound holds near ``e = 0`` only.
    """
    return 2.0 / linear_gain(observer)


def check_sample_period(observer: ObserverParams, sample_period: float,
                        name: str = "sensors.sample_period") -> None:
    """Raise ValueError naming ``name`` unless ``sample_period`` is 0 (continuous) or below
    :func:`max_sample_period` (the discretised observer's stability bound)."""
    h = float(sample_period)
    if h <= 0.0:
        return
    bound = max_sample_period(observer)
    if h < bound:
        return
    if observer.gain_form == "literal":
        formula = "2 / (G/eps_o)"
    else:
        formula = "2 / (pi/(2 delta_o T_o) / eps_o^2)"
    raise ValueError(
        f"{name} = {h:g} s is invalid: must be < {formula} = {bound * 1e3:.4g} ms for the "
        f"discretised observer to be stable (forward Euler of its linear pole "
        f"{linear_gain(observer):.4g} 1/s; observer.T_o = {observer.T_o:g}, delta_o = "
        f"{observer.delta_o:g}, eps_o = {observer.eps_o:g}, gain_form = "
        f"{observer.gain_form}); allowed range is [0, {bound:.4g}) s (0: continuous)")
