"""A leaf's laws as expressions, and the object-array helpers the compile uses.

Part of the compiled backend (:mod:`sgo_drake.diagrams.compiled`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, Variable, Variables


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
