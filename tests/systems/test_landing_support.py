"""LandingSupport: one-sided spring-damper, never pulls, zero above the ground."""

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd

from sgo_drake.params import SupportParams
from sgo_drake.systems.landing_support import LandingSupport

SUPPORT = SupportParams()
K, C = SUPPORT.k_l, SUPPORT.c_l


def force(T, x2, x2_dot, support=SUPPORT):
    sys_T = as_scalar_type(LandingSupport(support), T)
    context = sys_T.CreateDefaultContext()
    fix_inputs(sys_T, context, dict(x2=x2, x2_dot=x2_dot))
    return to_float(sys_T.GetOutputPort("force").Eval(context))[0]


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_ports_and_feedthrough(T):
    support = as_scalar_type(LandingSupport(SUPPORT), T)
    assert port_names(support) == (["x2", "x2_dot"], ["force"])
    assert support.GetOutputPort("force").size() == 1
    assert feedthrough(support, "x2", "force") and feedthrough(support, "x2_dot", "force")
    assert support.num_continuous_states() == 0


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_force_is_exactly_zero_above_the_ground(T):
    rng = np.random.default_rng(1)
    samples = [(0.0, -3.0), (0.0, 0.0), (0.0, 3.0)]
    samples += [(rng.uniform(0, 1.0), rng.uniform(-5, 5)) for _ in range(5)]
    for x2, x2_dot in samples:
        assert force(T, x2, x2_dot) == 0.0


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_force_never_pulls_while_rebounding(T):
    # In compression, moving up faster than k |x2| / c: the damper would pull.
    rng = np.random.default_rng(2)
    for _ in range(5):
        x2 = rng.uniform(-0.08, -1e-4)
        x2_dot = -K * x2 / C + rng.uniform(0.01, 3.0)
        assert -K * x2 - C * x2_dot < 0
        assert force(T, x2, x2_dot) == 0.0


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_force_is_spring_damper_in_compression(T):
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(8):
        x2, x2_dot = rng.uniform(-0.08, -1e-4), rng.uniform(-3.0, 0.5)
        expected = -K * x2 - C * x2_dot
        f = force(T, x2, x2_dot)
        assert f >= 0.0
        if expected > 0:
            checked += 1
            assert f == pytest.approx(expected, rel=1e-12)
        else:
            assert f == 0.0
    assert checked >= 4


def test_force_is_never_negative_anywhere():
    rng = np.random.default_rng(4)
    support = LandingSupport(SUPPORT)
    for _ in range(200):
        x2, x2_dot = rng.uniform(-0.2, 0.2), rng.uniform(-10, 10)
        assert support.force_from(x2, x2_dot) >= 0.0


def test_autodiff_gradient_in_compression_is_minus_k_and_minus_c():
    support = LandingSupport(SUPPORT).ToScalarType[AutoDiffXd]()
    context = support.CreateDefaultContext()
    support.GetInputPort("x2").FixValue(context, np.array([AutoDiffXd(-0.02, [1.0, 0.0])]))
    support.GetInputPort("x2_dot").FixValue(context, np.array([AutoDiffXd(-1.0, [0.0, 1.0])]))
    f = support.GetOutputPort("force").Eval(context)[0]
    assert f.value() == pytest.approx(K * 0.02 + C * 1.0, rel=1e-12)
    np.testing.assert_allclose(f.derivatives(), [-K, -C], rtol=1e-12)


def test_other_parameters_are_used():
    support = SupportParams(k_l=1000.0, c_l=10.0)
    assert force(float, -0.01, -0.2, support) == pytest.approx(10.0 + 2.0, rel=1e-12)


def test_bad_constructor_argument_names_it():
    with pytest.raises(ValueError, match="support"):
        LandingSupport(support=(15000.0, 1650.0))
    with pytest.raises(ValueError, match="k_l"):
        SupportParams(k_l=-1.0)
