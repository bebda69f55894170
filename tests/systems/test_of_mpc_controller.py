"""OutputFeedbackMpcController: the paper's OF-MPC baseline (Section 4, [39])."""

import math

import numpy as np
import pytest
from helpers import feedthrough, fix_inputs, port_names
from pydrake.solvers import OsqpSolver, SolverOptions
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from scipy.optimize import lsq_linear

from sgo_drake.params import OfMpcParams
from sgo_drake.params import ActuatorLimits, RigParams
from sgo_drake.systems.descent_reference import DescentReference
from sgo_drake.systems.motor_drum import MotorDrum
from sgo_drake.systems.of_mpc_controller import (STAT_NAMES, OutputFeedbackMpcController,
                                                 augmented_model, discretise_reduced_model,
                                                 observer_gain, prediction_matrices)

RIG = RigParams()
RIG_W = RigParams(include_cable_weight=True, c_r=0.2)
MPC = OfMpcParams()
LIMITS = ActuatorLimits()
INPUTS = ["omega", "omega_ref", "omega_ref_dot", "tau_applied"]
OUTPUTS = ["tau", "omega_hat", "d_hat", "qp_failures", "qp_slow_solves", "qp_solve_time"]
J_BY_HAND = (2.259e-3 + 1.095e-2) * 4**2 + (0.5 + 0.5 + 45.0) * 0.08 * 0.08  # 0.505744
LOAD_TORQUE = 45.0 * 9.8 * 0.08  # M g r = 35.28 N m


def fixed(sys, omega, omega_ref, omega_ref_dot, tau_applied):
    context = sys.CreateDefaultContext()
    fix_inputs(sys, context, dict(omega=omega, omega_ref=omega_ref,
                                  omega_ref_dot=omega_ref_dot, tau_applied=tau_applied))
    return context


# -- the model -------------------------------------------------------------------------


def test_zero_order_hold_discretisation_by_hand():
    h = 1e-3
    a, b = discretise_reduced_model(RIG, h)
    assert a == pytest.approx(math.exp(-0.05 * h / J_BY_HAND), rel=1e-14)
    assert b == pytest.approx((1 - a) / 0.05, rel=1e-12)
    assert b == pytest.approx(h / J_BY_HAND, rel=1e-4)  # c_r h / J is small
    # exact solution of J omega_dot = -c_r omega + u over one period
    omega0, u = -3.0, 12.0
    exact = u / 0.05 + (omega0 - u / 0.05) * math.exp(-0.05 * h / J_BY_HAND)
    assert a * omega0 + b * u == pytest.approx(exact, rel=1e-12)
    assert discretise_reduced_model(RigParams(c_r=0.0), h) == (1.0, pytest.approx(h / (
        RigParams(c_r=0.0).J), rel=1e-14))
    A, B, C = augmented_model(RIG, h)
    assert np.array_equal(A, [[a, b], [0, 1]]) and np.array_equal(B, [[b], [0]])
    assert np.array_equal(C, [[1, 0]])


def test_prediction_matrices_match_the_recursion():
    a, b = discretise_reduced_model(RIG, 1e-3)
    N = 7
    Phi, Gamma, G_d = prediction_matrices(a, b, N)
    rng = np.random.default_rng(39)
    omega0, delta, U = rng.normal(), rng.normal(), rng.normal(size=N)
    omega, predicted = omega0, []
    for i in range(N):
        omega = a * omega + b * (U[i] + delta)
        predicted.append(omega)
    assert np.allclose(Phi * omega0 + Gamma @ U + G_d * delta, predicted, rtol=1e-13)


def test_luenberger_gain_puts_both_estimator_roots_at_the_chosen_pole():
    mpc = OfMpcParams(observer="luenberger", observer_pole=800.0)
    A, _, C = augmented_model(RIG, mpc.period)
    L = observer_gain(RIG, mpc)
    error_dynamics = (np.eye(2) - L @ C) @ A
    z = math.exp(-800.0 * 1e-3)
    # characteristic polynomial (z' - z)^2 (a double root: compare coefficients)
    assert np.poly(error_dynamics) == pytest.approx([1.0, -2 * z, z * z], abs=1e-12)


