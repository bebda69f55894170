"""LandingMpcController: the OF-MPC baseline after touchdown (linearised full plant)."""

import math

import numpy as np
import pytest
from helpers import feedthrough, fix_inputs, port_names
from pydrake.solvers import OsqpSolver, SolverOptions
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import FirstOrderTaylorApproximation
from scipy.optimize import lsq_linear
from scipy.signal import cont2discrete

from sgo_drake.diagrams.plant import PlantState, build_plant_diagram, set_plant_state
from sgo_drake.params import LandingOfMpcParams
from sgo_drake.params import ActuatorLimits, SgoParams, SupportParams, operating_point
from sgo_drake.systems.landing_mpc_controller import (STAT_NAMES, LandingMpcController,
                                                      continuous_model, discretise,
                                                      measurement_model, observer_gain,
                                                      prediction_matrices, rest_point)

PARAMS = SgoParams()
RIG, SUPPORT, LIMITS = PARAMS.rig, PARAMS.support, PARAMS.limits
A_R = {"moon": 9.8 / 6, "mars": 0.38 * 9.8}
OP = {t: operating_point(PARAMS, a) for t, a in A_R.items()}
MPC = LandingOfMpcParams()
INPUTS = ["x1", "omega", "x2", "cable_force", "tau_applied", "pressure_applied"]
OUTPUTS = ["tau", "pressure_command", "d_hat", "d_load_hat", "x2_dot_hat", "qp_failures",
           "qp_slow_solves", "qp_solve_time"]


def mpc_system(target="moon", mpc=MPC, limits=LIMITS, **kw):
    return LandingMpcController(RIG, SUPPORT, mpc, limits, OP[target], **kw)


# -- the model -------------------------------------------------------------------------


@pytest.mark.parametrize("target", ["moon", "mars"])
def test_contact_model_is_the_plants_jacobian_at_the_rest_point(target):
    """Drake's FirstOrderTaylorApproximation of the full plant diagram (Python systems, by
    AutoDiffXd) at the landing rest point equals the hand-linearised model."""
    op = OP[target]
    rest = rest_point(RIG, SUPPORT, op)
    assert rest.x2_star == pytest.approx(-45 * A_R[target] / 15000.0, rel=1e-12)
    diagram, handles = build_plant_diagram(PARAMS, "full")
    context = diagram.CreateDefaultContext()
    set_plant_state(handles, context, PlantState(x1=rest.x2_star, omega=0.0, x2=rest.x2_star,
                                                 x2_dot=0.0, u=op.u0, tau=rest.tau_star))
    for name, value in (("tau", rest.tau_star), ("pressure_command", op.u0),
                        ("drum_disturbance", 0.0), ("load_disturbance", 0.0)):
        diagram.GetInputPort(name).FixValue(context, [value])
    xdot = diagram.EvalTimeDerivatives(context).CopyToVector()
    assert xdot == pytest.approx(np.zeros(4), abs=1e-9)  # the rest point is an equilibrium
    # one input port at a time: tau, pressure_command, drum_disturbance, load_disturbance
    lins = [FirstOrderTaylorApproximation(diagram, context, input_port_index=
                                          diagram.GetInputPort(name).get_index())
            for name in ("tau", "pressure_command", "drum_disturbance", "load_disturbance")]
    T = np.diag([1.0, RIG.R, 1.0, 1.0])  # [x1, omega, x2, x2_dot] -> [x1, x1_dot, x2, x2_dot]
    A_plant = T @ lins[0].A() @ np.linalg.inv(T)
    B_plant = T @ np.hstack([lin.B() for lin in lins])
    A, B, C, D = continuous_model(RIG, SUPPORT, op, contact=True)
    assert A[:4, :4] == pytest.approx(A_plant, rel=1e-9, abs=1e-9)
    assert B[:4] == pytest.approx(B_plant[:, :2], rel=1e-9, abs=1e-12)
    assert A[:4, 4:] == pytest.approx(B_plant[:, 2:], rel=1e-9, abs=1e-12)
    assert np.all(A[4:] == 0) and np.all(B[4:] == 0)  # constant disturbances
    # the force row of the cost output is the PAM's own derivative (K_a, K_b, K_c)
    assert C[0, :4] == pytest.approx([op.K_a, op.K_b, -op.K_a, -op.K_b])
    assert D[0] == pytest.approx([0.0, op.K_c]) and np.all(D[1:] == 0)
    # free model: no support stiffness, the support force enters as an input
    Af, Bf, _, _ = continuous_model(RIG, SUPPORT, op, contact=False)
    assert Af[3, 2] == pytest.approx(A[3, 2] + SUPPORT.k_l / RIG.M)
    assert Af[3, 3] == pytest.approx(A[3, 3] + SUPPORT.c_l / RIG.M)
    assert Bf[3, 2] == pytest.approx(1.0 / RIG.M) and Bf[:, :2] == pytest.approx(B)


