"""The compiled backend: a closed loop's diagram with its continuous laws evaluated in C++.

:func:`compile_loop` copies a built closed loop's diagram. Every system that is a pure
continuous law (the Python LeafSystems that convert to ``symbolic::Expression`` and hold
no discrete or abstract state, witness functions or parameters, and Drake's pure
primitives such as ``Saturation`` and ``Multiplexer``) is *fused*: its equations, taken
from the system itself with ``ToSymbolic()``, are composed along the diagram's wires into
Drake ``SymbolicVectorSystem``\\ s, evaluated in C++:

- one *dynamics* system holds every fused continuous state (``xdot = f(t, x, u)``) and
  outputs the fused signals that read no input (state and time only, no feedthrough);
- one stateless system per set of inputs read outputs the fused signals that read those
  inputs, so the fused part's direct feedthrough is exactly the source diagram's (no new
  algebraic loop) and Drake's output caching still evaluates each law once per step.

``u`` are the outputs of the systems that are *not* fused, which are copied unchanged into
the new diagram (``Clone``, or the system's own ``fresh_copy``): the touchdown detector's
witness, sampled laws and zero-order holds, random sources, QP controllers, the logger. So
hybrid parts stay exact, and the result is a Drake ``Diagram`` run by the same
``Simulator``, integrators and ``SimulatorConfig``.

Fusing the whole diagram costs less than keeping one C++ block per source system: for the
lunar descent loop a derivative evaluation takes about 2.7 us fused against 12 us with one
block of SymbolicVectorSystems per system (36 us for the Python diagram), because each
SymbolicVectorSystem evaluation copies an environment and each block adds ports, muxes
and caches; repeated subexpressions (the controller's law inside the observer's input) cost
less than that overhead here.

The equations are never written twice: the expressions come from the LeafSystems' own
scalar-generic code (``docs/model.md``).
"""

from __future__ import annotations

import functools
import re
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, Variable, Variables
from pydrake.systems.framework import Diagram, DiagramBuilder, PortDataType
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem

from sgo_drake.catalog import BACKENDS  # noqa: F401  (re-exported)

#: Drake primitives that are pure continuous laws: fused when their inputs allow it
PURE_PRIMITIVES = frozenset({
    "Adder", "Demultiplexer", "FirstOrderLowPassFilter", "Gain", "Integrator", "MatrixGain",
    "Multiplexer", "PassThrough", "Saturation"})


class CompileError(RuntimeError):
    """The diagram cannot be compiled; the message says which system and why."""


# -- which systems fuse ---------------------------------------------------------------


def _is_python(system) -> bool:
    return type(system).__module__.split(".")[0] != "pydrake"


def why_not_fused(system) -> str | None:
    """None if ``system`` (a leaf) fuses into the compiled laws, else a short reason."""
    return _fusion_check(system)[0]


def _fusion_check(system) -> tuple:
    """(:func:`why_not_fused`'s reason, the Expression version made to check it or None)."""
    if not _is_python(system):
        if type(system).__name__ in PURE_PRIMITIVES:
            return None, None
        return f"Drake's {type(system).__name__} runs in C++ as it is", None
    reason = _python_leaf_reason(system)
    if reason is not None:
        return reason, None
    try:
        symbolic = system.ToSymbolicMaybe()
    except Exception as err:  # a system may refuse Expression with its own message
        return (f"it does not convert to Expression ({str(err).splitlines()[0][:120]})",
                None)
    if symbolic is None:
        return "it does not convert to Expression (no scalar converter)", None
    return None, symbolic


def _python_leaf_reason(system) -> str | None:
    """Why a Python leaf cannot fuse, before trying its conversion; None if nothing bars it."""
    if getattr(system, "compiled_backend", True) is False:
        return "it opts out of the compiled backend"
    if system.num_discrete_state_groups() or system.num_abstract_states():
        return "it has discrete or abstract state (a sampled or hybrid law)"
    if system.num_numeric_parameter_groups() or system.num_abstract_parameters():
        return "it has context parameters"
    for i in range(system.num_input_ports()):
        if system.get_input_port(i).get_data_type() != PortDataType.kVectorValued:
            return f"input port {system.get_input_port(i).get_name()!r} is abstract-valued"
    for j in range(system.num_output_ports()):
        if system.get_output_port(j).get_data_type() != PortDataType.kVectorValued:
            return f"output port {system.get_output_port(j).get_name()!r} is abstract-valued"
    if system.GetWitnessFunctions(system.CreateDefaultContext()):
        return "it has witness functions"
    return None