def test_kalman_gain_is_the_limit_of_the_riccati_recursion():
    """Iterate the Kalman filter's covariance recursion (no scipy DARE) to steady state."""
    A, _, C = augmented_model(RIG, MPC.period)
    Q = np.diag([0.0, (MPC.disturbance_rate_std * MPC.period) ** 2])
    R = MPC.omega_noise_std ** 2
    P = np.eye(2)
    for _ in range(20000):
        K = P @ C.T / (C @ P @ C.T + R)
        P = A @ (P - K @ C @ P) @ A.T + Q
    L_iterated = P @ C.T / (C @ P @ C.T + R)
    L = observer_gain(RIG, MPC)
    assert L == pytest.approx(L_iterated, rel=1e-8)
    assert np.all(np.abs(np.linalg.eigvals((np.eye(2) - L @ C) @ A)) < 1)
    assert MPC.disturbance_rate_std == pytest.approx(13 * math.pi)  # max |d_dot| of d2


def test_params_are_validated():
    with pytest.raises(ValueError, match="OfMpcParams.horizon"):
        OfMpcParams(horizon=0)
    with pytest.raises(ValueError, match="OfMpcParams.horizon"):
        OfMpcParams(horizon=2.5)
    with pytest.raises(ValueError, match="OfMpcParams.solver"):
        OfMpcParams(solver="gurobi")
    with pytest.raises(ValueError, match="OfMpcParams.period"):
        OfMpcParams(period=0.0)


# -- structure -------------------------------------------------------------------------


def test_ports_no_feedthrough_and_discrete_state():
    sys = OutputFeedbackMpcController(RIG, MPC, LIMITS)
    assert port_names(sys) == (INPUTS, OUTPUTS)
    for i in INPUTS:
        for o in OUTPUTS:
            assert not feedthrough(sys, i, o)  # every output is read from the state
    context = sys.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    assert context.num_discrete_state_groups() == 2
    assert context.get_discrete_state(0).size() == 3
    assert context.get_discrete_state(1).size() == len(STAT_NAMES)
    attr = sys.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attr.period_sec(), attr.offset_sec()) == (MPC.period, 0.0)
    assert sys.tau_port.Eval(context)[0] == pytest.approx(LOAD_TORQUE)  # default hold torque


def test_supports_float_only():
    sys = OutputFeedbackMpcController(RIG, MPC, LIMITS)
    with pytest.raises(RuntimeError, match="scalar conversion"):
        sys.ToAutoDiffXd()


def test_initial_torque_outside_the_limits_is_rejected():
    with pytest.raises(ValueError, match="initial_torque"):
        OutputFeedbackMpcController(RIG, MPC, ActuatorLimits(tau_max=30.0), initial_torque=35.0)


# -- the law ---------------------------------------------------------------------------


def bounded_least_squares_first_move(rig, mpc, limits, omega_hat, d_hat, tau_prev, omega_ref,
                                     omega_ref_dot):
    """The QP written as a bounded least-squares problem, built by simulating the model one
    unit move at a time (independent of prediction_matrices), solved by scipy's BVLS."""
    a, b = discretise_reduced_model(rig, mpc.period)
    h, N = mpc.period, mpc.horizon
    q, r = mpc.tracking_weight, mpc.torque_rate_weight
    tau_load = rig.M * rig.g * rig.r + rig.drum_weight_torque

    def speeds(U):
        omega, out = omega_hat, []
        for i in range(N):
            omega = a * omega + b * (U[i] + d_hat - tau_load)
            out.append(omega)
        return np.array(out)

    free = speeds(np.zeros(N))
    columns = np.column_stack([speeds(np.eye(N)[i]) - free for i in range(N)])
    ref = omega_ref + h * omega_ref_dot * np.arange(1, N + 1)
    step = rig.c_r * h * omega_ref_dot  # the torque step that holds the reference ramp
    diff = np.eye(N) - np.eye(N, k=-1)
    rate_target = np.full(N, step)
    rate_target[0] += tau_prev
    A_ls = np.vstack([math.sqrt(q) * columns, math.sqrt(r) * diff])
    b_ls = np.concatenate([math.sqrt(q) * (ref - free), math.sqrt(r) * rate_target])
    sol = lsq_linear(A_ls, b_ls, bounds=(limits.tau_min, limits.tau_max), method="bvls",
                     tol=1e-14)
    return sol.x[0]