def test_valve_lag_model_is_the_plants_jacobian_with_the_lag():
    """pam.pressure_time_constant = 30 ms: the acting pressure is a plant state; the model's
    seventh state matches it and the force no longer feeds the command through."""
    import dataclasses

    T_u = 0.03
    params = SgoParams(pam=dataclasses.replace(PARAMS.pam, pressure_time_constant=T_u))
    op = OP["moon"]
    rest = rest_point(RIG, SUPPORT, op)
    diagram, handles = build_plant_diagram(params, "full")
    context = diagram.CreateDefaultContext()
    set_plant_state(handles, context, PlantState(x1=rest.x2_star, omega=0.0, x2=rest.x2_star,
                                                 x2_dot=0.0, u=op.u0, tau=rest.tau_star))
    for name, value in (("tau", rest.tau_star), ("pressure_command", op.u0),
                        ("drum_disturbance", 0.0), ("load_disturbance", 0.0)):
        diagram.GetInputPort(name).FixValue(context, [value])
    assert diagram.EvalTimeDerivatives(context).CopyToVector() == pytest.approx(
        np.zeros(5), abs=1e-9)
    lins = [FirstOrderTaylorApproximation(diagram, context, input_port_index=
                                          diagram.GetInputPort(name).get_index())
            for name in ("tau", "pressure_command")]
    # plant state [x1, omega, u, x2, x2_dot] -> model order [x1, x1_dot, x2, x2_dot, u]
    order = [0, 1, 3, 4, 2]
    T = np.diag([1.0, RIG.R, 1.0, 1.0, 1.0])
    A_plant = T @ lins[0].A()[np.ix_(order, order)] @ np.linalg.inv(T)
    B_plant = T @ np.hstack([lin.B() for lin in lins])[order]
    A, B, C, D = continuous_model(RIG, SUPPORT, op, True, T_u)
    keep = [0, 1, 2, 3, 6]
    assert A.shape == (7, 7) and A[np.ix_(keep, keep)] == pytest.approx(A_plant, rel=1e-9,
                                                                       abs=1e-9)
    assert B[keep] == pytest.approx(B_plant, rel=1e-9, abs=1e-12)
    assert np.all(D == 0) and C[0, 6] == pytest.approx(op.K_c)
    sys = mpc_system(pressure_time_constant=T_u)
    assert sys.n == 7 and sys.state_names[-1] == "u"
    assert sys.CreateDefaultContext().get_discrete_state(0).size() == 10
    with pytest.raises(ValueError, match="pressure_time_constant"):
        mpc_system(pressure_time_constant=-1.0)


def test_discretisation_and_prediction_matrices():
    op = OP["mars"]
    A, B, C, D = continuous_model(RIG, SUPPORT, op)
    h = 1e-3
    Ad, Bd = discretise(A, B, h)
    ref = cont2discrete((A, B, np.eye(6), np.zeros((6, 2))), h, method="zoh")
    assert Ad == pytest.approx(ref[0], rel=1e-10, abs=1e-12)
    assert Bd == pytest.approx(ref[1], rel=1e-10, abs=1e-14)
    N = 6
    Psi, Theta = prediction_matrices(Ad, Bd, C, D, N)
    rng = np.random.default_rng(39)
    z0, V = rng.normal(size=6), rng.normal(size=2 * N)
    z, outs = z0.copy(), []
    for j in range(N):
        v = V[2 * j:2 * j + 2]
        outs.append(C @ z + D @ v)
        z = Ad @ z + Bd @ v
    assert Psi @ z0 + Theta @ V == pytest.approx(np.concatenate(outs), rel=1e-10, abs=1e-10)