def copy_system(system):
    """An equal, unconnected copy of ``system`` for another diagram.

    Drake's ``Clone`` scalar-converts through AutoDiffXd, so a float-only Python system
    offers ``fresh_copy()`` instead.
    """
    fresh = getattr(system, "fresh_copy", None)
    if fresh is not None:
        copy = fresh()
    else:
        try:
            copy = system.Clone()
        except Exception as err:
            raise CompileError(
                f"system {system.get_name()!r} ({type(system).__name__}) cannot be copied "
                f"into a new diagram: {str(err).splitlines()[0][:160]}") from None
    copy.set_name(system.get_name())
    return copy


# -- a leaf's laws as expressions -----------------------------------------------------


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
        return " ".join(str(e) for e in _stack([self.xdot] + self.outputs))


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
    x = MakeVectorVariable(nx, f"{name}_x") if nx else _empty()
    if nx:
        ctx.SetContinuousState(_expressions(x))
    inputs = []
    for i in range(system.num_input_ports()):
        size = sym.get_input_port(i).size()
        u = MakeVectorVariable(size, f"{name}_u{i}") if size else _empty()
        sym.get_input_port(i).FixValue(ctx, _expressions(u))
        inputs.append(u)
    xdot = sym.EvalTimeDerivatives(ctx).CopyToVector() if nx else _empty()
    outputs = [np.asarray(sym.get_output_port(j).Eval(ctx), dtype=object).reshape(-1)
               for j in range(system.num_output_ports())]
    return LeafLaws(system, x, inputs, np.asarray(xdot, dtype=object).reshape(-1), outputs)


def _empty() -> np.ndarray:
    return np.array([], dtype=object)


def _expressions(values) -> np.ndarray:
    return np.array([v if isinstance(v, Expression) else Expression(v) for v in values],
                    dtype=object)


def _stack(parts) -> np.ndarray:
    parts = [np.asarray(p, dtype=object).reshape(-1) for p in parts]
    return np.concatenate(parts) if parts else _empty()


def _variables(expressions) -> Variables:
    found = Variables()
    for e in expressions:
        if isinstance(e, Expression):
            found.insert(e.GetVariables())
    return found


# -- the compiled diagram -------------------------------------------------------------


