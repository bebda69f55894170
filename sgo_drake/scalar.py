"""Scalar-generic helpers: the same law for float, AutoDiffXd and symbolic Expression.

A Python ``if`` on an Expression fails (comparisons give a Formula), so branches go
through :func:`ite`, which uses ``pydrake.symbolic.if_then_else`` only when needed.
AutoDiffXd comparisons return ``bool``, so the chosen branch keeps its derivatives.
"""

import sys

from pydrake.symbolic import Expression, Formula, Variable
from pydrake.symbolic import if_then_else as _sym_if_then_else
from pydrake.symbolic import max as _sym_max
from pydrake.symbolic import min as _sym_min
import pydrake.common.cpp_template as _cpp_template
from pydrake.systems.scalar_conversion import TemplateSystem

_SYMBOLIC = (Expression, Variable)


def template_system(name: str, module_name: str):
    """``TemplateSystem.define(name)`` for a system defined in module ``module_name``
    (pass ``__name__``): Drake's decorator with its ``scope`` given.

    Without ``scope``, pydrake finds the defining module with ``inspect.stack()``, which
    reads the source of every frame on the stack. While the package imports, that cost
    40-60 ms per system: importing the diagrams took 2.43 s with it and takes 1.53 s
    without (median of 8, pydrake, matplotlib and scipy already loaded). Each
    instantiation (float, AutoDiffXd, Expression: made when a diagram first converts)
    searches the stack twice more inside pydrake; :class:`_ScopedTemplateSystem` has
    those searches read the caller's frame instead.
    """
    return _ScopedTemplateSystem.define(name, scope=sys.modules[module_name])


def _module_of_frame(frame: int = 2):
    """What ``pydrake.common.cpp_template._get_module_from_stack`` returns (the module of
    the frame ``frame`` levels up), read from that frame's globals: no ``inspect.stack()``,
    which reads the source of every frame on the stack (20-60 ms deep in a run)."""
    return sys.modules.get(sys._getframe(frame).f_globals.get("__name__"))


class _ScopedTemplateSystem(TemplateSystem):
    """``TemplateSystem`` whose instantiations find their module without a stack search.

    pydrake's ``_on_add`` makes two ``TemplateMethod`` objects without a scope, so each searches
    the stack for its caller's module (``pydrake.systems.scalar_conversion``); while it
    runs, that search reads the caller's frame instead, then the original is restored.
    """

    def _on_add(self, param, cls, skip_rename):
        saved = _cpp_template._get_module_from_stack
        _cpp_template._get_module_from_stack = _module_of_frame
        try:
            return TemplateSystem._on_add(self, param, cls, skip_rename)
        finally:
            _cpp_template._get_module_from_stack = saved


def carrying(value, source):
    """``value``, with ``source``'s derivative layout under AutoDiffXd (its value unchanged).

    The one place of the laws' ``Linearize`` workaround. Drake's Linearize crashes
    (SIGSEGV) on an output whose AutoDiffXd derivatives are empty, which a law gives when
    it picks a constant (a limit, a zero force) or routes an input Linearize does not
    differentiate; ``value + 0 source`` has ``source``'s derivatives, all zero. For floats
    it is ``value`` itself, for an Expression the constant ``value``.
    ``tests/systems/test_scalar.py`` shows the Drake behaviour, so it is clear when this
    can go.
    """
    if isinstance(value, (int, float)) and isinstance(source, (int, float)):
        return value
    return value + 0.0 * source


def _like(chosen, other):
    """``chosen``, carrying ``other``'s derivative layout when ``chosen`` is a bare float."""
    if isinstance(chosen, (int, float)) and not isinstance(other, (int, float)):
        return carrying(chosen, other)
    return chosen


def ite(condition, if_true, if_false):
    """``if_true if condition else if_false`` for every scalar type."""
    if isinstance(condition, Formula):
        return _sym_if_then_else(condition, if_true, if_false)
    return _like(if_true, if_false) if condition else _like(if_false, if_true)


def smax(a, b):
    """max(a, b); the derivative is that of the larger argument."""
    if isinstance(a, _SYMBOLIC) or isinstance(b, _SYMBOLIC):
        return _sym_max(a, b)
    return _like(a, b) if a >= b else _like(b, a)


def smin(a, b):
    """min(a, b); the derivative is that of the smaller argument."""
    if isinstance(a, _SYMBOLIC) or isinstance(b, _SYMBOLIC):
        return _sym_min(a, b)
    return _like(a, b) if a <= b else _like(b, a)


def clip(x, lo, hi):
    """x limited to [lo, hi]."""
    return smin(smax(x, lo), hi)


def sign(x):
    """sgn(x) with sgn(0) = 0 (zero derivative everywhere)."""
    return ite(x > 0, 1.0, ite(x < 0, -1.0, 0.0))