@pytest.mark.parametrize("contact", [True, False], ids=["contact", "air"])
def test_observer_gains_stabilise_the_estimation_error(contact):
    op = OP["moon"]
    A, B, _, _ = continuous_model(RIG, SUPPORT, op, contact=contact)
    Ad, _ = discretise(A, B, MPC.period)
    C, _ = measurement_model(RIG, op)
    L = observer_gain(RIG, SUPPORT, op, MPC, contact=contact)
    error = Ad - L @ C @ Ad  # current estimator
    assert np.max(np.abs(np.linalg.eigvals(error))) < 1.0
    # Kalman gain: the limit of the covariance recursion
    Q = np.diag([0, 0, 0, 0, (MPC.drum_disturbance_rate_std * MPC.period) ** 2,
                 (MPC.load_disturbance_rate_std * MPC.period) ** 2])
    Rn = np.diag([MPC.position_noise_std ** 2, (RIG.R * MPC.omega_noise_std) ** 2,
                  MPC.position_noise_std ** 2, MPC.force_noise_std ** 2])
    P = np.eye(6)
    for _ in range(20000):  # the slow disturbance modes converge slowly
        K = P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)
        P = Ad @ (P - K @ C @ P) @ Ad.T + Q
    assert L == pytest.approx(P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn), rel=1e-6, abs=1e-9)
    luen = LandingOfMpcParams(observer="luenberger", observer_pole=400.0)
    L2 = observer_gain(RIG, SUPPORT, op, luen, contact=contact)
    placed = np.sort(np.linalg.eigvals(Ad - L2 @ C @ Ad).real)
    z = math.exp(-400.0 * luen.period)
    assert placed == pytest.approx(np.sort(z * (1 - 0.05 * np.arange(6) / 5)), abs=1e-9)


def test_params_are_validated_and_weights_follow_brysons_rule():
    with pytest.raises(ValueError, match="LandingOfMpcParams.horizon"):
        LandingOfMpcParams(horizon=2.5)
    with pytest.raises(ValueError, match="LandingOfMpcParams.solver"):
        LandingOfMpcParams(solver="gurobi")
    with pytest.raises(ValueError, match="LandingOfMpcParams.slack_scale"):
        LandingOfMpcParams(slack_scale=0.0)
    Q, S = MPC.weights()
    assert Q == pytest.approx((1.0, (30 / 2.0) ** 2, (30 / 2.0) ** 2, (30 / 0.015) ** 2))
    assert S == pytest.approx(((30 / 240.0) ** 2, (30 / 6.0) ** 2))
    assert PARAMS.pam.x_p0 - PARAMS.pam.valid_length_min == pytest.approx(MPC.slack_scale)


# -- structure -------------------------------------------------------------------------


def test_ports_no_feedthrough_state_and_float_only():
    sys = mpc_system()
    assert port_names(sys) == (INPUTS, OUTPUTS)
    for i in INPUTS:
        for o in OUTPUTS:
            assert not feedthrough(sys, i, o)
    context = sys.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    assert context.get_discrete_state(0).size() == 9
    assert context.get_discrete_state(1).size() == len(STAT_NAMES)
    attr = sys.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attr.period_sec(), attr.offset_sec()) == (MPC.period, 0.0)
    rest = rest_point(RIG, SUPPORT, OP["moon"])
    assert sys.GetOutputPort("tau").Eval(context)[0] == pytest.approx(rest.tau_star)
    assert sys.GetOutputPort("pressure_command").Eval(context)[0] == pytest.approx(
        OP["moon"].u0)
    with pytest.raises(RuntimeError, match="scalar conversion"):
        sys.ToAutoDiffXd()
    gated = mpc_system(gated=True)
    assert port_names(gated)[0] == INPUTS + ["enable"]
    assert sys.prog.num_vars() == 2 * MPC.horizon
    assert len(sys.prog.linear_costs()) == 1 and len(sys.prog.quadratic_costs()) == 1
    assert len(sys.prog.bounding_box_constraints()) == 1


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="operating_point"):
        LandingMpcController(RIG, SUPPORT, MPC, LIMITS, None)
    with pytest.raises(ValueError, match="initial_pressure"):
        mpc_system(initial_pressure=7.0)
    with pytest.raises(ValueError, match="initial_torque"):
        mpc_system(initial_torque=-1.0)
    with pytest.raises(ValueError, match="k_l"):
        LandingMpcController(RIG, SupportParams(k_l=0.0), MPC, LIMITS, OP["moon"])


# -- the law ---------------------------------------------------------------------------


def _fixed(sys, x1, omega, x2, f_p, tau_a, u_a, enable=None):
    context = sys.CreateDefaultContext()
    values = dict(x1=x1, omega=omega, x2=x2, cable_force=f_p, tau_applied=tau_a,
                  pressure_applied=u_a)
    if enable is not None:
        values["enable"] = enable
    fix_inputs(sys, context, values)
    return context


