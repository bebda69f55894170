"""A leaf's laws as expressions, and the object-array helpers the compile uses.

Part of the compiled backend (:mod:`sgo_drake.diagrams.compiled`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import (Expression, ExpressionKind, MakeVectorVariable, Polynomial,
                              Variable, Variables, if_then_else)


@dataclass
class LeafLaws:
    """A leaf's laws as expressions of time ``t``, its state ``x`` and inputs ``u[i]``."""

    system: object
    x: np.ndarray
    inputs: list
    xdot: np.ndarray
    outputs: list

    @functools.cached_property
    def printed(self) -> str:
        """The laws as text (what the cut heuristic counts variable readings in)."""
        return " ".join(str(e) for e in stack_vectors([self.xdot] + self.outputs))


def leaf_laws(system, t: Variable, symbolic=None) -> LeafLaws:
    """Evaluate ``system.ToSymbolic()`` (or ``symbolic``, that conversion made already) on
    symbolic time ``t``, state and inputs."""
    # numpy's object ufuncs (np.sin on an Expression) report floating-point flags that
    # Drake's symbolic code leaves set: no number is computed here, so they mean nothing
    with np.errstate(all="ignore"):
        return _leaf_laws(system, t, symbolic)


def _leaf_laws(system, t: Variable, symbolic=None) -> LeafLaws:
    name = system.get_name()
    sym = system.ToSymbolic() if symbolic is None else symbolic
    ctx = sym.CreateDefaultContext()
    ctx.SetTime(Expression(t))
    nx = system.num_continuous_states()
    x = MakeVectorVariable(nx, f"{name}_x") if nx else empty_vector()
    if nx:
        ctx.SetContinuousState(as_expressions(x))
    inputs = []
    for i in range(system.num_input_ports()):
        size = sym.get_input_port(i).size()
        u = MakeVectorVariable(size, f"{name}_u{i}") if size else empty_vector()
        sym.get_input_port(i).FixValue(ctx, as_expressions(u))
        inputs.append(u)
    xdot = sym.EvalTimeDerivatives(ctx).CopyToVector() if nx else empty_vector()
    outputs = [np.asarray(sym.get_output_port(j).Eval(ctx), dtype=object).reshape(-1)
               for j in range(system.num_output_ports())]
    return LeafLaws(system, x, inputs, np.asarray(xdot, dtype=object).reshape(-1), outputs)


def empty_vector() -> np.ndarray:
    """An empty object array (the value of a size-0 state or port)."""
    return np.array([], dtype=object)


def as_expressions(values) -> np.ndarray:
    """``values`` as an object array of ``Expression`` (numbers converted)."""
    return np.array([v if isinstance(v, Expression) else Expression(v) for v in values],
                    dtype=object)


def stack_vectors(parts) -> np.ndarray:
    """``parts`` (vectors of expressions) concatenated into one flat object array."""
    parts = [np.asarray(p, dtype=object).reshape(-1) for p in parts]
    return np.concatenate(parts) if parts else empty_vector()


def variables_of(expressions) -> Variables:
    """Every variable the ``Expression`` entries of ``expressions`` read."""
    found = Variables()
    for e in expressions:
        if isinstance(e, Expression):
            found.insert(e.GetVariables())
    return found


def expanded_if_smaller(expressions) -> np.ndarray:
    """Each entry of ``expressions`` :func:`simplified`: expanded where that prints shorter.

    Fusing composes the laws along the wires, and terms that cancel then stay in the
    tree: the PdT observer reads the drum's acceleration, which holds the motor torque,
    and subtracts the torque again (eq. 14), so the whole controller law (eq. 22) is
    evaluated twice for nothing. Expanding collects like terms (the cancelled terms go)
    but multiplies products of sums out, which can grow an expression: the shorter form
    is kept. The two are equal up to rounding.
    """
    return np.array([simplified(e) for e in as_expressions(expressions)], dtype=object)


