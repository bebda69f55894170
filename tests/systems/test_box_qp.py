"""``sgo_drake.systems.box_qp``: the exact active-set solution of a box-constrained QP.

Checked against the KKT conditions and against Drake's Clarabel at tight tolerances, on
random problems and on the descent OF-MPC's own QP with bounds active.
"""

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

from sgo_drake.params import ActuatorLimits, OfMpcParams, RigParams
from sgo_drake.systems.box_qp import box_qp
from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController


def clarabel(H, g, lo, hi):
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(g.size)
    prog.AddQuadraticCost(H, g, x)
    prog.AddBoundingBoxConstraint(lo, hi, x)
    options = SolverOptions()
    for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
        options.SetOption(ClarabelSolver.id(), name, 1e-12)
    result = ClarabelSolver().Solve(prog, None, options)
    assert result.is_success()
    return result.GetSolution(x)


def assert_kkt(H, g, lo, hi, w, active):
    r = H @ w + g
    assert np.all(w >= lo) and np.all(w <= hi)
    assert np.array_equal(w[active < 0], lo[active < 0])  # exactly on its bound
    assert np.array_equal(w[active > 0], hi[active > 0])
    scale = max(1.0, np.max(np.abs(g)))
    assert np.all(np.abs(r[active == 0]) <= 1e-9 * scale)
    assert np.all(r[active < 0] >= -1e-9 * scale) and np.all(r[active > 0] <= 1e-9 * scale)


def random_problem(rng, n):
    A = rng.normal(size=(n, n))
    H = A @ A.T + 0.1 * np.eye(n)
    return H, 5.0 * rng.normal(size=n), -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_meet_the_kkt_conditions_and_equal_clarabel(seed):
    rng = np.random.default_rng(seed)
    settled = 0
    for _ in range(20):
        H, g, lo, hi = random_problem(rng, int(rng.integers(1, 30)))
        found = box_qp(H, g, lo, hi)
        if found is None:  # allowed: the caller then asks the solver
            continue
        settled += 1
        w, active = found
        assert_kkt(H, g, lo, hi, w, active)
        np.testing.assert_allclose(w, clarabel(H, g, lo, hi), atol=1e-7)
    assert settled >= 18


def test_no_active_bound_gives_the_unconstrained_minimiser():
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    g = np.array([0.1, -0.2])
    w, active = box_qp(H, g, [-1.0, -1.0], [1.0, 1.0])
    np.testing.assert_allclose(w, -np.linalg.solve(H, g), rtol=1e-14)
    assert not active.any()


def test_a_separable_problem_clips_each_variable_to_its_bound():
    H = np.diag([1.0, 2.0, 4.0])
    g = np.array([-3.0, 4.0, -2.0])  # unconstrained minimiser (3, -2, 0.5)
    w, active = box_qp(H, g, [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])
    assert w.tolist() == [1.0, -1.0, 0.5] and active.tolist() == [1, -1, 0]


def test_a_wrong_guess_changes_the_iterations_not_the_solution():
    rng = np.random.default_rng(7)
    H, g, lo, hi = random_problem(rng, 12)
    w, active = box_qp(H, g, lo, hi)
    for guess in (np.zeros(12), np.ones(12), -np.ones(12), -active):
        found = box_qp(H, g, lo, hi, guess=guess)
        assert found is not None
        np.testing.assert_allclose(found[0], w, atol=1e-12)
        assert np.array_equal(found[1], active)


def test_not_settling_within_the_iteration_limit_returns_none():
    """Coupled variables: the unconstrained minimiser (-8.4, 11.6) puts x0 at its lower
    bound, but the solution is (1, 1): the guess changes once, and the second iteration
    confirms it."""
    H = np.array([[1.0, 0.9], [0.9, 1.0]])
    g = np.array([-2.0, -4.0])
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    assert box_qp(H, g, lo, hi, max_iterations=1) is None
    w, active = box_qp(H, g, lo, hi, max_iterations=2)
    assert w.tolist() == [1.0, 1.0] and active.tolist() == [1, 1]


def test_the_descent_mpc_qp_with_the_torque_limit_active_equals_clarabel():
    """The OF-MPC's own QP (N = 20, bounds [0, 240] N m) for a drum far too fast: the
    torque saturates over most of the horizon."""
    mpc = OutputFeedbackMpcController(RigParams(), OfMpcParams(), ActuatorLimits())
    g = mpc.gradient(-3.0, 0.0, 25.0, 0.0, -20.4)
    lo, hi = np.full(mpc.horizon, 0.0), np.full(mpc.horizon, 240.0)
    w, active = box_qp(mpc.hessian, g, lo, hi)
    assert np.count_nonzero(active) >= 5
    assert_kkt(mpc.hessian, g, lo, hi, w, active)
    np.testing.assert_allclose(w, clarabel(mpc.hessian, g, lo, hi), atol=1e-5)
