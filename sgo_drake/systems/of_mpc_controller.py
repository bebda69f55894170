"""Output-feedback linear MPC of the descent: the paper's OF-MPC baseline (Section 4, [39]).

A discrete-time controller: every ``period`` a state observer (steady-state Kalman filter
or Luenberger) updates its estimate of the drum speed and of a constant drum-torque
disturbance from the measured ``omega`` and the applied torque, then one box-constrained
QP over the horizon gives the torque. The QP is a Drake ``MathematicalProgram`` built once;
each period only its linear cost term is updated.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions
from pydrake.systems.framework import LeafSystem

from sgo_drake.params import OfMpcParams
from sgo_drake.params import ActuatorLimits, RigParams
from sgo_drake.systems.box_qp import box_qp
from sgo_drake.systems.checks import expect_instances

QP_SOLVERS = {"clarabel": ClarabelSolver, "osqp": OsqpSolver}

# Layout of the discrete state.
ESTIMATE_GROUP = 0  # group 0: [omega_hat (rad/s), d_hat (N m), tau (N m)]
STATS_GROUP = 1  # group 1: the QP bookkeeping below
STAT_NAMES = ("qp_solves", "qp_failures", "qp_slow_solves", "qp_solve_time",
              "qp_solve_time_max", "qp_bound_violation_max")


def qp_statistics_from(values) -> dict:
    """The QP bookkeeping vector (by :data:`STAT_NAMES`) as a dict; counters as ints."""
    out = {name: float(v) for name, v in zip(STAT_NAMES, values)}
    for name in ("qp_solves", "qp_failures", "qp_slow_solves"):
        out[name] = int(round(out[name]))
    return out


# --------------------------------------------------------------------------------------
# The model and the design (plain functions, reused by the tests and analyses).


def discretise_reduced_model(rig: RigParams, period: float) -> tuple:
    """(a, b) of the zero-order-hold discretisation of the reduced model (paper eq. 7).

    ``J omega_dot = -c_r omega + u`` with ``u = tau + d - M g r - tau_w`` held over a
    period ``h`` gives ``omega[k+1] = a omega[k] + b u[k]`` with ``a = exp(-c_r h / J)``,
    ``b = (1 - a) / c_r`` (``h / J`` if ``c_r = 0``) [rad/(s N m)].
    """
    a = math.exp(-rig.c_r * period / rig.J)
    b = (1.0 - a) / rig.c_r if rig.c_r > 0 else period / rig.J
    return a, b


def augmented_model(rig: RigParams, period: float) -> tuple:
    """(A, B, C) of the observer model, state ``[omega, d]``, input ``tau - M g r - tau_w``.

    ``x[k+1] = A x[k] + B (tau[k] - tau_load)``, ``y = C x``: ``A = [[a, b], [0, 1]]``,
    ``B = [[b], [0]]``, ``C = [[1, 0]]`` (the disturbance is modelled constant).
    """
    a, b = discretise_reduced_model(rig, period)
    A = np.array([[a, b], [0.0, 1.0]])
    B = np.array([[b], [0.0]])
    C = np.array([[1.0, 0.0]])
    return A, B, C


def observer_gain(rig: RigParams, mpc: OfMpcParams) -> np.ndarray:
    """Current-estimator gain L (2 x 1) of ``x_hat = x_pred + L (y - C x_pred)``.

    ``kalman``: steady-state Kalman filter (``scipy.linalg.solve_discrete_are``) for a
    random-walk disturbance of rate std ``disturbance_rate_std`` (process covariance
    ``diag(0, (sigma_d h)^2)``) and speed noise std ``omega_noise_std`` (``R``).
    ``luenberger``: both roots of the error dynamics ``(I - L C) A`` at
    ``exp(-observer_pole h)`` (Ackermann's formula on the pair ``(A, C A)``).
    """
    h = mpc.period
    A, _, C = augmented_model(rig, h)
    if mpc.observer == "kalman":
        Q = np.diag([0.0, (mpc.disturbance_rate_std * h) ** 2])
        R = np.array([[mpc.omega_noise_std ** 2]])
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)  # prior covariance
        return P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    z = math.exp(-mpc.observer_pole * h)
    Ct = C @ A  # e[k+1] = (A - L C A) e[k]
    O = np.vstack([Ct, Ct @ A])
    phi = A @ A - 2.0 * z * A + z * z * np.eye(2)  # (A - z I)^2
    return phi @ np.linalg.solve(O, np.array([[0.0], [1.0]]))


def prediction_matrices(a: float, b: float, horizon: int) -> tuple:
    """(Phi, Gamma, G_d) of ``omega[k+j] = Phi_j omega[k] + Gamma_j U + G_d,j delta``.

    ``U = [tau[k], ..., tau[k+N-1]]``, ``delta = d - tau_load`` held over the horizon,
    ``j = 1..N``: ``Phi_j = a^j``, ``Gamma_ji = a^(j-1-i) b`` for ``i < j``, ``G_d = Gamma 1``.
    """
    N = horizon
    Phi = a ** np.arange(1, N + 1)
    Gamma = np.zeros((N, N))
    for j in range(N):
        for i in range(j + 1):
            Gamma[j, i] = a ** (j - i) * b
    return Phi, Gamma, Gamma @ np.ones(N)


def default_osqp_options(solver_id, options: SolverOptions | None) -> SolverOptions:
    """``options`` if given; else, for OSQP: quiet, no polishing, tolerances 1e-9.

    OSQP 1.0 prints "Polishing not needed ..." on every solve without an active bound,
    whatever its ``verbose`` setting, so polishing is off; its default tolerances (1e-3)
    then leave bound violations up to 0.02 N m and first-move errors of 2e-6 N m, while
    ``eps_abs = eps_rel = 1e-9`` gives 2e-8 N m and 1e-11 N m for about 25 % more time
    (measured on this QP). Clarabel's defaults give about 1e-7 N m.
    """
    if options is not None:
        return options
    out = SolverOptions()
    if solver_id == OsqpSolver.id():
        for key, value in (("verbose", 0), ("polishing", 0), ("eps_abs", 1e-9),
                           ("eps_rel", 1e-9)):
            out.SetOption(solver_id, key, value)
    return out


@dataclass(frozen=True)
class MpcLinearLaw:
    """The OF-MPC without active constraints: a linear discrete-time controller.

    Control (first move of the unconstrained QP), every ``period``::

        tau[k] = K_state @ [omega_hat, d_hat, tau[k-1]] + K_ref @ [omega_ref, omega_ref_dot]
                 + offset

    Estimator (current form; ``tau_a`` the torque applied over the last period)::

        x_pred = A x_hat[k-1] + B (tau_a - load_torque)
        x_hat[k] = x_pred + L (omega[k] - C x_pred),      x = [omega (rad/s), d (N m)]

    Units: K_state [N m s/rad, -, -], K_ref [N m s/rad, N m s^2/rad], offset [N m].
    """

    K_state: np.ndarray  # 1 x 3
    K_ref: np.ndarray  # 1 x 2
    offset: float
    A: np.ndarray  # 2 x 2
    B: np.ndarray  # 2 x 1
    C: np.ndarray  # 1 x 2
    L: np.ndarray  # 2 x 1
    load_torque: float
    period: float


# --------------------------------------------------------------------------------------


class MpcLeafSystem(LeafSystem):
    """What the descent and the landing OF-MPC share: the discrete state in two groups
    (``ESTIMATE_GROUP``: the estimate and the held command; ``STATS_GROUP``: the QP bookkeeping of
    :data:`STAT_NAMES`), one periodic update, and the QP counters as output ports."""

    def _declare_mpc_state(self, estimate0, period: float, update) -> set:
        """Declare both groups and the periodic update at offset 0; returns the
        estimate's ticket set (for the ports computed from it)."""
        est_index = self.DeclareDiscreteState(np.asarray(estimate0, float))
        stats_index = self.DeclareDiscreteState(np.zeros(len(STAT_NAMES)))
        assert (int(est_index), int(stats_index)) == (ESTIMATE_GROUP, STATS_GROUP)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, update)
        self._stats_ticket = self.discrete_state_ticket(stats_index)
        return {self.discrete_state_ticket(est_index)}

    def _declare_qp_ports(self) -> None:
        """Output ports ``qp_failures``, ``qp_slow_solves``, ``qp_solve_time`` (after the
        controller's own ports, so those keep their indices)."""
        for name in ("qp_failures", "qp_slow_solves", "qp_solve_time"):
            self.DeclareVectorOutputPort(
                name, 1, lambda context, output, i=STAT_NAMES.index(name):
                output.SetAtIndex(0, self._stats(context)[i]), {self._stats_ticket})

    @staticmethod
    def _estimate(context):
        return context.get_discrete_state(ESTIMATE_GROUP).get_value()

    def solve_qp(self, gradient):
        """Solve the QP with this period's linear cost ``gradient`` by the solver.
        Returns (result, wall time [s]); updates the cost only."""
        self.linear_cost.evaluator().UpdateCoefficients(gradient, 0.0)
        start = time.perf_counter()
        result = self.solver.Solve(self.prog, None, self.solver_options)
        return result, time.perf_counter() - start

    #: solve periods with an active bound by :func:`~sgo_drake.systems.box_qp.box_qp` (exact;
    #: the solver only if it does not settle), where its method settles (module docstring)
    active_set = False

    def _period_solution(self, gradient, first: bool = False):
        """(the QP's variables or None, wall time [s]) for this period's ``gradient``: in
        closed form when no bound is active (``closed_form``), then by the active-set
        method (``active_set``), else by the solver. ``first``: the run's first period (the
        active-set method then starts without the previous period's active set)."""
        if self.closed_form:
            start = time.perf_counter()
            unconstrained, feasible = self._unconstrained_minimiser(gradient)
            w = unconstrained if feasible else None
            if w is None and self.active_set:
                w = self._active_set_solution(gradient, unconstrained, first)
            if w is not None:
                self.linear_cost.evaluator().UpdateCoefficients(gradient, 0.0)
                return w, time.perf_counter() - start
        result, wall = self.solve_qp(gradient)
        return (result.GetSolution(self.decision_variables) if result.is_success() else None,
                wall)

    def _prepare_closed_form(self, lower, upper) -> None:
        """Invert the QP's Hessian once (by its Cholesky factor: a matrix-vector product a
        period, 2-3 us, where a triangular solve through scipy took 20-40 us; the two agree
        to 4e-16 relative); ``lower``/``upper`` bound the QP's variables."""
        n = self.hessian.shape[0]
        inverse = scipy.linalg.cho_solve(scipy.linalg.cho_factor(self.hessian), np.eye(n))
        self._hessian_inverse = 0.5 * (inverse + inverse.T)
        self._variable_bounds = (np.asarray(lower, float), np.asarray(upper, float))
        self._active_guess = None  # the last active set box_qp found (a first guess)

    def _unconstrained_minimiser(self, gradient):
        """(``-H^-1 g``, whether it meets every bound)."""
        w = -(self._hessian_inverse @ gradient)
        lower, upper = self._variable_bounds
        return w, bool(((w >= lower) & (w <= upper)).all())

    def closed_form_solution(self, gradient):
        """The QP's variables at its unconstrained minimiser ``-H^-1 g`` if that meets every
        bound, else None (then a bound is active and the solver is needed).

        A convex QP whose unconstrained minimiser is feasible has it as its solution (the
        KKT conditions hold with no active constraint), so this *is* the MPC's QP solved,
        exactly, by one product with ``H^-1`` instead of an interior-point run (about 180
        us a period, most of an OF-MPC run's time). ``solve`` still calls the solver; the
        tests check the two agree. ``closed_form=False`` (constructor) always calls the
        solver.
        """
        w, feasible = self._unconstrained_minimiser(gradient)
        return w if feasible else None

    def _active_set_solution(self, gradient, unconstrained, first: bool):
        # the previous period's active set is only a first guess (the solution is unique
        # and its KKT conditions are checked), so it may live outside the context; each run
        # starts without it, so that a run's result does not depend on the runs before
        lower, upper = self._variable_bounds
        found = box_qp(self.hessian, gradient, lower, upper, unconstrained=unconstrained,
                       guess=None if first else self._active_guess)
        if found is None:
            return None
        w, self._active_guess = found
        return w

    def fresh_copy(self):
        """An equal, unconnected controller for another diagram (a float-only Python
        system has no scalar converter, so Drake's ``Clone`` cannot copy it)."""
        copy = type(self)(**self._arguments)
        copy.set_name(self.get_name())
        return copy

    @staticmethod
    def _stats(context):
        return context.get_discrete_state(STATS_GROUP).get_value()

    def qp_statistics(self, context) -> dict:
        """The QP bookkeeping in ``context`` (this system's), by :data:`STAT_NAMES`."""
        return qp_statistics_from(self._stats(context))


