"""Output-feedback linear MPC of the landing buffering phase: the paper's OF-MPC after touchdown.

A discrete-time controller: every ``period`` a steady-state observer updates its estimate
of the rig's state and of two constant disturbances (drum torque, force on the load) from
the measured ``x1``, ``omega``, ``x2``, ``F_p`` and the applied torque and pressure; then
one box-constrained QP over the horizon gives the torque and the pressure. The model is
the full plant (paper eqs. 8-10) linearised about the landing rest point. The QP is a Drake
``MathematicalProgram`` built once; each period only its linear cost term is updated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

from sgo_drake.params import (ActuatorLimits, LandingOfMpcParams, OperatingPoint, RigParams,
                              SupportParams)
from sgo_drake.systems.checks import OPERATING_POINT_HINT, expect_instance, expect_instances
from sgo_drake.systems.of_mpc_controller import (ESTIMATE_GROUP, QP_SOLVERS, STATS_GROUP,
                                                 MpcLeafSystem)
from sgo_drake.systems.of_mpc_controller import STAT_NAMES  # noqa: F401 (re-exported)
from sgo_drake.systems.of_mpc_controller import default_osqp_options as _osqp_options
from sgo_drake.systems.pdt_landing_pam_controller import static_sag


# Layout of the discrete state.
# group 0 (ESTIMATE_GROUP): x_hat (n, see STATE_NAMES), the held [tau, u], initialised (0/1);
# group 1 (STATS_GROUP): the QP bookkeeping of STAT_NAMES, shared with the descent OF-MPC
STATE_NAMES = ("x1", "x1_dot", "x2", "x2_dot", "d", "d_load")  # deviations, see the model
LAG_STATE_NAME = "u"  # the 7th state with a valve lag: the acting pressure (deviation)
#: Rows of the cost output o = C_cost z + D_cost v.
COST_OUTPUTS = ("force_error", "x1_dot", "x2_dot", "slack")


def _default_options(solver_id, options: SolverOptions | None) -> SolverOptions:
    """``options`` if given; else OSQP as the descent OF-MPC sets it (quiet, tolerances
    1e-9), and Clarabel with gap and feasibility tolerances 1e-10 (its defaults, 1e-8,
    leave first-move errors of about 2e-5 N m on this QP; 1e-10 gives 2e-7 N m for about
    5 % more time, measured)."""
    if options is not None or solver_id != ClarabelSolver.id():
        return _osqp_options(solver_id, options)
    out = SolverOptions()
    for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
        out.SetOption(solver_id, key, 1e-10)
    return out


# --------------------------------------------------------------------------------------
# The model (plain functions, reused by the tests and analyses).


@dataclass(frozen=True)
class LandingRestPoint:
    """The landing rest point the model is linearised about (R-14).

    Load at the static sag ``x2_star = -M a_r / k_l``, the drum at ``x1 = x2_star`` (PAM
    at ``x_p0``), at rest; ``u0`` and ``tau_star = r F_s + tau_w``; ``F_p = F_s`` and the
    support carries ``M a_r``.
    """

    x2_star: float  # m
    tau_star: float  # N m
    u0: float  # bar
    F_s: float  # N
    support_force: float  # N, M a_r


def rest_point(rig: RigParams, support: SupportParams, op: OperatingPoint) -> LandingRestPoint:
    """The rest point of ``op``'s gravity target (raises ValueError if k_l = 0)."""
    return LandingRestPoint(x2_star=static_sag(rig, support, op.a_r),
                            tau_star=rig.r * op.F_s + rig.drum_weight_torque, u0=op.u0,
                            F_s=op.F_s, support_force=rig.M * op.a_r)


def _force_row(op: OperatingPoint, n_in: int, lag: bool) -> tuple:
    """(row on the state, row on the inputs) of dF = F_p - F_s (paper 11)."""
    F_row = np.zeros(7 if lag else 6)
    F_row[:4] = [op.K_a, op.K_b, -op.K_a, -op.K_b]
    F_in = np.zeros(n_in)
    if lag:
        F_row[6] = op.K_c  # the acting pressure is a state
    else:
        F_in[1] = op.K_c  # the command acts at once
    return F_row, F_in