def bounded_least_squares_first_move(sys, z0, v_prev):
    """The QP as a bounded least-squares problem built by simulating the contact model one
    unit move at a time (independent of prediction_matrices), solved by scipy's BVLS."""
    N = sys.horizon
    Q, S = (np.array(w) for w in sys.mpc.weights())
    A, B, C, D = sys.A, sys.B, sys.C_cost, sys.D_cost

    def outputs(V):
        z, out = np.array(z0, float), []
        for j in range(N):
            v = V[2 * j:2 * j + 2]
            out.append(np.sqrt(Q) * (C @ z + D @ v))
            z = A @ z + B @ v
        return np.concatenate(out)

    free = outputs(np.zeros(2 * N))
    cols = np.column_stack([outputs(np.eye(2 * N)[i]) - free for i in range(2 * N)])
    diff = np.eye(2 * N) - np.eye(2 * N, k=-2)
    target = np.zeros(2 * N)
    target[:2] = v_prev
    w = np.tile(np.sqrt(S), N)
    A_ls = np.vstack([cols, w[:, None] * diff])
    b_ls = np.concatenate([-free, w * target])
    lim, rest = sys.limits, sys.rest
    lo = np.tile([lim.tau_min - rest.tau_star, lim.u_min - rest.u0], N)
    hi = np.tile([lim.tau_max - rest.tau_star, lim.u_max - rest.u0], N)
    scale = sys.input_scale  # solve in the same well-scaled variables
    sol = lsq_linear(A_ls * scale, b_ls, bounds=(lo / scale, hi / scale), method="bvls",
                     tol=1e-15)
    return (sol.x * scale)[:2]


