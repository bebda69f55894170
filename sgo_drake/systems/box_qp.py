"""An exact solver of the descent OF-MPC's QP: a strictly convex quadratic over a box.

    minimise  1/2 w' H w + g' w   subject to   lower <= w <= upper      (H positive definite)

When no bound is active, the unconstrained minimiser ``-H^-1 g`` is the solution. When some
bound is active, the primal-dual active-set method finds the same unique solution
(Hintermueller, Ito and Kunisch, SIAM J. Optim. 13(3), 2003; a semismooth Newton method).
It guesses the active bounds from ``w + mu / c``, with ``c = diag(H)`` and ``mu`` the
multipliers. It solves the free variables with the guessed bounds held, and stops when the
guess repeats. The KKT conditions are then checked.

Each iteration is one dense solve of at most ``n`` unknowns, and many bounds may change in
one iteration. Started from the previous period's active set, the descent OF-MPC's QP
(``n`` = 20) settles in a few iterations: 94 us median in the lunar mission, against
about 500 us for Clarabel, which stops within its tolerance of the solution, not on it.

The method may cycle on an ill-conditioned ``H``. The landing OF-MPC's QP (``n`` = 40,
condition number 4e4) did not settle in 90 of 98 of the mission's solves, so that
controller keeps Clarabel for its active-bound periods.
"""

from __future__ import annotations

import numpy as np


def box_qp(hessian, gradient, lower, upper, unconstrained=None, guess=None,
           max_iterations=None):
    """``(w, active)``: the minimiser of ``1/2 w'Hw + g'w`` over ``lower <= w <= upper`` and
    its active bounds (-1 lower, +1 upper, 0 free); or None when the method does not
    settle within ``max_iterations`` (the caller then asks a general solver).

    Args:
        hessian: (n, n) symmetric positive definite.
        gradient: (n,) the linear term ``g``.
        lower, upper: (n,) finite bounds, ``lower <= upper``.
        unconstrained: ``-H^-1 g`` if the caller has it (from its factorisation).
        guess: a first guess of ``active`` (e.g. the previous period's, which an MPC's
            next QP mostly shares). It changes the iterations, not the solution: the
            solution is unique and the KKT conditions are checked.
        max_iterations: default ``n + 10``.

    A variable on a bound holds the bound's exact value. At return the KKT conditions
    hold: the gradient ``r = H w + g`` vanishes on the free variables (their solve) and is
    >= 0 at a lower bound and <= 0 at an upper bound, within ``1e-9`` of the problem's
    scale; they are checked, not assumed.
    """
    H = np.asarray(hessian, float)
    g = np.asarray(gradient, float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    n = g.size
    c = np.diag(H)  # the bounds' multipliers divided by c are in w's units
    tolerance = 1e-9 * max(1.0, float(np.max(np.abs(g), initial=0.0)))
    if guess is None:  # the bounds the unconstrained minimiser violates
        w = -np.linalg.solve(H, g) if unconstrained is None else np.asarray(unconstrained)
        state = np.where(w < lo, -1, np.where(w > hi, 1, 0)).astype(np.int8)
    else:
        state = np.array(guess, np.int8)
    for _ in range(n + 10 if max_iterations is None else int(max_iterations)):
        # the free variables' minimiser with the guessed bounds held, and the multipliers
        # mu = -(H w + g) of the held ones (> 0 pushes w down, < 0 up)
        free = state == 0
        w = np.where(state < 0, lo, np.where(state > 0, hi, 0.0))
        if free.any():
            held = ~free
            w[free] = np.linalg.solve(H[np.ix_(free, free)],
                                      -(g[free] + H[np.ix_(free, held)] @ w[held]))
        r = H @ w + g
        trial = w - np.where(free, 0.0, r) / c
        guessed = np.where(trial < lo, -1, np.where(trial > hi, 1, 0)).astype(np.int8)
        if np.array_equal(guessed, state):
            break
        state = guessed
    else:
        return None
    if np.all(w >= lo) and np.all(w <= hi) and np.all(np.abs(r[free]) <= tolerance) and \
            np.all(r[state < 0] >= -tolerance) and np.all(r[state > 0] <= tolerance):
        return w, state
    return None
