"""Sampled laws in C++: a Python LeafSystem whose one state is updated periodically,
copied as a discrete ``SymbolicVectorSystem``.

Part of the compiled backend (:mod:`sgo_drake.diagrams.compiled`). The update and the
outputs are the system's own, evaluated on ``Expression`` (``ToSymbolic()``), as for the
fused continuous laws; the copy updates at the same period and offset 0, from the inputs
at the update time, so it samples as the original does.

pydrake cannot list a system's events, so a law opts in with ``sampled_law = True``: it
says its only event is its one periodic discrete update (the sampled PdT observer does).
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, Variable
from pydrake.systems.framework import DiagramBuilder, PortDataType
from pydrake.systems.primitives import Multiplexer, SymbolicVectorSystem, ZeroOrderHold

from sgo_drake.diagrams.compiled.expressions import as_expressions, stack_vectors, variables_of
from sgo_drake.diagrams.compiled.fusible import is_python_system


def sampled_law_check(system) -> str | None:
    """None if ``system`` is a sampled law :func:`sampled_law_copy` can copy, else why not."""
    if not is_python_system(system) or getattr(system, "compiled_backend", True) is False:
        return "not a Python system that allows the compiled backend"
    if getattr(system, "sampled_law", False) is not True:
        return "it does not declare sampled_law (its only event a periodic discrete update)"
    if system.num_continuous_states() or system.num_discrete_state_groups() != 1 or \
            system.num_abstract_states() or system.num_numeric_parameter_groups() or \
            system.num_abstract_parameters():
        return "its state is not one discrete group (or it has parameters)"
    ports = [system.get_input_port(i) for i in range(system.num_input_ports())] + \
        [system.get_output_port(j) for j in range(system.num_output_ports())]
    if any(p.get_data_type() != PortDataType.kVectorValued for p in ports):
        return "it has an abstract-valued port"
    if not system.num_output_ports() or not system.num_input_ports():
        return "it has no input or no output port"
    attribute = system.GetUniquePeriodicDiscreteUpdateAttribute()
    if attribute is None or attribute.offset_sec() != 0.0:
        return "its update is not one periodic discrete update at offset 0"
    if system.GetWitnessFunctions(system.CreateDefaultContext()):
        return "it has witness functions"
    return None


def sampled_law_copy(system):
    """A Diagram equal in ports to ``system`` (a sampled law: :func:`sampled_law_check`),
    or None if it does not convert to Expression.

    ``x[k+1] = f(x[k], u(kh))`` is a ``ZeroOrderHold`` (period h, offset 0: it holds x)
    fed by a C++ law computing ``f`` from the held x and the inputs, and each output
    ``g_j(x, u)`` is a C++ law of its own. A discrete SymbolicVectorSystem would be the direct
    copy, but Drake aborts computing its (empty) time derivatives in a continuous diagram
    (``time_period_ == 0.0`` demanded, drake 1.51-1.58); each law here is a stateless
    SymbolicVectorSystem carrying one constant state, as the fused laws do. None too if
    an input port is read by no law (the copy must keep the original's ports).
    """
    try:
        sym = system.ToSymbolicMaybe()
    except Exception:  # a system may refuse Expression: it stays a Python copy
        return None
    if sym is None:
        return None
    name = system.get_name()
    period = system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec()
    t = Variable("t")
    ctx = sym.CreateDefaultContext()
    ctx.SetTime(Expression(t))
    n = ctx.get_discrete_state(0).size()
    xd = MakeVectorVariable(n, f"{name}_xd")
    ctx.SetDiscreteState(0, as_expressions(xd))
    inputs = []
    for i in range(system.num_input_ports()):
        u = MakeVectorVariable(sym.get_input_port(i).size(), f"{name}_u{i}")
        sym.get_input_port(i).FixValue(ctx, as_expressions(u))
        inputs.append(u)
    with np.errstate(all="ignore"):  # no number is computed: numpy's flags mean nothing
        update = sym.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
        outputs = [np.asarray(sym.get_output_port(j).Eval(ctx), dtype=object).reshape(-1)
                   for j in range(system.num_output_ports())]
    blocks = inputs + [xd]  # what a law may read: each input port, then the held state

    def law(label, values):
        """A stateless C++ law of ``values``, reading only the blocks they read (so that
        Drake's output cache keeps a value that reads the held state alone between
        samples)."""
        found = variables_of(values)
        read = [k for k, block in enumerate(blocks) if any(found.include(v) for v in block)]
        constant = MakeVectorVariable(1, f"{name}_constant")
        system_ = builder.AddNamedSystem(f"{name}_{label}", SymbolicVectorSystem(
            time=t, state=constant, input=stack_vectors([blocks[k] for k in read]),
            dynamics=as_expressions([0.0]), output=as_expressions(values)))
        if len(read) == 1:
            wires.append((read[0], system_.get_input_port(0)))
        elif read:
            gather = builder.AddNamedSystem(f"{name}_{label}_reads",
                                            Multiplexer([len(blocks[k]) for k in read]))
            builder.Connect(gather.get_output_port(0), system_.get_input_port(0))
            wires.extend((k, gather.get_input_port(m)) for m, k in enumerate(read))
        return system_

    builder = DiagramBuilder()
    wires = []  # (block index, sink port)
    hold = builder.AddNamedSystem(f"{name}_state", ZeroOrderHold(period, n))
    builder.Connect(law("update", update).get_output_port(0), hold.get_input_port(0))
    for j, values in enumerate(outputs):
        builder.ExportOutput(law(f"output_{j}", values).get_output_port(0),
                             system.get_output_port(j).get_name())
    sinks = {}
    for k, sink in wires:
        sinks.setdefault(k, []).append(sink)
    for k in range(len(inputs)):  # every input port, in order: the same port indices
        if k not in sinks:
            return None  # an input no law reads: keep the Python copy
        index = builder.ExportInput(sinks[k][0], system.get_input_port(k).get_name())
        for sink in sinks[k][1:]:
            builder.ConnectInput(index, sink)
    for sink in sinks.get(len(inputs), []):
        builder.Connect(hold.get_output_port(0), sink)
    copy = builder.Build()
    copy.set_name(name)
    return copy