CASES = {  # measurements (x1, omega, x2, F_p, tau_a, u_a) and the prior estimate z (6)
    "impact": ((-0.010, -20.0, -0.012, 380.0, 150.0, 3.6),
               [-0.0045, -1.62, -0.0063, -1.58, 0.3, 5.0]),
    "settling": ((-0.0052, -0.01, -0.0050, 366.0, 29.4, 3.57),
                 [-0.0003, -0.0008, -0.0001, -0.0002, -0.1, -2.0]),
    "pressure_bound": ((-0.030, -25.0, -0.010, 200.0, 100.0, 6.0),
                       [-0.0245, -2.0, -0.0051, -0.5, 0.0, 0.0]),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("solver", ["clarabel", "osqp"])
def test_update_is_the_observer_then_the_qp_first_move(case, solver):
    (x1, omega, x2, f_p, tau_a, u_a), z_prev = CASES[case]
    sys = mpc_system(mpc=LandingOfMpcParams(solver=solver, horizon=8))
    context = _fixed(sys, x1, omega, x2, f_p, tau_a, u_a)
    est = np.concatenate([z_prev, [tau_a, u_a, 1.0]])  # initialised
    context.get_mutable_discrete_state(0).SetFromVector(est)
    nxt = sys.EvalUniquePeriodicDiscreteUpdate(context)
    new = nxt.get_vector(0).get_value()
    rest = sys.rest
    y = np.array([x1 - rest.x2_star, RIG.R * omega, x2 - rest.x2_star, f_p - rest.F_s])
    v_a = np.array([tau_a - rest.tau_star, u_a - rest.u0])
    z_pred = sys.A @ np.array(z_prev) + sys.B @ v_a  # x2 < 0: the contact model
    z_hat = z_pred + sys.L_contact @ (y - sys.C_y @ z_pred - sys.D_y @ v_a)
    assert new[:6] == pytest.approx(z_hat, rel=1e-10, abs=1e-10)
    expected = bounded_least_squares_first_move(sys, z_hat, v_a)
    command = new[6:8] - np.array([rest.tau_star, rest.u0])
    assert command[0] == pytest.approx(expected[0], abs=5e-5)  # N m
    assert command[1] == pytest.approx(expected[1], abs=1e-7)  # bar
    assert LIMITS.tau_min <= new[6] <= LIMITS.tau_max
    assert LIMITS.u_min <= new[7] <= LIMITS.u_max
    stats = nxt.get_vector(1).get_value()
    assert stats[0] == 1 and stats[1] == 0
    if case == "pressure_bound":
        assert new[7] == pytest.approx(LIMITS.u_max, abs=1e-6)


def test_in_the_air_the_observer_uses_the_free_model():
    sys = mpc_system()
    z_prev = np.array([0.3, -1.0, 0.3, -1.0, 0.0, 0.0])  # x1 = x2 = 0.3 + x2_star > 0
    context = _fixed(sys, 0.3, -12.5, 0.3, 367.5, 22.0, 3.57)
    context.get_mutable_discrete_state(0).SetFromVector(np.concatenate([z_prev,
                                                                        [22.0, 3.57, 1.0]]))
    new = sys.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()
    rest = sys.rest
    v_a = np.array([22.0 - rest.tau_star, 3.57 - rest.u0])
    z_pred = sys.A_free @ z_prev + sys.B_free @ np.array([*v_a, -rest.support_force])
    y = sys.measurement(0.3, -12.5, 0.3, 367.5)
    assert new[:6] == pytest.approx(z_pred + sys.L_free @ (y - sys.C_y @ z_pred
                                                           - sys.D_y @ v_a), rel=1e-10)


def test_first_update_starts_from_the_measurement_and_rest_needs_no_move():
    sys = mpc_system("mars")
    rest = sys.rest
    context = _fixed(sys, rest.x2_star, 0.0, rest.x2_star, rest.F_s, rest.tau_star, rest.u0)
    new = sys.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()
    assert new[:6] == pytest.approx(np.zeros(6), abs=1e-15)
    assert new[8] == 1.0
    assert new[6:8] == pytest.approx([rest.tau_star, rest.u0], abs=1e-6)
    # at touchdown: x1 = x2 = 0 moving down together; the estimate takes x2_dot = x1_dot
    context = _fixed(sys, 0.0, -2.729 / RIG.R, 0.0, rest.F_s, rest.tau_star, rest.u0)
    new = sys.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()
    assert new[:6] == pytest.approx([-rest.x2_star, -2.729, -rest.x2_star, -2.729, 0, 0])
    z0 = np.array([0.001, 0.01, 0.001, 0.01, 0.0, 0.0])
    assert sys.unconstrained_first_move(z0, np.zeros(2)) == pytest.approx(
        bounded_least_squares_first_move(sys, z0, np.zeros(2)), abs=1e-6)


def test_gated_controller_follows_the_applied_inputs_without_solving():
    sys = mpc_system(gated=True)
    context = _fixed(sys, 0.5, -5.0, 0.5, 367.0, 23.4, 3.57, enable=0.0)
    Simulator(sys, context).AdvanceTo(3.5e-3)
    assert sys.qp_statistics(context)["qp_solves"] == 0
    assert sys.GetOutputPort("tau").Eval(context)[0] == pytest.approx(23.4)
    assert sys.GetOutputPort("pressure_command").Eval(context)[0] == pytest.approx(3.57)
    sys.GetInputPort("enable").FixValue(context, [1.0])
    Simulator(sys, context).AdvanceTo(5.5e-3)
    assert sys.qp_statistics(context)["qp_solves"] == 2


def test_failed_and_slow_solves_are_counted_and_hold_the_command():
    options = SolverOptions()
    options.SetOption(OsqpSolver.id(), "max_iter", 1)
    sys = mpc_system(mpc=LandingOfMpcParams(solver="osqp"), initial_torque=30.0,
                     initial_pressure=3.5, solver_options=options,
                     closed_form=False)  # the solver runs every period
    context = _fixed(sys, -0.02, -10.0, -0.03, 300.0, 30.0, 3.5)
    Simulator(sys, context).AdvanceTo(3.5e-3)
    stats = sys.qp_statistics(context)
    assert stats["qp_solves"] == 4 and stats["qp_failures"] == 4
    assert sys.GetOutputPort("tau").Eval(context)[0] == 30.0
    assert sys.GetOutputPort("pressure_command").Eval(context)[0] == 3.5
    assert sys.GetOutputPort("qp_failures").Eval(context)[0] == 4
    fast = mpc_system(mpc=LandingOfMpcParams(period=1e-7, horizon=4))
    context = _fixed(fast, -0.005, 0.0, -0.005, 367.5, 29.4, 3.57)
    Simulator(fast, context).AdvanceTo(3.5e-7)
    stats = fast.qp_statistics(context)
    assert stats["qp_solves"] == 4 and stats["qp_slow_solves"] == 4
    assert stats["qp_solve_time_max"] >= stats["qp_solve_time"] > 1e-7


def test_limits_other_than_the_defaults_are_the_qp_bounds():
    limits = ActuatorLimits(tau_min=10.0, tau_max=60.0, u_min=1.0, u_max=4.0)
    sys = mpc_system(limits=limits, initial_torque=30.0, initial_pressure=3.5)
    lo = sys.bounds.evaluator().lower_bound() * sys.input_scale
    hi = sys.bounds.evaluator().upper_bound() * sys.input_scale
    rest = sys.rest
    assert lo[:2] == pytest.approx([10.0 - rest.tau_star, 1.0 - rest.u0])
    assert hi[:2] == pytest.approx([60.0 - rest.tau_star, 4.0 - rest.u0])
    assert sys.input_scale[:2] == pytest.approx([50.0, 3.0])
