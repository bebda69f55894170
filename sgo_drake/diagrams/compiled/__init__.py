"""The compiled backend: a closed loop's diagram with its continuous laws evaluated in C++.

:func:`compile_loop` copies a built closed loop's diagram. Every system that is a pure
continuous law (the Python LeafSystems that convert to ``symbolic::Expression`` and hold
no discrete or abstract state, witness functions or parameters, Drake's pure
primitives such as ``Saturation`` and ``Multiplexer``, and ``ConstantVectorSource``\\ s at
their compiled value) is *fused*: its equations, taken from the system itself with
``ToSymbolic()``, are composed along the diagram's wires, expanded where that shortens
them (terms that cancel go), and placed in Drake ``SymbolicVectorSystem``\\ s, evaluated
in C++:

- one *dynamics* system holds every fused continuous state (``xdot = f(t, x, u)``) and
  outputs the fused signals that read no input (state and time only, no feedthrough);
- one stateless system per set of inputs read outputs the fused signals that read those
  inputs, so the fused part's direct feedthrough is exactly the source diagram's (no new
  algebraic loop) and Drake's output caching still evaluates each law once per step;
  with no cut and only the logger reading them, the dynamics system outputs them itself.

``u`` are the outputs of the systems that are *not* fused, which are copied unchanged into
the new diagram (``Clone``, or the system's own ``fresh_copy``): the touchdown detector's
witness, zero-order holds, random sources, QP controllers, the logger. A sampled law that
declares ``sampled_law`` (its only event one periodic discrete update: the sampled PdT
observer) is copied into C++ instead, a ``ZeroOrderHold`` fed by its own update law
(``sampled.py``). So hybrid parts stay exact, sampled laws still sample, and the result is
a Drake ``Diagram`` run by the same ``Simulator``, integrators and ``SimulatorConfig``.

Fusing the whole diagram costs less than keeping one C++ block per source system: for the
lunar descent loop a derivative evaluation takes about 2.7 us fused against 12 us with one
block of SymbolicVectorSystems per system (36 us for the Python diagram), because each
SymbolicVectorSystem evaluation copies an environment and each block adds ports, muxes
and caches; repeated subexpressions (the controller's law inside the observer's input) cost
less than that overhead here.

The equations are never written twice: the expressions come from the LeafSystems' own
scalar-generic code (``docs/model.md``).
"""

from sgo_drake.catalog import BACKENDS  # noqa: F401  (re-exported)
from sgo_drake.diagrams.compiled.build import CompiledLoop, compile_loop, root_state_index
from sgo_drake.diagrams.compiled.expressions import LeafLaws, leaf_laws
from sgo_drake.diagrams.compiled.fusible import (CONSTANT_SOURCES, PURE_PRIMITIVES,
                                                 CompileError, copy_system, why_not_fused)
from sgo_drake.diagrams.compiled.fusion import STAGE_COST_CHARS

__all__ = ["BACKENDS", "CONSTANT_SOURCES", "PURE_PRIMITIVES", "STAGE_COST_CHARS", "CompileError",
           "CompiledLoop", "LeafLaws", "compile_loop", "copy_system", "leaf_laws",
           "root_state_index", "why_not_fused"]