@dataclass
class CompiledLoop:
    """A compiled copy of a closed loop's diagram and the map from its systems to the copy."""

    diagram: Diagram
    source: object  # the ClosedLoop compiled
    fused: list  # names of the systems whose laws are now symbolic expressions
    kept: dict  # Python systems that run as they are: name -> why
    compile_time_s: float
    #: id(copied system of the source) -> its copy in ``diagram``
    copies: dict = field(default_factory=dict)
    #: id(fused system of the source) -> (the dynamics system, offset of its state)
    states: dict = field(default_factory=dict)
    #: name of each SymbolicVectorSystem added -> (inputs, state, dynamics, output)
    expressions: dict = field(default_factory=dict)
    _source_systems: list = field(default_factory=list)

    def system(self, source_system):
        """The copy in the compiled diagram of a system that was not fused."""
        try:
            return self.copies[id(source_system)]
        except KeyError:
            raise KeyError(f"system {source_system.get_name()!r} was fused into the compiled "
                           "laws: read its state with continuous_state()") from None

    def continuous_state(self, source_system, context) -> np.ndarray:
        """``source_system``'s continuous state, read from a context of the compiled diagram."""
        n = source_system.num_continuous_states()
        if id(source_system) in self.states:
            dynamics, offset = self.states[id(source_system)]
            vector = dynamics.GetMyContextFromRoot(context).get_continuous_state_vector()
            return vector.CopyToVector()[offset:offset + n]
        copy = self.system(source_system)
        return copy.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()

    def root_state_index(self, source_system) -> int:
        """Where ``source_system``'s first continuous state sits in the compiled diagram's
        continuous state vector."""
        if id(source_system) in self.states:
            dynamics, offset = self.states[id(source_system)]

            def write(ctx, values):
                sub = dynamics.GetMyMutableContextFromRoot(ctx)
                full = np.zeros(dynamics.num_continuous_states())
                full[offset:offset + len(values)] = values
                sub.SetContinuousState(full)
        else:
            copy = self.system(source_system)

            def write(ctx, values):
                copy.GetMyMutableContextFromRoot(ctx).SetContinuousState(values)
        return root_state_index(self.diagram, write, source_system.num_continuous_states())

    def transfer_context(self, source_context, target_context) -> None:
        """Copy time, accuracy, fixed inputs and every system's state from a context of the
        source diagram into a context of the compiled one (the same values)."""
        target_context.SetTime(source_context.get_time())
        if source_context.get_accuracy() is not None:
            target_context.SetAccuracy(source_context.get_accuracy())
        source = self.source.diagram
        for i in range(source.num_input_ports()):
            port = source.get_input_port(i)
            if port.HasValue(source_context):
                self.diagram.get_input_port(i).FixValue(target_context, port.Eval(source_context))
        cores = {}
        for old in self._source_systems:
            old_ctx = old.GetMyContextFromRoot(source_context)
            if id(old) in self.states:
                dynamics, offset = self.states[id(old)]
                n = old.num_continuous_states()
                if not n:
                    continue
                vector = cores.setdefault(id(dynamics), (dynamics, np.zeros(
                    dynamics.num_continuous_states())))[1]
                vector[offset:offset + n] = old_ctx.get_continuous_state_vector().CopyToVector()
                continue
            new_ctx = self.system(old).GetMyMutableContextFromRoot(target_context)
            if old.num_continuous_states():
                new_ctx.SetContinuousState(old_ctx.get_continuous_state_vector().CopyToVector())
            for i in range(old.num_discrete_state_groups()):
                new_ctx.SetDiscreteState(i, old_ctx.get_discrete_state(i).CopyToVector())
            for i in range(old.num_abstract_states()):
                new_ctx.get_mutable_abstract_state(i).SetFrom(old_ctx.get_abstract_state(i))
            for i in range(old.num_numeric_parameter_groups()):
                new_ctx.get_mutable_numeric_parameter(i).SetFromVector(
                    old_ctx.get_numeric_parameter(i).CopyToVector())
        for dynamics, vector in cores.values():
            dynamics.GetMyMutableContextFromRoot(target_context).SetContinuousState(vector)

    def context_like(self, source_context):
        """A context of the compiled diagram holding the values of ``source_context``."""
        target = self.diagram.CreateDefaultContext()
        self.transfer_context(source_context, target)
        return target

    def create_context(self):
        """A context of the compiled diagram holding the source loop's initial state."""
        return self.context_like(self.source.create_context())


def root_state_index(diagram, write, size: int) -> int:
    """Index in ``diagram``'s continuous state vector of the first of ``size`` states that
    ``write(root_context, values)`` sets (found by writing 1..size into a zero state)."""
    if size < 1:
        raise ValueError("the system has no continuous state")
    ctx = diagram.CreateDefaultContext()
    ctx.SetContinuousState(np.zeros(diagram.num_continuous_states()))
    write(ctx, np.arange(1.0, size + 1.0))
    return int(np.flatnonzero(ctx.get_continuous_state_vector().CopyToVector() == 1.0)[0])


class _Fusion:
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
            self.inputs[key] = MakeVectorVariable(size, label) if size else _empty()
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
        found = _variables(expressions)
        substitution = {}
        for i, u in enumerate(laws.inputs):
            if any(found.include(v) for v in u):
                for v, value in zip(u, self.input_value(system, i)):
                    substitution[v] = value if isinstance(value, Expression) else Expression(value)
        expressions = _expressions(expressions)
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


def _choose_cuts(diagram, fused: list, symbolic: dict) -> _Fusion:
    """Fuse ``fused``, cutting greedily the shared signal whose repetition costs the most,
    (readings - 1) x (printed size of its expression), while that exceeds a stage's cost.
    ``symbolic``: id(system) -> its Expression version where the check already made it."""
    t = Variable("t")
    laws = {id(s): leaf_laws(s, t, symbolic.get(id(s))) for s in fused}
    by_id = {id(s): s for s in fused}
    shared = {key: n for key, n in _readings(diagram, set(by_id), laws).items() if n >= 2}
    cuts = set()
    while True:
        fusion = _Fusion(diagram, fused, t, laws, cuts)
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


