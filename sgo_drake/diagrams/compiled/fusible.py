"""Which systems fuse into the compiled laws, and the copy of those that do not.

Part of the compiled backend (:mod:`sgo_drake.diagrams.compiled`).
"""

from __future__ import annotations

from pydrake.systems.framework import PortDataType

#: Drake primitives that are pure continuous laws: fused when their inputs allow it
PURE_PRIMITIVES = frozenset({
    "Adder", "Demultiplexer", "FirstOrderLowPassFilter", "Gain", "Integrator", "MatrixGain",
    "Multiplexer", "PassThrough", "Saturation"})

#: Drake sources whose value (a context parameter) is read at compile time and fused as a
#: constant; a context holding another value refuses the compiled copy
#: (:meth:`~sgo_drake.diagrams.compiled.CompiledLoop.transfer_context`). A law that reads
#: no input skips its input port, and the mux before it, at every evaluation (d2 descent
#: 190 -> 152 ms, FF-PID 35 -> 28 ms, lunar mission 292 -> 276 ms).
CONSTANT_SOURCES = frozenset({"ConstantVectorSource"})


class CompileError(RuntimeError):
    """The diagram cannot be compiled; the message says which system and why."""


def is_python_system(system) -> bool:
    """True if ``system``'s class is not one of pydrake's (a Python LeafSystem)."""
    return type(system).__module__.split(".")[0] != "pydrake"


def why_not_fused(system) -> str | None:
    """None if ``system`` (a leaf) fuses into the compiled laws, else a short reason."""
    return fusion_check(system)[0]


def fusion_check(system) -> tuple:
    """(:func:`why_not_fused`'s reason, the Expression version made to check it or None)."""
    if not is_python_system(system):
        if type(system).__name__ in PURE_PRIMITIVES | CONSTANT_SOURCES:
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
