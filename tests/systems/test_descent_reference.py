"""DescentReference: omega_ref = -a_r t / R, omega_ref_dot = -a_r / R, F_r = M (g - a_r)."""

import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, port_names, to_float

from sgo_drake.params import GRAVITY_TARGETS, RigParams
from sgo_drake.systems.descent_reference import DescentReference

RIG = RigParams()


def test_is_a_source_with_three_scalar_outputs_and_no_state():
    ref = DescentReference(RIG, RIG.g / 6)
    inputs, outputs = port_names(ref)
    assert inputs == []
    assert outputs == ["omega_ref", "omega_ref_dot", "force_ref"]
    for i in range(ref.num_output_ports()):
        assert ref.get_output_port(i).size() == 1
    context = ref.CreateDefaultContext()
    assert context.num_total_states() == 0


@pytest.mark.parametrize("T", SCALAR_TYPES)
@pytest.mark.parametrize("target", sorted(GRAVITY_TARGETS))
def test_outputs_are_the_descending_reference_of_time(T, target):
    a_r = GRAVITY_TARGETS[target] * RIG.g
    ref = as_scalar_type(DescentReference(RIG, a_r), T)
    context = ref.CreateDefaultContext()
    rng = np.random.default_rng(7)
    for t in rng.uniform(0.0, 2.0, size=5):
        context.SetTime(t)
        omega_ref = to_float(ref.GetOutputPort("omega_ref").Eval(context))[0]
        omega_ref_dot = to_float(ref.GetOutputPort("omega_ref_dot").Eval(context))[0]
        force_ref = to_float(ref.GetOutputPort("force_ref").Eval(context))[0]
        assert omega_ref == pytest.approx(-a_r * t / RIG.R, rel=1e-14)
        assert omega_ref < 0  # a descent unwinds the drum (hoisting is positive)
        assert omega_ref_dot == pytest.approx(-a_r / RIG.R, rel=1e-14)
        assert force_ref == pytest.approx(RIG.M * (RIG.g - a_r), rel=1e-14)


def test_moon_force_is_the_papers_367_5_newton():
    ref = DescentReference(RIG, RIG.g / 6)
    context = ref.CreateDefaultContext()
    assert ref.GetOutputPort("force_ref").Eval(context)[0] == pytest.approx(367.5, abs=1e-9)
    assert ref.GetOutputPort("omega_ref").Eval(context)[0] == 0.0  # starts at rest


def test_scalar_conversion_keeps_a_r():
    ref = DescentReference(RIG, 2.5)
    for T in SCALAR_TYPES[1:]:
        assert as_scalar_type(ref, T).a_r == 2.5


@pytest.mark.parametrize("a_r", [0.0, -1.0, RIG.g, 12.0, math.nan, math.inf])
def test_a_r_outside_zero_to_g_is_rejected_by_name(a_r):
    with pytest.raises(ValueError, match="a_r"):
        DescentReference(RIG, a_r)