def continuous_model(rig: RigParams, support: SupportParams, op: OperatingPoint,
                     contact: bool = True, pressure_time_constant: float = 0.0) -> tuple:
    """(A, B, C, D) of the linearised full plant, continuous time.

    State ``z = [x1 - x2_star, x1_dot, x2 - x2_star, x2_dot, d, d_load]`` (m, m/s, m, m/s,
    N m, N): deviations from the rest point plus a constant drum-torque disturbance ``d``
    and a constant force ``d_load`` on the load; with a valve lag ``T_u =
    pressure_time_constant > 0`` a seventh state ``u_a - u0`` (bar), the acting pressure,
    ``u_a_dot = (u - u_a) / T_u``. Inputs ``[tau - tau_star, u - u0]`` and, for
    ``contact=False``, a third input ``F_g - M a_r`` (N, the support force as a known
    input). With ``dF = K_a (x1 - x2) + K_b (x1_dot - x2_dot) + K_c (u_a - u0)`` (paper
    11; ``u_a = u`` without a lag)::

        x1_ddot = (R / J_L) (dtau - r dF - (c_r / R) x1_dot + d)               (paper 8)
        x2_ddot = (dF - k_l dx2 - c_l x2_dot + d_load) / M        (paper 9, contact)
        x2_ddot = (dF + (F_g - M a_r) + d_load) / M               (contact=False)

    ``C``, ``D`` give the cost outputs :data:`COST_OUTPUTS` ``[dF, x1_dot, x2_dot,
    x1 - x2]`` (``D`` only in the force row, and only without a lag).
    """
    M, R, r, J_L, c_r = rig.M, rig.R, rig.r, rig.J_L, rig.c_r
    lag = pressure_time_constant > 0
    n = 7 if lag else 6
    n_in = 2 if contact else 3
    F_row, F_in = _force_row(op, n_in, lag)
    A = np.zeros((n, n))
    B = np.zeros((n, n_in))
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    g1 = R / J_L
    A[1] = -g1 * r * F_row
    A[1, 1] -= g1 * c_r / R
    A[1, 4] += g1
    B[1] = -g1 * r * F_in
    B[1, 0] += g1
    A[3] = F_row / M
    A[3, 5] += 1.0 / M
    B[3] = F_in / M
    if contact:
        A[3, 2] -= support.k_l / M
        A[3, 3] -= support.c_l / M
    else:
        B[3, 2] = 1.0 / M
    if lag:
        A[6, 6] = -1.0 / pressure_time_constant
        B[6, 1] = 1.0 / pressure_time_constant
    slack = np.zeros(n)
    slack[[0, 2]] = [1.0, -1.0]
    C = np.vstack([F_row, np.eye(n)[1], np.eye(n)[3], slack])
    D = np.zeros((4, n_in))
    D[0] = F_in
    return A, B, C, D