CASES = {  # (omega, omega_ref, omega_ref_dot, tau_applied), state [omega_hat, d_hat, tau]
    "tracking": ((-5.001, -5.0, -20.4, 24.0), [-5.0008, 0.3, 24.5]),
    "mars": ((-7.37, -7.4, -46.6, 11.0), [-7.36, -1.2, 11.5]),
    "bound_high": ((-6.0, -5.0, -20.4, 25.0), [-6.0, 0.0, 25.0]),
    "bound_low": ((-4.0, -5.0, -20.4, 25.0), [-4.0, 0.0, 25.0]),
}


@pytest.mark.parametrize("rig", [RIG, RIG_W], ids=["rig", "rig_with_weight"])
@pytest.mark.parametrize("mpc", [MPC, OfMpcParams(solver="osqp", horizon=12,
                                                  torque_rate_weight=1e-5)],
                         ids=["clarabel", "osqp"])
@pytest.mark.parametrize("case", list(CASES))
def test_update_is_the_observer_then_the_qp_first_move(rig, mpc, case):
    (omega, omega_ref, omega_ref_dot, tau_a), state = CASES[case]
    limits = ActuatorLimits(tau_min=5.0, tau_max=45.0)
    sys = OutputFeedbackMpcController(rig, mpc, limits)
    context = fixed(sys, omega, omega_ref, omega_ref_dot, tau_a)
    sys.set_initial_state(context, state[0], state[1], state[2])
    context.get_mutable_discrete_state(1).SetAtIndex(0, 10)  # not the first update
    nxt = sys.EvalUniquePeriodicDiscreteUpdate(context)
    A, B, C = augmented_model(rig, mpc.period)
    tau_load = rig.M * rig.g * rig.r + rig.drum_weight_torque
    x_pred = A @ state[:2] + B[:, 0] * (tau_a - tau_load)
    x_hat = x_pred + sys.L[:, 0] * (omega - x_pred[0])
    estimate = nxt.get_vector(0).get_value()
    assert estimate[:2] == pytest.approx(x_hat, rel=1e-12, abs=1e-12)
    expected = bounded_least_squares_first_move(rig, mpc, limits, x_hat[0], x_hat[1],
                                                state[2], omega_ref, omega_ref_dot)
    assert estimate[2] == pytest.approx(expected, abs=1e-6)
    stats = nxt.get_vector(1).get_value()
    assert stats[0] == 11 and stats[1] == 0  # one more solve, no failure
    assert stats[5] < 1e-6  # the solver's own bound violation, before the projection
    bound = {"bound_high": limits.tau_max, "bound_low": limits.tau_min}.get(case)
    if bound is not None:
        assert expected == pytest.approx(bound, abs=1e-9)
    assert limits.tau_min <= estimate[2] <= limits.tau_max


def test_first_update_starts_the_estimate_from_the_measurement():
    sys = OutputFeedbackMpcController(RIG, MPC, LIMITS, initial_omega=0.0)
    context = fixed(sys, -0.5, -0.5, -20.4, 30.0)
    estimate = sys.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()
    assert estimate[:2] == pytest.approx([-0.5, 0.0], abs=1e-15)