_BRANCH = "if ("  # how an if_then_else prints


def simplified(e: Expression) -> Expression:
    """The shorter of ``e`` and its expansion (:func:`expanded`), the branches of each
    ``if_then_else`` simplified the same way first.

    The rule is the same for a branch as for a whole signal, so a routed signal (the
    phase supervisor's ``tau = if_then_else(landed, tau_landing, tau_descent)``) takes
    the very expression of the signal it routes, and the two log equal to the bit.
    """
    atoms = {}
    try:
        hidden = _hide_branches(e, atoms)
    except ValueError:
        return e
    plain = _restore_branches(hidden, atoms)
    candidate = _expanded_hidden(hidden, atoms)
    if candidate is None or len(candidate.to_string()) >= len(plain.to_string()):
        return plain
    return candidate


def expanded(e: Expression) -> Expression:
    """``e.Expand()``, with every ``if_then_else`` kept as one term (its branches
    :func:`simplified` on their own) and ``e`` collected in each of them
    (:func:`collected`): Drake does not expand those (drake 1.51-1.58 raise "Not yet
    implemented"). ``e`` itself where it holds a NaN constant (which Expand refuses)."""
    atoms = {}
    try:
        candidate = _expanded_hidden(_hide_branches(e, atoms), atoms)
    except ValueError:
        return e
    return e if candidate is None else candidate


def _expanded_hidden(hidden: Expression, atoms: dict):
    """``hidden`` (from :func:`_hide_branches`) expanded, collected in its placeholders and
    with the branches put back; None where Expand refuses it (a NaN constant)."""
    try:
        expansion = hidden.Expand()
    except RuntimeError:
        return None
    return _restore_branches(collected(expansion, [v for v, _ in atoms.values()]), atoms)


def _hide_branches(e: Expression, atoms: dict) -> Expression:
    """``e`` with each ``if_then_else`` replaced by a placeholder variable; ``atoms``:
    printed if_then_else -> (its placeholder, the if_then_else with its branches
    simplified). Raises ValueError on a NaN constant."""
    kind = e.get_kind()
    if kind in (ExpressionKind.Constant, ExpressionKind.Var) or \
            _BRANCH not in e.to_string():
        if kind == ExpressionKind.NaN:
            raise ValueError("NaN")
        return e
    function, args = e.Unapply()
    if kind == ExpressionKind.IfThenElse:
        condition, then, otherwise = args
        branch = if_then_else(condition, simplified(then), simplified(otherwise))
        key = branch.to_string()
        if key not in atoms:
            atoms[key] = (Variable(f"branch{len(atoms)}"), branch)
        return Expression(atoms[key][0])
    return function(*[_hide_branches(a, atoms) if isinstance(a, Expression) else a
                      for a in args])


def _restore_branches(e: Expression, atoms: dict) -> Expression:
    return e.Substitute({v: branch for v, branch in atoms.values()}) if atoms else e


def collected(e: Expression, variables: list) -> Expression:
    """``e`` in Horner form in each of ``variables`` where it is a polynomial in it, so that
    each appears once: a law's ``if_then_else`` (the phase switch of the pressure command)
    read by a polynomial (the PAM force, eq. 7) is then evaluated once, not once a term."""
    if not variables:
        return e
    p, rest = variables[0], variables[1:]
    if not e.GetVariables().include(p):
        return collected(e, rest)
    try:
        coefficients = Polynomial(e, Variables([p])).monomial_to_coefficient_map()
    except RuntimeError:  # p inside a function (max, pow, ...): collect in its arguments
        function, args = e.Unapply()
        return function(*[collected(a, variables) if isinstance(a, Expression) else a
                          for a in args])
    by_degree = {m.total_degree(): collected(c, rest) for m, c in coefficients.items()}
    result = Expression(0.0)
    for degree in range(max(by_degree), -1, -1):
        result = result * p + by_degree.get(degree, Expression(0.0))
    return result