def discretise(A: np.ndarray, B: np.ndarray, period: float) -> tuple:
    """Zero-order-hold discretisation ``(Ad, Bd)`` (matrix exponential of the block)."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A * period
    block[:n, n:] = B * period
    E = scipy.linalg.expm(block)
    return E[:n, :n], E[:n, n:]


def measurement_model(rig: RigParams, op: OperatingPoint,
                      pressure_time_constant: float = 0.0) -> tuple:
    """(C_y, D_y) of the measurements ``[x1 - x2_star, R omega, x2 - x2_star, F_p - F_s]``
    in the state and the inputs ``[dtau, du]``."""
    del rig
    F_row, F_in = _force_row(op, 2, pressure_time_constant > 0)
    C = np.zeros((4, F_row.size))
    C[0, 0] = C[1, 1] = C[2, 2] = 1.0
    C[3] = F_row
    D = np.zeros((4, 2))
    D[3] = F_in
    return C, D


def observer_gain(rig: RigParams, support: SupportParams, op: OperatingPoint,
                  mpc: LandingOfMpcParams, contact: bool = True,
                  pressure_time_constant: float = 0.0) -> np.ndarray:
    """Current-estimator gain L (n x 4) of ``x_hat = x_pred + L (y - C x_pred - D v)``.

    For the ``contact`` model (load on the support) or the free one (load in the air).
    ``kalman``: steady-state Kalman filter for random-walk disturbances (rate stds
    ``drum_disturbance_rate_std``, ``load_disturbance_rate_std``) and white measurement
    noise (``position_noise_std`` on x1 and x2, ``R omega_noise_std`` on x1_dot,
    ``force_noise_std`` on F_p; no process noise on the valve-lag state). ``luenberger``:
    the n estimator roots at
    ``exp(-observer_pole h)`` times 1, 0.99, ..., 0.95 (placement needs distinct roots).
    """
    h = mpc.period
    A, B, _, _ = continuous_model(rig, support, op, contact, pressure_time_constant)
    Ad, _ = discretise(A, B, h)
    C, _ = measurement_model(rig, op, pressure_time_constant)
    n = A.shape[0]
    if mpc.observer == "kalman":
        Q = np.zeros((n, n))
        Q[4, 4] = (mpc.drum_disturbance_rate_std * h) ** 2
        Q[5, 5] = (mpc.load_disturbance_rate_std * h) ** 2
        Rn = np.diag([mpc.position_noise_std ** 2, (rig.R * mpc.omega_noise_std) ** 2,
                      mpc.position_noise_std ** 2, mpc.force_noise_std ** 2])
        P = scipy.linalg.solve_discrete_are(Ad.T, C.T, Q, Rn)  # prior covariance
        return P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)
    import warnings

    from scipy.signal import place_poles

    z = math.exp(-mpc.observer_pole * h)
    poles = z * (1.0 - 0.05 * np.arange(n) / (n - 1))
    # current estimator: e[k+1] = (A - L C A) e[k]; place on the pair (A^T, (C A)^T).
    # With 4 outputs the gain is not unique; scipy's robustness iteration (which only
    # picks among exact placements) warns that it did not converge: the roots are placed
    # all the same (to 1e-10, checked in the tests).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        K = place_poles(Ad.T, (C @ Ad).T, poles).gain_matrix
    return K.T


def prediction_matrices(Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, D: np.ndarray,
                        horizon: int) -> tuple:
    """(Psi, Theta) of the stacked cost outputs ``O = Psi z0 + Theta V``.

    ``V = [v_0, ..., v_{N-1}]`` (each ``[dtau, du]``), ``z_{j+1} = Ad z_j + Bd v_j``,
    ``o_j = C z_j + D v_j`` for ``j = 0..N-1``; ``O = [o_0; ...; o_{N-1}]``.
    """
    n, m = Bd.shape
    p = C.shape[0]
    N = horizon
    Psi = np.zeros((N * p, n))
    Theta = np.zeros((N * p, N * m))
    powers = [np.eye(n)]
    for _ in range(N):
        powers.append(Ad @ powers[-1])
    for j in range(N):
        Psi[j * p:(j + 1) * p] = C @ powers[j]
        Theta[j * p:(j + 1) * p, j * m:(j + 1) * m] = D
        for i in range(j):
            Theta[j * p:(j + 1) * p, i * m:(i + 1) * m] = C @ powers[j - 1 - i] @ Bd
    return Psi, Theta


# --------------------------------------------------------------------------------------


class LandingMpcController(MpcLeafSystem):
    """Landing OF-MPC: steady-state observer plus a box-constrained QP each period (float only).

    A discrete-time system (period ``h = mpc.period``, periodic discrete update at offset
    0); float only: the QP solve is not scalar-generic.

    **Model** (:func:`continuous_model`, nominal ``rig``, ``support``, ``operating_point``):
    the full plant linearised about the landing rest point (:func:`rest_point`: the load at
    the static sag, PAM at ``x_p0`` with ``K_a``, ``K_b``, ``K_c``, support ``k_l``,
    ``c_l``), zero-order hold, augmented with constant disturbances ``d`` (drum, N m) and
    ``d_load`` (load, N).

    **Observer** at ``t_k`` (:func:`observer_gain`), piecewise linear: over a period in
    which the load is on the support (``x2 < 0`` at its start, estimated, or at its end,
    measured) it predicts with the contact model, otherwise with the free model (support
    force 0, i.e. ``F_g - M a_r = -M a_r`` as the known third input), each with its own
    steady-state gain; so a mission can run it from the start of the descent. From the
    measurements ``y = [x1, R omega, x2, F_p]`` and the torque and pressure applied over
    ``[t_{k-1}, t_k)`` (the inputs' values at ``t_k`` before the update,
    ``v_a = [tau_applied - tau_star, u_applied - u0]``)::

        x_pred = A x_hat[k-1] + B v_a   (+ B_3 (-M a_r) in the air)
        x_hat[k] = x_pred + L (y[k] - C_y x_pred - D_y v_a)

    (A single free-model observer with the support force as a known input held from the
    previous estimate misses the ~1650 N s/m x 2.7 m/s impulse of the first contact period
    and doubled the Mars force error, 44 N against 12 N.)

    The first update initialises ``x_hat`` from the measurements (``x2_dot = x1_dot``, the
    PAM at rest; disturbances 0).

    **QP** over ``N = mpc.horizon`` moves ``V = [v_0..v_{N-1}]``, ``v = [tau - tau_star,
    u - u0]``, with the contact model (:func:`prediction_matrices`)::

        min  sum_{j=0..N-1} o_j' Q o_j + sum_j (v_j - v_{j-1})' S (v_j - v_{j-1})
        s.t. tau_min <= tau_j <= tau_max,  u_min <= u_j <= u_max,  v_{-1} = applied inputs

    with ``o = [F_p - F_s, x1_dot, x2_dot, x1 - x2]`` (:data:`COST_OUTPUTS`), ``Q =
    diag(force_weight, velocity_weight, velocity_weight, slack_weight)``, ``S =
    diag(torque_rate_weight, pressure_rate_weight)``. The rest point is the cost's only
    zero (``F_p = F_s``, at rest, PAM at ``x_p0``: the load at the sag, whatever the
    disturbance estimates). Hessian and bounds are constant: the program is built once,
    and each period only the linear cost term is updated.

    **Tuning** (defaults: Bryson's rule, :meth:`LandingOfMpcParams.weights`; ``N = 20``,
    ``h = 1 ms`` as the descent OF-MPC). Each term is normalised by the largest value
    acceptable for it: the force error by ``eps_F = 30 N``, the speeds by 2 m/s (about the
    touchdown speeds: they are that large right after touchdown whatever the law), the
    PAM slack by the 15 mm margin of the force fit's valid range, the input steps by the
    full actuator range per period. One-at-a-time sweep, landing runs from touchdown
    (peak ``|F_p - F_s|`` Moon / Mars; all meet the specs after ``T_d`` unless noted):
    defaults 13.1 / 12.1 N; speed scale 0.02 / 0.2 / 20 m/s: 338 / 20 / 28 N (the first
    two fail the speed spec: a strong speed weight makes the myopic horizon fight the
    support); slack scale 1.5 mm / 15 cm: 16.7 / 10.2 N and 13.6 / 13.5 N (15 cm fails the
    speed spec: the drum drifts); torque step 24 / 2400 N m: 34 / 46 N and 12.3 / 11.9 N
    (24 N m per period cannot stop the drum at the impact); pressure step 0.6 / 60 bar:
    no change; ``h = 0.5 / 2 ms``: 14.9 / 13.1 N and 29.8 / 27.4 N; ``N = 5 / 50``:
    22 / 27 N and 18.1 / 16.3 N (every ``N = 50`` solve exceeded 1 ms); Luenberger
    (500 1/s): 14.4 / 13.0 N; OSQP: identical. The speeds settle below ``eps_v`` in
    0.43 s (Moon) / 0.45 s (Mars) whatever the weights: the support (critically damped
    with the default k_l, c_l and M) sets that time, not the controller. The decision
    variables are scaled by the actuator ranges (without it OSQP failed 10-32 of 1000
    solves on this QP).

    **Gating** (``gated=True``, for a mission): an input ``enable``; below 0.5 the observer
    runs but no QP is solved, and the held command follows the applied inputs (bumpless
    at the switch).

    **Failures.** A solve that does not succeed (or returns a non-finite value) keeps the
    previous command and increments ``qp_failures``; a solve whose wall time exceeds ``h``
    increments ``qp_slow_solves``; the first move is projected onto the box (the largest
    projection is kept as ``qp_bound_violation_max``). Counters: :meth:`qp_statistics`.

    Args:
        rig, support: nominal rig and support.
        mpc: :class:`~sgo_drake.params.LandingOfMpcParams`.
        limits: the QP's bounds.
        operating_point: ``F_s``, ``u0``, ``K_a``, ``K_b``, ``K_c`` of the gravity target.
        initial_torque, initial_pressure: the command before the first update (N m, bar);
            default ``tau_star``, ``u0``.
        gated: declare the ``enable`` input.
        pressure_time_constant: the nominal valve lag ``T_u`` (s,
            ``pam.pressure_time_constant``); with ``T_u > 0`` the model carries the acting
            pressure as a seventh state (:func:`continuous_model`). A model without the lag
            on a rig with a 30 ms lag does not settle (measured: 239 N force error and
            0.2 m/s after ``T_d``); with it, it does.
        solver_options: optional Drake ``SolverOptions``.

    Input ports:
        x1 (m), omega (rad/s), x2 (m), cable_force (N): measurements.
        tau_applied (N m), pressure_applied (bar): applied to the rig.
        enable (-): ``gated`` only.

    Output ports (all from the discrete state, no direct feedthrough):
        tau (N m), pressure_command (bar): the held command.
        d_hat (N m), d_load_hat (N): the disturbance estimates.
        x2_dot_hat (m/s): the load-speed estimate.
        qp_failures (-), qp_slow_solves (-), qp_solve_time (s).

    State: group 0 ``[x_hat (n = 6, or 7 with a lag), tau, u, initialised]``; group 1
    :data:`STAT_NAMES`.
    """

    def __init__(self, rig: RigParams = RigParams(), support: SupportParams = SupportParams(),
                 mpc: LandingOfMpcParams = LandingOfMpcParams(),
                 limits: ActuatorLimits = ActuatorLimits(),
                 operating_point: OperatingPoint = None, initial_torque: float | None = None,
                 initial_pressure: float | None = None, gated: bool = False,
                 pressure_time_constant: float = 0.0,
                 solver_options: SolverOptions | None = None, closed_form: bool = True):
        super().__init__()
        self._arguments = dict(
            rig=rig, support=support, mpc=mpc, limits=limits, operating_point=operating_point,
            initial_torque=initial_torque, initial_pressure=initial_pressure, gated=gated,
            pressure_time_constant=pressure_time_constant, solver_options=solver_options,
            closed_form=closed_form)
        self.closed_form = bool(closed_form)
        name = "LandingMpcController"
        expect_instances(name, ("rig", rig, RigParams), ("support", support, SupportParams),
                         ("mpc", mpc, LandingOfMpcParams), ("limits", limits, ActuatorLimits))
        expect_instance(name, "operating_point", operating_point, OperatingPoint,
                        hint=OPERATING_POINT_HINT)
        self.rig, self.support, self.mpc, self.limits = rig, support, mpc, limits
        self.operating_point = op = operating_point
        self.rest = rest_point(rig, support, op)
        self.period = float(mpc.period)
        self.horizon = int(mpc.horizon)
        self.gated = bool(gated)
        tau0 = self.rest.tau_star if initial_torque is None else float(initial_torque)
        u0 = op.u0 if initial_pressure is None else float(initial_pressure)
        if not limits.tau_min <= tau0 <= limits.tau_max:
            raise ValueError(f"{name} initial_torque = {tau0!r} is invalid: allowed range is "
                             f"[{limits.tau_min:g}, {limits.tau_max:g}] N m")
        if not limits.u_min <= u0 <= limits.u_max:
            raise ValueError(f"{name} initial_pressure = {u0!r} is invalid: allowed range is "
                             f"[{limits.u_min:g}, {limits.u_max:g}] bar")
        self.initial_command = np.array([tau0, u0])
        if isinstance(pressure_time_constant, bool) or not isinstance(
                pressure_time_constant, (int, float)) or not math.isfinite(
                pressure_time_constant) or pressure_time_constant < 0:
            raise ValueError(f"{name} pressure_time_constant = {pressure_time_constant!r} is "
                             "invalid: allowed range is [0, inf) s")
        self.pressure_time_constant = T_u = float(pressure_time_constant)
        self.state_names = STATE_NAMES + ((LAG_STATE_NAME,) if T_u > 0 else ())
        self.n = n = len(self.state_names)

        # -- design -------------------------------------------------------------------
        h, N = self.period, self.horizon
        Ac, Bc, Cc, Dc = continuous_model(rig, support, op, True, T_u)
        self.A, self.B = discretise(Ac, Bc, h)
        self.C_cost, self.D_cost = Cc, Dc
        Af, Bf, _, _ = continuous_model(rig, support, op, False, T_u)
        self.A_free, self.B_free = discretise(Af, Bf, h)
        self.C_y, self.D_y = measurement_model(rig, op, T_u)
        self.L_contact = observer_gain(rig, support, op, mpc, True, T_u)
        self.L_free = observer_gain(rig, support, op, mpc, False, T_u)
        Psi, Theta = prediction_matrices(self.A, self.B, Cc, Dc, N)
        q, s = (np.array(w) for w in mpc.weights())
        Qbar = np.diag(np.tile(q, N))
        Sbar = np.diag(np.tile(s, N))
        m = 2
        Dm = np.eye(N * m) - np.eye(N * m, k=-m)  # (Dm V)_j = v_j - v_{j-1}; v_{-1} below
        E1 = np.zeros((N * m, m))
        E1[:m] = np.eye(m)
        hessian = 2.0 * (Theta.T @ Qbar @ Theta + Dm.T @ Sbar @ Dm)
        # gradient = G @ [z0 (n), v_prev (2)]
        G = 2.0 * np.hstack([Theta.T @ Qbar @ Psi, -Dm.T @ Sbar @ E1])
        # the solver's variables are W = V / input_scale (each input over its range, so
        # torque and pressure moves are of the same size), the cost normalised to trace N m
        self.input_scale = np.tile([limits.tau_max - limits.tau_min,
                                    limits.u_max - limits.u_min], N)
        T_s = np.diag(self.input_scale)
        hessian = T_s @ hessian @ T_s
        self.cost_scale = N * m / np.trace(hessian)
        self.hessian = hessian * self.cost_scale
        self.gradient_matrix = T_s @ G * self.cost_scale

        # -- the QP, built once -------------------------------------------------------
        self.prog = MathematicalProgram()
        self.W = self.decision_variables = self.prog.NewContinuousVariables(N * m, "w")
        self.quadratic_cost = self.prog.AddQuadraticCost(self.hessian, np.zeros(N * m),
                                                         self.W, is_convex=True)
        self.linear_cost = self.prog.AddLinearCost(np.zeros(N * m), 0.0, self.W)
        lo = np.tile([limits.tau_min - self.rest.tau_star, limits.u_min - op.u0], N)
        hi = np.tile([limits.tau_max - self.rest.tau_star, limits.u_max - op.u0], N)
        self.lower, self.upper = lo[:m], hi[:m]
        self.bounds = self.prog.AddBoundingBoxConstraint(lo / self.input_scale,
                                                         hi / self.input_scale, self.W)
        self.solver = QP_SOLVERS[mpc.solver]()
        if not self.solver.available():
            raise RuntimeError(f"{name}: solver {mpc.solver!r} is not available in this "
                               "Drake build")
        self.solver_options = _default_options(self.solver.solver_id(), solver_options)
        self._prepare_closed_form(lo / self.input_scale, hi / self.input_scale)

        # -- ports and state ----------------------------------------------------------
        self.x1_port = self.DeclareVectorInputPort("x1", 1)
        self.omega_port = self.DeclareVectorInputPort("omega", 1)
        self.x2_port = self.DeclareVectorInputPort("x2", 1)
        self.cable_force_port = self.DeclareVectorInputPort("cable_force", 1)
        self.tau_applied_port = self.DeclareVectorInputPort("tau_applied", 1)
        self.pressure_applied_port = self.DeclareVectorInputPort("pressure_applied", 1)
        if self.gated:
            self.enable_port = self.DeclareVectorInputPort("enable", 1)
        est = self._declare_mpc_state(np.concatenate([np.zeros(n), self.initial_command, [0.0]]),
                                      h, self._update)
        for port_name, index in (("tau", n), ("pressure_command", n + 1), ("d_hat", 4),
                                 ("d_load_hat", 5), ("x2_dot_hat", 3)):
            self.DeclareVectorOutputPort(
                port_name, 1, lambda context, output, i=index:
                output.SetAtIndex(0, self._estimate(context)[i]), est)
        self._declare_qp_ports()

    # -- state access -------------------------------------------------------------------

    def estimate(self, context) -> dict:
        """x_hat in absolute units (positions in the rig's frame) by :data:`STATE_NAMES`."""
        z = np.array(self._estimate(context)[:self.n])
        z[0] += self.rest.x2_star
        z[2] += self.rest.x2_star
        if self.n > 6:
            z[6] += self.rest.u0
        return dict(zip(self.state_names, (float(v) for v in z)))

    # -- the law ------------------------------------------------------------------------

    def measurement(self, x1, omega, x2, cable_force) -> np.ndarray:
        """y = [x1 - x2_star, R omega, x2 - x2_star, F_p - F_s]."""
        r = self.rest
        return np.array([x1 - r.x2_star, self.rig.R * omega, x2 - r.x2_star,
                         cable_force - r.F_s])

    def in_contact(self, z_prev, y) -> bool:
        """The contact model applies over the last period: the load below 0 (on the
        support) at its start (estimate) or at its end (measurement)."""
        return z_prev[2] + self.rest.x2_star < 0 or y[2] + self.rest.x2_star < 0

    def observe(self, z_prev, v_applied, y, first: bool) -> np.ndarray:
        """x_hat[k] (n,) from x_hat[k-1], the applied deviation inputs (2,) and y[k] (4,)."""
        v = np.asarray(v_applied, float)
        if first:  # no input has acted yet: start from the measurement (the valve settled)
            return np.array([y[0], y[1], y[2], y[1], 0.0, 0.0, v[1]][:self.n])
        z_prev = np.asarray(z_prev, float)
        if self.in_contact(z_prev, y):
            z_pred = self.A @ z_prev + self.B @ v
            L = self.L_contact
        else:  # in the air: F_g = 0, i.e. F_g - M a_r = -M a_r
            z_pred = self.A_free @ z_prev + self.B_free @ np.array(
                [v[0], v[1], -self.rest.support_force])
            L = self.L_free
        return z_pred + L @ (y - self.C_y @ z_pred - self.D_y @ v)

    def gradient(self, z0, v_prev) -> np.ndarray:
        """Linear cost coefficients of the (normalised) QP for this period."""
        return self.gradient_matrix @ np.concatenate([z0, v_prev])

    def unconstrained_first_move(self, z0, v_prev) -> np.ndarray:
        """The QP's first move [dtau, du] without bounds (closed form, for tests)."""
        w = -np.linalg.solve(self.hessian, self.gradient(z0, v_prev))
        return (w * self.input_scale)[:2]

    def solve(self, z0, v_prev):
        """Solve this period's QP. Returns (result, wall time [s]); updates the cost only."""
        return self.solve_qp(self.gradient(z0, v_prev))

    def _update(self, context, discrete_state):
        est = self._estimate(context)
        stats = np.array(self._stats(context), copy=True)
        n = self.n
        first = est[n + 2] < 0.5
        applied = np.array([self.tau_applied_port.Eval(context)[0] - self.rest.tau_star,
                            self.pressure_applied_port.Eval(context)[0] - self.rest.u0])
        y = self.measurement(self.x1_port.Eval(context)[0], self.omega_port.Eval(context)[0],
                             self.x2_port.Eval(context)[0],
                             self.cable_force_port.Eval(context)[0])
        z = self.observe(est[:n], applied, y, first)
        command = np.array(est[n:n + 2], copy=True)
        enabled = (not self.gated) or self.enable_port.Eval(context)[0] >= 0.5
        if enabled:
            w, wall = self._period_solution(self.gradient(z, applied))
            v = np.full(2, np.nan) if w is None else \
                np.asarray(w[:2], float) * self.input_scale[:2]
            if np.all(np.isfinite(v)):
                clipped = np.minimum(np.maximum(v, self.lower), self.upper)
                stats[5] = max(stats[5], float(np.max(np.abs(clipped - v))))
                command = clipped + np.array([self.rest.tau_star, self.rest.u0])
            else:  # never silently: hold the previous command and count
                stats[1] += 1
            stats[0] += 1
            stats[2] += wall > self.period
            stats[3] = wall
            stats[4] = max(stats[4], wall)
        else:  # bumpless: follow what is applied
            command = applied + np.array([self.rest.tau_star, self.rest.u0])
        discrete_state.get_mutable_vector(ESTIMATE_GROUP).SetFromVector(
            np.concatenate([z, command, [1.0]]))
        discrete_state.get_mutable_vector(STATS_GROUP).SetFromVector(stats)