class OutputFeedbackMpcController(MpcLeafSystem):
    """OF-MPC: steady-state observer plus a box-constrained QP each period (float only).

    A discrete-time system (period ``h = mpc.period``, periodic discrete update at offset
    0); it supports ``float`` only: the QP solve is not scalar-generic.

    **Model** (paper eq. 7, nominal ``rig``, zero-order hold, :func:`augmented_model`)::

        omega[k+1] = a omega[k] + b (tau[k] + d[k] - tau_load),   d[k+1] = d[k]
        tau_load = M g r + tau_w

    **Observer** at ``t_k`` (:func:`observer_gain`), from the measured ``omega[k]`` and the
    torque ``tau_applied`` that acted over ``[t_{k-1}, t_k)`` (the input's value at ``t_k``
    before the update; the first update sets ``omega_hat = omega[0]`` and keeps the
    initial ``d_hat``, 0 unless :meth:`set_initial_state`)::

        x_pred = A x_hat[k-1] + B (tau_applied - tau_load)
        x_hat[k] = x_pred + L (omega[k] - x_pred[0])

    **QP** over ``N = mpc.horizon`` moves ``U``, the reference extrapolated with its
    rate (exact for the descent ramp), ``omega_ref[k+j] = omega_ref[k] + j h omega_ref_dot``::

        min  sum_{j=1..N} q (omega[k+j] - omega_ref[k+j])^2
             + sum_{i=0..N-1} r (tau_i - tau_{i-1} - c_r h omega_ref_dot)^2
        s.t. tau_min <= tau_i <= tau_max,     tau_{-1} = tau[k-1]  (the last command)

    with the prediction of :func:`prediction_matrices` (the disturbance held at ``d_hat``).
    ``c_r h omega_ref_dot`` is the torque step per period that holds the reference ramp in
    the model (``(1 - a) / b = c_r``), so the rate weight does not oppose the torque ramp
    that tracking needs (small at the defaults: ``c_r |omega_ref_dot|`` is 1-2.3 N m/s).
    ``q = tracking_weight`` [1/(rad/s)^2], ``r = torque_rate_weight`` [1/(N m)^2]; only the
    ratio ``r / q`` matters (the cost is normalised for the solver). The Hessian and the
    bounds are constant: the program is built once here, and each period only the linear
    cost's coefficients are updated (``LinearCost.UpdateCoefficients``). A period with no
    bound active takes the unconstrained minimiser; one with a bound active, the exact
    active-set method of :mod:`sgo_drake.systems.box_qp`; the solver runs only if that
    does not settle (or always, with ``closed_form=False``).

    **Tuning** (defaults ``r / q = 1e-6 (rad/s)^2/(N m)^2``, ``N = 20``, ``h = 1 ms``).
    With perfect state, ``r / q = 1e-6`` puts the two control roots at ``|z| = 0.35``, an
    equivalent ``1050 1/s``: the bandwidth of PdTRC + PdTDO (815 and 1139 1/s). A sweep on
    the Moon d2 descent (reduced plant, 0.5 s) over ``r / q = 1e-9 .. 1e-5`` gave
    ``force_error_max_after_Tp`` 0.140 .. 0.154 N: smaller weights approach deadbeat
    (roots near 0, 3000-4000 1/s) and gain under 2 %, larger ones lag. ``N`` between 5 and
    50 changes nothing while no bound is active. The Kalman covariances are physical:
    ``disturbance_rate_std = 13 pi N m/s`` is the largest ``|d_dot|`` of d2, and
    ``omega_noise_std = 1e-4 rad/s`` an encoder-speed noise floor (estimator roots at an
    equivalent 656 1/s; 1e-3 rad/s would give 202 1/s and twice the force error).
    Most of the remaining error is the zero-order hold itself: ``d`` moves by up to
    ``13 pi h = 0.04 N m`` within a period, 0.3 N of force at ``M R / J = 7.1 N/(N m)``.

    **Failures.** A solve that does not succeed (or returns a non-finite value) keeps the
    previous torque and increments ``qp_failures``; a solve whose wall time exceeds ``h``
    increments ``qp_slow_solves``. The first move is projected onto the box (the largest
    projection, i.e. the solver's bound violation, is kept as ``qp_bound_violation_max``).
    All counters live in the context's discrete state (:meth:`qp_statistics`).

    Args:
        rig: nominal rig parameters.
        mpc: MPC options (period, horizon, weights, observer, solver).
        limits: actuator limits, the QP's bounds.
        initial_omega: the speed estimate before the first update [rad/s] (the first
            update replaces it by the measurement).
        initial_torque: the command before the first update [N m]; default
            ``M g r + tau_w`` (the hold torque); the descent adder passes the descent
            equilibrium torque.
        solver_options: optional Drake ``SolverOptions`` for the QP solver.

    Input ports:
        omega (rad/s): measured drum speed.
        omega_ref (rad/s): reference drum speed.
        omega_ref_dot (rad/s^2): reference drum acceleration.
        tau_applied (N m): torque applied to the rig (after saturation and hold).

    Output ports (all from the discrete state, no direct feedthrough):
        tau (N m): torque command.
        omega_hat (rad/s), d_hat (N m): the observer's estimates.
        qp_failures (-), qp_slow_solves (-): counts since the start.
        qp_solve_time (s): wall time of the latest solve.

    State: group 0 ``[omega_hat, d_hat, tau]``; group 1 :data:`STAT_NAMES`.
    """

    #: what to do when Linearize meets this system's discrete state
    linearization_hint = ("the OF-MPC is a discrete-time controller: use "
                          "ofmpc_linear_model(...) (its unconstrained law, a discrete "
                          "LinearModel at dt = h); linearize_closed_loop does so for "
                          "controller 'ofmpc'")

    active_set = True  # its QP settles in a few iterations (sgo_drake.systems.box_qp)

    def __init__(self, rig: RigParams = RigParams(), mpc: OfMpcParams = OfMpcParams(),
                 limits: ActuatorLimits = ActuatorLimits(), initial_omega: float = 0.0,
                 initial_torque: float | None = None,
                 solver_options: SolverOptions | None = None, closed_form: bool = True):
        super().__init__()
        self._arguments = dict(rig=rig, mpc=mpc, limits=limits, initial_omega=initial_omega,
                               initial_torque=initial_torque, solver_options=solver_options,
                               closed_form=closed_form)
        self.closed_form = bool(closed_form)
        expect_instances("OutputFeedbackMpcController", ("rig", rig, RigParams),
                         ("mpc", mpc, OfMpcParams), ("limits", limits, ActuatorLimits))
        self.rig = rig
        self.mpc = mpc
        self.limits = limits
        self.period = float(mpc.period)
        self.horizon = int(mpc.horizon)
        self.load_torque = rig.M * rig.g * rig.r + rig.drum_weight_torque
        if initial_torque is None:
            initial_torque = self.load_torque
        if not limits.tau_min <= initial_torque <= limits.tau_max:
            raise ValueError(f"OutputFeedbackMpcController initial_torque = {initial_torque!r}"
                             f" is invalid: allowed range is [{limits.tau_min:g}, "
                             f"{limits.tau_max:g}] N m (the torque limits)")
        self.initial_omega = float(initial_omega)
        self.initial_torque = float(initial_torque)

        # -- design -------------------------------------------------------------------
        h, N = self.period, self.horizon
        self.A, self.B, self.C = augmented_model(rig, h)
        self.L = observer_gain(rig, mpc)
        a, b = discretise_reduced_model(rig, h)
        Phi, Gamma, G_d = prediction_matrices(a, b, N)
        q, r = mpc.tracking_weight, mpc.torque_rate_weight
        D = np.eye(N) - np.eye(N, k=-1)  # (D U)_i = tau_i - tau_{i-1}, tau_{-1} by e1 below
        e1 = np.zeros(N)
        e1[0] = 1.0
        hessian = 2.0 * (q * Gamma.T @ Gamma + r * D.T @ D)
        steps = h * np.arange(1, N + 1)
        # gradient = G @ [omega_hat, delta, tau_prev, omega_ref, omega_ref_dot] with
        # delta = d_hat - tau_load; the rate term penalises tau_i - tau_{i-1} - c_r h
        # omega_ref_dot, the torque ramp that holds the reference ramp (see the docstring)
        rate_ss = rig.c_r * h
        G = 2.0 * np.column_stack([q * Gamma.T @ Phi, q * Gamma.T @ G_d, -r * D.T @ e1,
                                   -q * Gamma.T @ np.ones(N),
                                   -q * Gamma.T @ steps - r * rate_ss * D.T @ np.ones(N)])
        self.cost_scale = N / np.trace(hessian)  # normalised for the solver (same argmin)
        self.hessian = hessian * self.cost_scale
        self.gradient_matrix = G * self.cost_scale

        # -- the QP, built once -------------------------------------------------------
        self.prog = MathematicalProgram()
        self.U = self.decision_variables = self.prog.NewContinuousVariables(N, "tau")
        self.quadratic_cost = self.prog.AddQuadraticCost(self.hessian, np.zeros(N), self.U,
                                                         is_convex=True)
        self.linear_cost = self.prog.AddLinearCost(np.zeros(N), 0.0, self.U)
        self.bounds = self.prog.AddBoundingBoxConstraint(limits.tau_min, limits.tau_max,
                                                         self.U)
        self.solver = QP_SOLVERS[mpc.solver]()
        if not self.solver.available():
            raise RuntimeError(f"OutputFeedbackMpcController: solver {mpc.solver!r} is not "
                               f"available in this Drake build")
        self.solver_options = default_osqp_options(self.solver.solver_id(), solver_options)
        self._prepare_closed_form(np.full(N, limits.tau_min), np.full(N, limits.tau_max))

        # -- ports and state ----------------------------------------------------------
        self.omega_port = self.DeclareVectorInputPort("omega", 1)
        self.omega_ref_port = self.DeclareVectorInputPort("omega_ref", 1)
        self.omega_ref_dot_port = self.DeclareVectorInputPort("omega_ref_dot", 1)
        self.tau_applied_port = self.DeclareVectorInputPort("tau_applied", 1)
        est = self._declare_mpc_state([self.initial_omega, 0.0, self.initial_torque], h,
                                      self._update)
        self.tau_port = self.DeclareVectorOutputPort("tau", 1, self._calc_tau, est)
        self.omega_hat_port = self.DeclareVectorOutputPort("omega_hat", 1,
                                                           self._calc_omega_hat, est)
        self.d_hat_port = self.DeclareVectorOutputPort("d_hat", 1, self._calc_d_hat, est)
        self._declare_qp_ports()

    # -- state access -------------------------------------------------------------------

    def set_initial_state(self, context, omega_hat: float, d_hat: float = 0.0,
                          tau: float | None = None) -> None:
        """Set the estimate and the held command in this system's ``context``."""
        tau = self.initial_torque if tau is None else tau
        context.get_mutable_discrete_state(ESTIMATE_GROUP).SetFromVector([omega_hat, d_hat, tau])

    # -- the law ------------------------------------------------------------------------

    def observe(self, x_prev, tau_applied, omega_measured, first: bool):
        """x_hat[k] from x_hat[k-1] (2,), the applied torque and the measured speed."""
        x_prev = np.asarray(x_prev, float)
        if first:  # no torque has acted yet: start from the measurement, d_hat as set
            return np.array([omega_measured, x_prev[1]])
        x_pred = self.A @ x_prev + self.B[:, 0] * (tau_applied - self.load_torque)
        return x_pred + self.L[:, 0] * (omega_measured - x_pred[0])

    def gradient(self, omega_hat, d_hat, tau_prev, omega_ref, omega_ref_dot):
        """Linear cost coefficients of the (normalised) QP for this period."""
        v = np.array([omega_hat, d_hat - self.load_torque, tau_prev, omega_ref, omega_ref_dot])
        return self.gradient_matrix @ v

    def solve(self, omega_hat, d_hat, tau_prev, omega_ref, omega_ref_dot):
        """Solve this period's QP. Returns (result, wall time [s]); updates the cost only."""
        return self.solve_qp(self.gradient(omega_hat, d_hat, tau_prev, omega_ref,
                                           omega_ref_dot))

    def _update(self, context, discrete_state):
        est = self._estimate(context)
        stats = np.array(self._stats(context), copy=True)
        first = stats[0] == 0
        x_hat = self.observe(est[:2], self.tau_applied_port.Eval(context)[0],
                             self.omega_port.Eval(context)[0], first)
        tau_prev = est[2]
        reference = (self.omega_ref_port.Eval(context)[0],
                     self.omega_ref_dot_port.Eval(context)[0])
        U, wall = self._period_solution(self.gradient(x_hat[0], x_hat[1], tau_prev,
                                                      *reference), first)
        tau = float("nan") if U is None else float(U[0])
        if math.isfinite(tau):
            lo, hi = self.limits.tau_min, self.limits.tau_max
            violation = max(lo - tau, tau - hi, 0.0)
            stats[5] = max(stats[5], violation)
            tau = min(max(tau, lo), hi)
        else:  # never silently: hold the previous torque and count
            stats[1] += 1
            tau = tau_prev
        stats[0] += 1
        stats[2] += wall > self.period
        stats[3] = wall
        stats[4] = max(stats[4], wall)
        discrete_state.get_mutable_vector(ESTIMATE_GROUP).SetFromVector([x_hat[0], x_hat[1], tau])
        discrete_state.get_mutable_vector(STATS_GROUP).SetFromVector(stats)

    # -- outputs ------------------------------------------------------------------------

    def _calc_tau(self, context, output):
        output.SetAtIndex(0, self._estimate(context)[2])

    def _calc_omega_hat(self, context, output):
        output.SetAtIndex(0, self._estimate(context)[0])

    def _calc_d_hat(self, context, output):
        output.SetAtIndex(0, self._estimate(context)[1])

    # -- linear analysis ------------------------------------------------------------------

    def unconstrained_gain(self) -> MpcLinearLaw:
        """The first move of the unconstrained QP as a linear law, with the observer.

        ``U* = -H^-1 g`` with ``g`` linear in ``[omega_hat, d_hat - tau_load, tau_prev,
        omega_ref, omega_ref_dot]``; the first row gives ``K_state``, ``K_ref`` and the
        offset ``-K_d tau_load`` (:class:`MpcLinearLaw`). Valid while no bound is active.
        """
        K = -np.linalg.solve(self.hessian, self.gradient_matrix)[0]  # (5,)
        return MpcLinearLaw(K_state=K[[0, 1, 2]].reshape(1, 3), K_ref=K[[3, 4]].reshape(1, 2),
                            offset=float(-K[1] * self.load_torque), A=self.A.copy(),
                            B=self.B.copy(), C=self.C.copy(), L=self.L.copy(),
                            load_torque=self.load_torque, period=self.period)