class _FlatView:
    """A diagram with its subdiagrams opened: its leaves, and every wire resolved from leaf
    output to leaf input through the subdiagrams' exported ports. The compile fuses across
    subdiagram boundaries (the rig block and the laws around it become one set of
    expressions) and builds one flat copy; the source systems keep their identity, so the
    maps from source to copy are unchanged."""

    def __init__(self, diagram):
        self.diagram = diagram
        self.leaves, self.paths, self._wires = [], {}, {}
        self._open(diagram, "")

    def _open(self, diagram, prefix: str) -> None:
        for system in diagram.GetSystems():
            if isinstance(system, Diagram):
                self._open(system, f"{prefix}{system.get_name()}/")
            else:
                self.leaves.append(system)
                self.paths[id(system)] = prefix + system.get_name()
        for (sink, i), (source, j) in diagram.connection_map().items():
            leaf, k = self._leaf_output(source, int(j))
            for s, m in self._leaf_inputs(sink, int(i)):
                self._wires[(s, m)] = (leaf, k)

    @staticmethod
    def _leaf_output(system, j: int):
        while isinstance(system, Diagram):
            system, j = system.get_output_port_locator(system.get_output_port(j).get_index())
            j = int(j)
        return system, j

    @classmethod
    def _leaf_inputs(cls, system, i: int) -> list:
        if not isinstance(system, Diagram):
            return [(system, i)]
        return [leaf for sub, k in system.GetInputPortLocators(
            system.get_input_port(i).get_index()) for leaf in cls._leaf_inputs(sub, int(k))]

    # -- the Diagram methods the compile reads -----------------------------------------
    def GetSystems(self):
        return list(self.leaves)

    def connection_map(self):
        return dict(self._wires)

    def get_name(self):
        return self.diagram.get_name()

    def num_input_ports(self):
        return self.diagram.num_input_ports()

    def get_input_port(self, k):
        return self.diagram.get_input_port(k)

    def GetInputPortLocators(self, index):
        return self._leaf_inputs(self.diagram, int(index))

    def num_output_ports(self):
        return self.diagram.num_output_ports()

    def get_output_port(self, k):
        return self.diagram.get_output_port(k)

    def get_output_port_locator(self, index):
        return self._leaf_output(self.diagram, int(index))


def _compile_diagram(diagram: _FlatView, result: CompiledLoop):
    """The flat compiled copy of ``diagram`` (the source's leaves, subdiagrams opened)."""
    builder = DiagramBuilder()
    systems = list(diagram.GetSystems())
    fused, symbolic = [], {}
    for system in systems:
        reason, symbolic[id(system)] = _fusion_check(system)
        if reason is None:
            fused.append(system)
            result._source_systems.append(system)
        elif _is_python(system):
            result.kept[diagram.paths[id(system)]] = reason
    fusion = _choose_cuts(diagram, fused, symbolic)
    new_of = {}
    for system in systems:  # the systems that are not fused, in their order
        if id(system) in fusion.fused_ids:
            continue
        new = copy_system(system)
        result._source_systems.append(system)
        builder.AddSystem(new)
        new_of[id(system)] = new
        result.copies[id(system)] = new

    # the fused signals something outside the fused laws reads
    consumers = {}  # (id(source), j) -> [sink ports of the new diagram]
    for (sink, i), (source, j) in diagram.connection_map().items():
        if id(source) in fusion.fused_ids and id(sink) not in fusion.fused_ids:
            consumers.setdefault((id(source), int(j)), (source, int(j), []))[2].append(
                new_of[id(sink)].get_input_port(int(i)))
    exported_outputs = {}
    for k in range(diagram.num_output_ports()):
        source, j = diagram.get_output_port_locator(diagram.get_output_port(k).get_index())
        if id(source) in fusion.fused_ids:
            consumers.setdefault((id(source), int(j)), (source, int(j), []))
            exported_outputs[k] = (id(source), int(j))

    ports, exported_sinks = ({}, {}) if not fused else \
        _add_fused_laws(builder, fusion, fused, consumers, result, new_of)
    for key, (source, j, sinks) in consumers.items():
        for sink in sinks:
            builder.Connect(ports[key], sink)
    # wires between systems that are not fused
    for (sink, i), (source, j) in diagram.connection_map().items():
        if id(sink) in fusion.fused_ids or id(source) in fusion.fused_ids:
            continue
        builder.Connect(new_of[id(source)].get_output_port(int(j)),
                        new_of[id(sink)].get_input_port(int(i)))
    for k in range(diagram.num_input_ports()):  # in order: the same port indices
        name = diagram.get_input_port(k).get_name()
        sinks = [new_of[id(sink)].get_input_port(int(i)) for sink, i in
                 diagram.GetInputPortLocators(diagram.get_input_port(k).get_index())
                 if id(sink) not in fusion.fused_ids] + exported_sinks.get(k, [])
        if not sinks:
            raise CompileError(f"exported input {name!r} feeds nothing once compiled")
        index = builder.ExportInput(sinks[0], name)
        for port in sinks[1:]:
            builder.ConnectInput(index, port)
    for k in range(diagram.num_output_ports()):
        name = diagram.get_output_port(k).get_name()
        if k in exported_outputs:
            builder.ExportOutput(ports[exported_outputs[k]], name)
        else:
            source, j = diagram.get_output_port_locator(diagram.get_output_port(k).get_index())
            builder.ExportOutput(new_of[id(source)].get_output_port(int(j)), name)
    new_diagram = builder.Build()
    new_diagram.set_name(diagram.get_name())
    return new_diagram