def test_unconstrained_gain_reproduces_the_qp_when_no_bound_is_active():
    sys = OutputFeedbackMpcController(RIG, MPC, LIMITS)
    law = sys.unconstrained_gain()
    assert law.K_state.shape == (1, 3) and law.K_ref.shape == (1, 2)
    assert law.L.shape == (2, 1) and law.A.shape == (2, 2) and law.period == MPC.period
    assert law.load_torque == pytest.approx(LOAD_TORQUE)
    rng = np.random.default_rng(7)
    for _ in range(5):
        omega_ref, omega_ref_dot = rng.uniform(-15, 0), rng.uniform(-50, -10)
        omega_hat = omega_ref + rng.normal(0, 0.01)
        d_hat, tau_prev = rng.uniform(-2, 2), rng.uniform(15, 30)
        result, _ = sys.solve(omega_hat, d_hat, tau_prev, omega_ref, omega_ref_dot)
        assert result.is_success()
        tau_qp = result.GetSolution(sys.U)[0]
        tau_law = (law.K_state @ [omega_hat, d_hat, tau_prev] + law.K_ref @ [
            omega_ref, omega_ref_dot] + law.offset)[0]
        assert LIMITS.tau_min < tau_qp < LIMITS.tau_max
        assert tau_law == pytest.approx(tau_qp, abs=1e-6)
    # the disturbance estimate is (mostly) cancelled and the loop is stable
    a, b = discretise_reduced_model(RIG, MPC.period)
    k_w, k_d, k_p = law.K_state[0]
    assert -1.0 < k_d < -0.5
    closed = np.array([[a + b * k_w, b * k_p], [k_w, k_p]])  # state [omega, tau_prev]
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 0.5


def test_qp_is_built_once_and_only_its_linear_cost_changes():
    sys = OutputFeedbackMpcController(RIG, MPC, LIMITS)
    prog, quad, lin, box = sys.prog, sys.quadratic_cost, sys.linear_cost, sys.bounds
    Q0 = quad.evaluator().Q().copy()
    context = fixed(sys, -0.01, 0.0, -20.4, 25.0)
    simulator = Simulator(sys, context)
    a_seen = []
    for k in range(1, 6):
        tau_prev = context.get_discrete_state(0).get_value()[2]
        simulator.AdvanceTo(k * MPC.period * 0.999)  # one update, at (k - 1) ms
        est = context.get_discrete_state(0).get_value()
        a_now = lin.evaluator().a().copy()
        # the coefficients are this period's: the new estimate, the last command, the inputs
        assert a_now == pytest.approx(sys.gradient(est[0], est[1], tau_prev, 0.0, -20.4),
                                      rel=1e-12)
        a_seen.append(a_now)
        fix_inputs(sys, context, dict(omega=-0.01 * (k + 1)))
    assert sys.prog is prog and sys.linear_cost is lin and sys.quadratic_cost is quad
    assert prog.num_vars() == MPC.horizon
    assert len(prog.GetAllCosts()) == 2 and len(prog.GetAllConstraints()) == 1
    assert len(prog.linear_costs()) == 1 and len(prog.quadratic_costs()) == 1
    assert len(prog.bounding_box_constraints()) == 1
    # the program holds the very binding the system updates
    assert np.array_equal(prog.linear_costs()[0].evaluator().a(), lin.evaluator().a())
    assert np.array_equal(quad.evaluator().Q(), Q0)
    assert np.array_equal(box.evaluator().lower_bound(), np.full(MPC.horizon, 0.0))
    assert np.array_equal(box.evaluator().upper_bound(), np.full(MPC.horizon, 240.0))
    assert not np.allclose(a_seen[0], a_seen[-1])  # ... while its data changed each period
    stats = sys.qp_statistics(context)
    assert stats["qp_solves"] == 5 and stats["qp_failures"] == 0


def test_failed_solves_hold_the_previous_torque_and_are_counted():
    options = SolverOptions()
    options.SetOption(OsqpSolver.id(), "max_iter", 1)  # OSQP stops: kIterationLimit
    sys = OutputFeedbackMpcController(RIG, OfMpcParams(solver="osqp"), LIMITS,
                                      initial_torque=27.0, solver_options=options,
                                      closed_form=False)  # the solver runs every period
    context = fixed(sys, -0.3, -0.2, -20.4, 27.0)
    simulator = Simulator(sys, context)
    simulator.AdvanceTo(3.5 * MPC.period)  # updates at 0, 1, 2, 3 ms
    stats = sys.qp_statistics(context)
    assert stats["qp_solves"] == 4 and stats["qp_failures"] == 4
    assert sys.tau_port.Eval(context)[0] == 27.0  # held
    assert sys.GetOutputPort("qp_failures").Eval(context)[0] == 4
    assert sys.GetOutputPort("qp_solve_time").Eval(context)[0] > 0


