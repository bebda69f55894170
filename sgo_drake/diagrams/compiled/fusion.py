"""Composing the fused leaves' laws along the wires, and choosing the cuts.

Part of the compiled backend (:mod:`sgo_drake.diagrams.compiled`).
"""

from __future__ import annotations

import re

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, Variable

from sgo_drake.diagrams.compiled.expressions import (LeafLaws, as_expressions, empty_vector,
                                                     leaf_laws, variables_of)
from sgo_drake.diagrams.compiled.fusible import CompileError


class Fusion:
    """Composes the fused leaves' laws along the source diagram's wires.

    A fused signal read by two or more fused inputs is a *cut*: its readers see a variable,
    and the signal is computed once, by the system that outputs it (the dynamics system,
    or a stage evaluated before its readers), rather than inside every expression that
    reads it (``Evaluate`` does not share repeated subexpressions).
    """

    def __init__(self, diagram, fused: list, t: Variable, laws: dict, cuts=frozenset()):
        self.diagram = diagram
        self.t = t
        self.fused_ids = {id(s) for s in fused}
        self.laws = laws
        self.wires = {(id(sink), int(i)): (source, int(j))
                      for (sink, i), (source, j) in diagram.connection_map().items()}
        self.exported_inputs = {}  # (id(sink), i) -> exported input index
        for k in range(diagram.num_input_ports()):
            for sink, i in diagram.GetInputPortLocators(diagram.get_input_port(k).get_index()):
                self.exported_inputs[(id(sink), int(i))] = k
        self.cuts = set(cuts)
        #: every variable a fused law reads besides t and x, by key: ("exported", k),
        #: ("port", id(system), j) for a system not fused, ("cut", id(system), j)
        self.inputs = {}
        self.cut_sources = {}  # ("cut", id, j) -> (system, j)
        self._port_cache = {}

    def variables_for(self, key, size: int, label: str) -> np.ndarray:
        if key not in self.inputs:
            self.inputs[key] = MakeVectorVariable(size, label) if size else empty_vector()
        return self.inputs[key]

    def input_value(self, system, i: int) -> np.ndarray:
        """Expressions for input ``i`` of fused ``system``."""
        key = (id(system), i)
        size = system.get_input_port(i).size()
        if key in self.wires:
            source, j = self.wires[key]
            if (id(source), j) in self.cuts:
                self.cut_sources[("cut", id(source), j)] = (source, j)
                return self.variables_for(("cut", id(source), j), size,
                                          f"{source.get_name()}_{source.get_output_port(j).get_name()}")
            if id(source) in self.fused_ids:
                return self.port_value(source, j)
            return self.variables_for(("port", id(source), j), size,
                                      f"{source.get_name()}_y{j}")
        if key in self.exported_inputs:
            k = self.exported_inputs[key]
            return self.variables_for(("exported", k), size, f"input{k}")
        raise CompileError(f"input port {system.get_input_port(i).get_name()!r} of system "
                           f"{system.get_name()!r} is not connected")

    def resolve(self, system, expressions) -> np.ndarray:
        """Replace ``system``'s input variables in ``expressions`` by what feeds them (only
        the inputs the expressions read: no false dependency, no false loop)."""
        laws = self.laws[id(system)]
        found = variables_of(expressions)
        substitution = {}
        for i, u in enumerate(laws.inputs):
            if any(found.include(v) for v in u):
                for v, value in zip(u, self.input_value(system, i)):
                    substitution[v] = value if isinstance(value, Expression) else Expression(value)
        expressions = as_expressions(expressions)
        if not substitution:
            return expressions
        return np.array([e.Substitute(substitution) for e in expressions], dtype=object)

    def port_value(self, system, j: int) -> np.ndarray:
        """The fused output ``j`` of ``system`` (cuts it reads stay variables)."""
        key = (id(system), j)
        if key not in self._port_cache:
            self._port_cache[key] = None  # a marker: a wire cycle shows as a clear error
            self._port_cache[key] = self.resolve(system, self.laws[id(system)].outputs[j])
        elif self._port_cache[key] is None:
            raise CompileError(f"output port {system.get_output_port(j).get_name()!r} of "
                               f"system {system.get_name()!r} depends on itself")
        return self._port_cache[key]

    def dynamics(self, system) -> np.ndarray:
        return self.resolve(system, self.laws[id(system)].xdot)

    def cut_values(self) -> dict:
        """Every cut read by a fused law, and its value (resolving one may reveal more)."""
        values = {}
        while len(values) < len(self.cut_sources):
            for key, (source, j) in list(self.cut_sources.items()):
                if key not in values:
                    values[key] = self.port_value(source, j)
        return values


#: A cut (one more SymbolicVectorSystem evaluation, its ports and cache) pays when the
#: repetition it saves exceeds this many characters of printed expression (about 1 ns of
#: Evaluate each): the fastest of 0, 1500, 3000, 5000, 7000, 10000, 20000, 40000 and no
#: cut on full runs of five loops (descent, landing, mission, rejection, FF-PID landing).
STAGE_COST_CHARS = 10000


def _occurrences(laws: LeafLaws, i: int) -> int:
    """How often the variables of input ``i`` appear in the printed laws of a leaf."""
    return sum(len(re.findall(r"(?<![\w.])" + re.escape(v.get_name()) + r"(?![\w(])",
                              laws.printed)) for v in laws.inputs[i])


def _readings(diagram, fused_ids, laws) -> dict:
    """Per fused output port, how often fused laws read it (an expression reading it three
    times counts three; muxes, which only gather signals for the logger or an outside
    system, do not count)."""
    readings = {}
    for (sink, i), (source, j) in diagram.connection_map().items():
        if id(sink) in fused_ids and id(source) in fused_ids and \
                type(sink).__name__ != "Multiplexer":
            key = (id(source), int(j))
            readings[key] = readings.get(key, 0) + _occurrences(laws[id(sink)], int(i))
    return readings


def choose_cuts(diagram, fused: list, symbolic: dict) -> Fusion:
    """Fuse ``fused``, cutting greedily the shared signal whose repetition costs the most,
    (readings - 1) x (printed size of its expression), while that exceeds a stage's cost.
    ``symbolic``: id(system) -> its Expression version where the check already made it."""
    t = Variable("t")
    laws = {id(s): leaf_laws(s, t, symbolic.get(id(s))) for s in fused}
    by_id = {id(s): s for s in fused}
    shared = {key: n for key, n in _readings(diagram, set(by_id), laws).items() if n >= 2}
    cuts = set()
    while True:
        fusion = Fusion(diagram, fused, t, laws, cuts)
        best, saving = None, STAGE_COST_CHARS
        for key, readings in shared.items():
            if key in cuts:
                continue
            size = sum(len(str(e)) for e in fusion.port_value(by_id[key[0]], key[1]))
            if (readings - 1) * size > saving:
                best, saving = key, (readings - 1) * size
        if best is None:
            return fusion
        cuts.add(best)