def _add_fused_laws(builder, fusion: _Fusion, fused: list, consumers: dict,
                    result: CompiledLoop, new_of: dict):
    """Add the SymbolicVectorSystems of the fused laws; return the new output port of each
    consumed fused signal, and the sinks each exported input of the diagram must feed.

    - ``compiled_dynamics``: every fused state; outputs ``x`` and the cuts and consumed
      signals that read only ``t`` and ``x`` (no feedthrough, so its outputs may feed its
      own input);
    - ``compiled_stage_L``: the cuts of level L (they read outside inputs or cuts of lower
      levels), stateless;
    - ``compiled_outputs_n``: the consumed signals reading the same set of inputs.
    """
    stateful = [s for s in fused if s.num_continuous_states()]
    x = _stack(fusion.laws[id(s)].x for s in stateful)
    xdot = _stack(fusion.dynamics(s) for s in stateful)
    consumed = {}  # consumer key -> value, for consumed signals that are not cuts
    provided_by_cut = {}
    for key, (source, j, _) in consumers.items():
        if ("cut", *key) in fusion.cut_sources or key in fusion.cuts:
            provided_by_cut[key] = ("cut", *key)
            fusion.cut_sources[("cut", *key)] = (source, j)
            fusion.variables_for(("cut", *key), source.get_output_port(j).size(),
                                 f"{source.get_name()}_{source.get_output_port(j).get_name()}")
        else:
            consumed[key] = fusion.port_value(source, j)
    cuts = fusion.cut_values()
    keys = list(fusion.inputs)

    def reads(expressions) -> tuple:
        found = _variables(expressions)
        return tuple(k for k in keys if any(found.include(v) for v in fusion.inputs[k]))

    def reads_state(expressions) -> bool:
        found = _variables(expressions)
        return any(found.include(v) for v in x)

    cut_reads = {k: reads(v) for k, v in cuts.items()}
    levels = {}

    def level(k):
        if k not in levels:
            levels[k] = None
            lower = [level(c) for c in cut_reads[k] if c[0] == "cut"]
            levels[k] = 1 + max(lower) if lower else 0
        if levels[k] is None:
            raise CompileError("the fused signals depend on themselves (an algebraic loop)")
        return levels[k]

    core_cuts = [k for k in cuts if not cut_reads[k]]
    stages = {}
    for k in cuts:
        if k not in core_cuts:
            stages.setdefault(level(k), []).append(k)
    groups = {}  # inputs read -> consumed signals
    for key, value in consumed.items():
        groups.setdefault(reads(value), []).append(key)
    state_only = groups.pop((), [])
    readers = [cuts[k] for keys_ in stages.values() for k in keys_] + \
        [consumed[k] for keys_ in groups.values() for k in keys_]
    x_needed = bool(len(x)) and any(reads_state(v) for v in readers)

    providers = {}  # key ("x", a cut, or a consumed signal) -> output port
    feeds = []  # (input block key, sink port), wired once every provider exists

    def add_law(label, state, dynamics, blocks, outputs):
        """One SymbolicVectorSystem reading ``blocks`` and outputting ``outputs`` (a list of
        (key, expressions))."""
        u = _stack([x if b == "x" else fusion.inputs[b] for b in blocks])
        y = _stack([value for _, value in outputs])
        law = builder.AddNamedSystem(label, SymbolicVectorSystem(
            time=fusion.t, state=state, input=u, dynamics=dynamics, output=y))
        result.expressions[label] = (u, state, dynamics, y)
        if len(blocks) == 1:
            feeds.append((blocks[0], law.get_input_port(0)))
        elif blocks:
            sizes = [len(x) if b == "x" else len(fusion.inputs[b]) for b in blocks]
            mux = builder.AddNamedSystem(f"{label}_inputs", Multiplexer(sizes))
            builder.Connect(mux.get_output_port(0), law.get_input_port(0))
            feeds.extend((b, mux.get_input_port(n)) for n, b in enumerate(blocks))
        if len(outputs) == 1:
            providers[outputs[0][0]] = law.get_output_port(0)
        elif outputs:
            demux = builder.AddNamedSystem(f"{label}_outputs", Demultiplexer(
                [len(value) for _, value in outputs]))
            builder.Connect(law.get_output_port(0), demux.get_input_port(0))
            for n, (key, _) in enumerate(outputs):
                providers[key] = demux.get_output_port(n)

    def dummy_state():
        # Drake's SymbolicVectorSystem aborts in CalcTimeDerivatives without a state
        # (drake 1.51-1.58): a stateless law carries one constant (derivative 0), which
        # adds nothing to the integrator's error estimate or its step choice
        return MakeVectorVariable(1, "constant"), _expressions([0.0])

    state, derivative = (x, xdot) if len(x) else dummy_state()
    core_outputs = ([("x", _expressions(x))] if x_needed else []) + \
        [(k, cuts[k]) for k in core_cuts] + [(k, consumed[k]) for k in state_only]
    add_law("compiled_dynamics", state, derivative, list(reads(xdot)), core_outputs)
    core = builder.GetSubsystemByName("compiled_dynamics")
    offset = 0
    for s in fused:  # stateless ones too: each fused system is found here
        result.states[id(s)] = (core, offset)
        offset += s.num_continuous_states()
    for level_ in sorted(stages):
        keys_ = stages[level_]
        values = _stack(cuts[k] for k in keys_)
        blocks = (["x"] if len(x) and reads_state(values) else []) + list(reads(values))
        add_law(f"compiled_stage_{level_}", *dummy_state(), blocks,
                [(k, cuts[k]) for k in keys_])
    for n, (keys_read, keys_) in enumerate(groups.items()):
        values = _stack(consumed[k] for k in keys_)
        blocks = (["x"] if len(x) and reads_state(values) else []) + list(keys_read)
        add_law(f"compiled_outputs_{n}", *dummy_state(), blocks,
                [(k, consumed[k]) for k in keys_])
    exported_sinks = {}
    for block, sink in feeds:
        if block == "x" or block[0] == "cut":
            builder.Connect(providers[block], sink)
        elif block[0] == "exported":
            exported_sinks.setdefault(block[1], []).append(sink)
        else:
            _, source_id, j = block
            builder.Connect(new_of[source_id].get_output_port(j), sink)
    ports = {key: providers[provided_by_cut.get(key, key)] for key in consumers}
    result.fused.extend(s.get_name() for s in fused)
    return ports, exported_sinks


def compile_loop(closed_loop, cache: bool = True) -> CompiledLoop:
    """The compiled copy of ``closed_loop``'s diagram (cached on the ClosedLoop: one compile
    per built loop). Raises :class:`CompileError` if some system cannot be copied."""
    if cache:
        hit = getattr(closed_loop, "_compiled_loop", None)
        if hit is not None:
            return hit
    start = time.perf_counter()
    result = CompiledLoop(diagram=None, source=closed_loop, fused=[], kept={},
                          compile_time_s=0.0)
    result.diagram = _compile_diagram(_FlatView(closed_loop.diagram), result)
    result.compile_time_s = time.perf_counter() - start
    if cache:
        closed_loop._compiled_loop = result
    return result