def test_solves_slower_than_the_period_are_counted():
    sys = OutputFeedbackMpcController(RIG, OfMpcParams(period=1e-7), LIMITS)
    context = fixed(sys, -0.001, 0.0, -20.4, 25.0)
    Simulator(sys, context).AdvanceTo(3.5e-7)
    stats = sys.qp_statistics(context)
    assert stats["qp_solves"] == 4
    assert stats["qp_slow_solves"] == 4  # no QP solves in 100 ns
    assert stats["qp_solve_time_max"] >= stats["qp_solve_time"] > 1e-7
    assert sys.GetOutputPort("qp_slow_solves").Eval(context)[0] == 4


# -- closed loop on the reduced plant (eq. 7) ------------------------------------------


def test_closed_loop_is_offset_free_under_a_constant_disturbance():
    """MotorDrum(reduced) with a 1.5 N m drum-torque step: d_hat converges to it and the
    speed tracks the descent ramp (the augmented disturbance state, integral action)."""
    d0 = 1.5
    a_r = RIG.g / 6
    builder = DiagramBuilder()
    drum = builder.AddSystem(MotorDrum(RIG, "reduced"))
    ref = builder.AddSystem(DescentReference(RIG, a_r))
    tau0 = RIG.J * (-a_r / RIG.R) + LOAD_TORQUE
    mpc = builder.AddSystem(OutputFeedbackMpcController(RIG, MPC, LIMITS, initial_torque=tau0))
    builder.Connect(builder.AddSystem(ConstantVectorSource([d0])).get_output_port(),
                    drum.GetInputPort("drum_disturbance"))
    builder.Connect(builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(),
                    drum.GetInputPort("load_disturbance"))
    builder.Connect(drum.GetOutputPort("omega"), mpc.GetInputPort("omega"))
    builder.Connect(ref.GetOutputPort("omega_ref"), mpc.GetInputPort("omega_ref"))
    builder.Connect(ref.GetOutputPort("omega_ref_dot"), mpc.GetInputPort("omega_ref_dot"))
    builder.Connect(mpc.GetOutputPort("tau"), drum.GetInputPort("tau"))
    builder.Connect(mpc.GetOutputPort("tau"), mpc.GetInputPort("tau_applied"))
    d_log = LogVectorOutput(mpc.GetOutputPort("d_hat"), builder, MPC.period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    drum.GetMyMutableContextFromRoot(simulator.get_mutable_context()).SetContinuousState(
        [1.0, 0.0])
    simulator.AdvanceTo(0.1)
    context = simulator.get_context()
    d_hat = d_log.FindLog(context).data()[0]
    assert d_hat[-1] == pytest.approx(d0, abs=1e-6)
    assert np.max(np.abs(d_hat)) < 1.5 * d0  # no wild estimate
    omega = drum.GetMyContextFromRoot(context).get_continuous_state_vector()[1]
    assert omega == pytest.approx(-a_r * 0.1 / RIG.R, abs=1e-6)
    assert mpc.qp_statistics(mpc.GetMyContextFromRoot(context))["qp_failures"] == 0


@pytest.mark.parametrize("omega", [-0.01, -3.0], ids=["bounds-inactive", "a-bound-active"])
def test_the_closed_form_period_solution_is_the_solvers_qp_solution(omega):
    """With no bound active the unconstrained minimiser is the QP's solution (taken in
    closed form); with a bound active over the horizon the solver runs: the same commands."""
    taus = {}
    for closed_form in (True, False):
        sys = OutputFeedbackMpcController(RIG, MPC, LIMITS, closed_form=closed_form)
        context = fixed(sys, omega, 0.0, -20.4, 25.0)
        simulator = Simulator(sys, context)
        taus[closed_form] = []
        for k in range(1, 6):
            simulator.AdvanceTo(k * MPC.period * 0.999)
            taus[closed_form].append(sys.tau_port.Eval(context)[0])
        assert sys.qp_statistics(context)["qp_solves"] == 5
    assert taus[True] == pytest.approx(taus[False], abs=1e-6)
    first = sys.closed_form_solution(sys.gradient(omega, 0.0, 25.0, 0.0, -20.4))
    assert (first is None) == (omega == -3.0)  # the second case needs the solver
