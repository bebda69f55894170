"""The diagram-level Drake workaround of the linearisation, and the Drake behaviour behind it.

Drake's ``Linearize`` crashes the interpreter (SIGSEGV) on an exported output that depends
on neither state nor input; every analysis output vector therefore carries a last *guard*
element (``taps.export_signals``), which ``linearize(..., guarded=True)`` drops. The laws'
side of the same Drake behaviour is ``sgo_drake.scalar.carrying``
(``tests/systems/test_scalar.py``)."""

import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sgo_drake.analysis.linear import LinearizationError, linearize

SCRIPT = textwrap.dedent("""
    import sys
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (ConstantVectorSource, Integrator, Linearize,
                                            Multiplexer)
    builder = DiagramBuilder()
    integrator = builder.AddSystem(Integrator(1))
    builder.ExportInput(integrator.get_input_port(), "u")
    constant = builder.AddSystem(ConstantVectorSource([1.0]))
    if sys.argv[1] == "guarded":  # the constant, then the guard (the state)
        mux = builder.AddSystem(Multiplexer([1, 1]))
        builder.Connect(constant.get_output_port(), mux.get_input_port(0))
        builder.Connect(integrator.get_output_port(), mux.get_input_port(1))
        builder.ExportOutput(mux.get_output_port(), "y")
    else:
        builder.ExportOutput(constant.get_output_port(), "y")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, [0.0])
    print("C =", Linearize(diagram, context).C().tolist())
""")


def _run(mode):
    return subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True,
                          text=True, timeout=120)


def test_drake_linearize_crashes_on_an_output_that_depends_on_nothing():
    """When this test fails, the installed Drake no longer crashes: the guard element
    (``taps.export_signals``, ``linearize(guarded=True)``) can go."""
    bare = _run("bare")
    assert bare.returncode == -signal.SIGSEGV and "C =" not in bare.stdout
    guarded = _run("guarded")
    assert guarded.returncode == 0 and "C = [[0.0], [1.0]]" in guarded.stdout


def _constant_and_guard():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator, Multiplexer

    builder = DiagramBuilder()
    integrator = builder.AddSystem(Integrator(1))
    builder.ExportInput(integrator.get_input_port(), "u")
    constant = builder.AddSystem(ConstantVectorSource([1.0]))
    mux = builder.AddSystem(Multiplexer([1, 1]))
    builder.Connect(constant.get_output_port(), mux.get_input_port(0))
    builder.Connect(integrator.get_output_port(), mux.get_input_port(1))
    builder.ExportOutput(mux.get_output_port(), "y")
    builder.ExportOutput(constant.get_output_port(), "constant")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, [0.0])
    return diagram, context


def test_linearize_drops_the_guard_and_refuses_an_unguarded_constant_output():
    diagram, context = _constant_and_guard()
    model = linearize(diagram, context, "u", "y", output_names=["constant", "guard"],
                      guarded=True)
    assert model.output_names == ["constant"]
    np.testing.assert_array_equal(model.C, [[0.0]])
    np.testing.assert_array_equal(model.D, [[0.0]])
    with pytest.raises(LinearizationError, match="does not depend on the state or the input"):
        linearize(diagram, context, "u", "constant")  # checked before Drake could crash
