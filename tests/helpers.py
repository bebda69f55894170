"""Shared test utilities: scalar types, port fixing, numeric values of any scalar."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Evaluate, Expression

#: The scalar types every system is checked for.
SCALAR_TYPES = (float, AutoDiffXd, Expression)


def as_scalar_type(system, T):
    """The system converted to scalar type T (the system itself for float)."""
    return system if T is float else system.ToScalarType[T]()


def to_float(value):
    """Numeric value of a float, AutoDiffXd or constant Expression (arrays too)."""
    arr = np.atleast_1d(np.asarray(value, dtype=object))
    out = []
    for v in arr.flat:
        if isinstance(v, AutoDiffXd):
            out.append(v.value())
        elif isinstance(v, Expression):
            out.append(float(Evaluate(np.array([[v]]))[0, 0]))
        else:
            out.append(float(v))
    return np.array(out).reshape(arr.shape)


def fix_inputs(system, context, values: dict):
    """Fix the named input ports of ``system`` in ``context`` to numeric values."""
    for name, value in values.items():
        system.GetInputPort(name).FixValue(context, np.atleast_1d(np.asarray(value, float)))


def port_names(system):
    """(input names, output names) of a system."""
    inputs = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    outputs = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    return inputs, outputs


def feedthrough(system, input_name, output_name) -> bool:
    return system.HasDirectFeedthrough(system.GetInputPort(input_name).get_index(),
                                       system.GetOutputPort(output_name).get_index())


def raises_one_line(make, exc, *fragments):
    """``make()`` raises ``exc`` with a one-line message containing every fragment."""
    with pytest.raises(exc) as err:
        make()
    text = str(err.value)
    assert "\n" not in text, text
    for fragment in fragments:
        assert fragment in text, f"{fragment!r} not in {text!r}"
    return text
