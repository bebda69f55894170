"""The compiled diagram: :func:`compile_loop` builds it, :class:`CompiledLoop` maps the
source loop's systems, states and contexts to it.

Part of the compiled backend (:mod:`sgo_drake.diagrams.compiled`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (Demultiplexer, Multiplexer, SymbolicVectorSystem,
                                        VectorLogSink)

from sgo_drake.diagrams.compiled.expressions import (as_expressions, expanded_if_smaller,
                                                     stack_vectors, variables_of)
from sgo_drake.diagrams.compiled.flat_view import FlatView
from sgo_drake.diagrams.compiled.fusible import (CONSTANT_SOURCES, CompileError, copy_system,
                                                 fusion_check, is_python_system)
from sgo_drake.diagrams.compiled.fusion import Fusion, choose_cuts
from sgo_drake.diagrams.compiled.sampled import sampled_law_check, sampled_law_copy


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
    #: sampled Python laws copied as discrete SymbolicVectorSystems (``sampled.py``)
    sampled: list = field(default_factory=list)
    #: id(fused constant source) -> (the source, its value as compiled)
    #: (``fusible.CONSTANT_SOURCES``)
    constants: dict = field(default_factory=dict)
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
        for constant, compiled_value in self.constants.values():
            value = constant.get_source_value(
                constant.GetMyContextFromRoot(source_context)).CopyToVector()
            if not np.array_equal(value, compiled_value):
                raise CompileError(
                    f"the value of source {constant.get_name()!r} in the context "
                    f"({value.tolist()}) is not the one compiled ({compiled_value.tolist()}): "
                    "the compiled laws hold it as a constant")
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


def _compile_diagram(diagram: FlatView, result: CompiledLoop):
    """The flat compiled copy of ``diagram`` (the source's leaves, subdiagrams opened)."""
    builder = DiagramBuilder()
    systems = list(diagram.GetSystems())
    fused, symbolic = [], {}
    for system in systems:
        reason, symbolic[id(system)] = fusion_check(system)
        if reason is None:
            fused.append(system)
            result._source_systems.append(system)
            if type(system).__name__ in CONSTANT_SOURCES:  # the context must outlive the read
                default = system.CreateDefaultContext()
                result.constants[id(system)] = (
                    system, system.get_source_value(default).CopyToVector())
        elif is_python_system(system):
            result.kept[diagram.paths[id(system)]] = reason
    fusion = choose_cuts(diagram, fused, symbolic)
    new_of = {}
    for system in systems:  # the systems that are not fused, in their order
        if id(system) in fusion.fused_ids:
            continue
        new = sampled_law_copy(system) if sampled_law_check(system) is None else None
        if new is None:
            new = copy_system(system)
        else:  # a sampled law, now in C++
            result.kept.pop(diagram.paths[id(system)], None)
            result.sampled.append(diagram.paths[id(system)])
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


def _add_fused_laws(builder, fusion: Fusion, fused: list, consumers: dict,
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
    x = stack_vectors(fusion.laws[id(s)].x for s in stateful)
    xdot = stack_vectors(fusion.dynamics(s) for s in stateful)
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
        found = variables_of(expressions)
        return tuple(k for k in keys if any(found.include(v) for v in fusion.inputs[k]))

    def reads_state(expressions) -> bool:
        found = variables_of(expressions)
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
        u = stack_vectors([x if b == "x" else fusion.inputs[b] for b in blocks])
        y = expanded_if_smaller(stack_vectors([value for _, value in outputs]))
        dynamics = expanded_if_smaller(dynamics)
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
        return MakeVectorVariable(1, "constant"), as_expressions([0.0])

    state, derivative = (x, xdot) if len(x) else dummy_state()
    # no cut, and only loggers read the fused signals: the dynamics system outputs them
    # itself (its output is then evaluated only when the logger publishes), one
    # SymbolicVectorSystem fewer with its constant state and input mux, so fewer caches
    # for each state change to invalidate (d2 descent 108 -> 95 ms, FF-PID 19.7 -> 16.7)
    only_logged = not cuts and bool(consumed) and all(
        sinks and all(isinstance(sink.get_system(), VectorLogSink) for sink in sinks)
        for _, _, sinks in consumers.values())
    if only_logged:
        core_outputs = [(k, consumed[k]) for k in consumed]
        core_reads = reads(stack_vectors([xdot] + [value for _, value in core_outputs]))
        groups = {}
    else:
        core_outputs = ([("x", as_expressions(x))] if x_needed else []) + \
            [(k, cuts[k]) for k in core_cuts] + [(k, consumed[k]) for k in state_only]
        core_reads = reads(xdot)
    add_law("compiled_dynamics", state, derivative, list(core_reads), core_outputs)
    core = builder.GetSubsystemByName("compiled_dynamics")
    offset = 0
    for s in fused:  # stateless ones too: each fused system is found here
        result.states[id(s)] = (core, offset)
        offset += s.num_continuous_states()
    for level_ in sorted(stages):
        keys_ = stages[level_]
        values = stack_vectors(cuts[k] for k in keys_)
        blocks = (["x"] if len(x) and reads_state(values) else []) + list(reads(values))
        add_law(f"compiled_stage_{level_}", *dummy_state(), blocks,
                [(k, cuts[k]) for k in keys_])
    for n, (keys_read, keys_) in enumerate(groups.items()):
        values = stack_vectors(consumed[k] for k in keys_)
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
    result.diagram = _compile_diagram(FlatView(closed_loop.diagram), result)
    result.compile_time_s = time.perf_counter() - start
    if cache:
        closed_loop._compiled_loop = result
    return result
