"""SuspendedLoad: M x2_ddot = F_p + F_g - M g + d_load (paper eq. 9)."""

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, feedthrough, fix_inputs, port_names, to_float

from sgo_drake.params import RigParams
from sgo_drake.systems.suspended_load import SuspendedLoad

RIG = RigParams()
INPUTS = ["cable_force", "support_force", "load_disturbance"]
OUTPUTS = ["state", "x2", "x2_dot", "x2_ddot"]


def evaluate(system, T, state, F_p, F_g, d):
    sys_T = as_scalar_type(system, T)
    context = sys_T.CreateDefaultContext()
    context.SetContinuousState(np.asarray(state, float))
    fix_inputs(sys_T, context, dict(cable_force=F_p, support_force=F_g, load_disturbance=d))
    outs = {n: to_float(sys_T.GetOutputPort(n).Eval(context)) for n in OUTPUTS}
    deriv = to_float(sys_T.EvalTimeDerivatives(context).CopyToVector())
    return outs, deriv


def test_ports_sizes_and_state():
    load = SuspendedLoad(RIG)
    assert port_names(load) == (INPUTS, OUTPUTS)
    for name in INPUTS:
        assert load.GetInputPort(name).size() == 1
    assert [load.GetOutputPort(n).size() for n in OUTPUTS] == [2, 1, 1, 1]
    context = load.CreateDefaultContext()
    assert context.get_continuous_state().num_q() == 1
    assert context.get_continuous_state().num_v() == 1
    assert context.get_continuous_state().num_z() == 0


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_only_the_acceleration_has_feedthrough(T):
    load = as_scalar_type(SuspendedLoad(RIG), T)
    for name in INPUTS:
        assert feedthrough(load, name, "x2_ddot")
        for out in ["state", "x2", "x2_dot"]:
            assert not feedthrough(load, name, out)


@pytest.mark.parametrize("rig", [RIG, RigParams(m_s=5.0, g=9.81)], ids=["default", "m_s"])
@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_derivatives_and_outputs_equal_eq9(rig, T):
    rng = np.random.default_rng(9)
    load = SuspendedLoad(rig)
    M = rig.m_l + rig.m_s
    for _ in range(5):
        state = rng.uniform([-0.1, -3.0], [1.0, 3.0])
        F_p, F_g, d = rng.uniform(0, 800), rng.uniform(0, 2000), rng.uniform(-20, 20)
        outs, deriv = evaluate(load, T, state, F_p, F_g, d)
        x2_ddot = (F_p + F_g - M * rig.g + d) / M
        np.testing.assert_allclose(deriv, [state[1], x2_ddot], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(outs["state"], state, rtol=0, atol=0)
        assert outs["x2"][0] == state[0] and outs["x2_dot"][0] == state[1]
        assert outs["x2_ddot"][0] == pytest.approx(x2_ddot, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("rig", [RIG, RigParams(m_s=5.0)], ids=["default", "m_s"])
def test_load_is_in_equilibrium_when_the_cable_carries_its_weight(rig):
    load = SuspendedLoad(rig)
    M = rig.m_l + rig.m_s
    _, deriv = evaluate(load, float, [0.3, 0.0], M * rig.g, 0.0, 0.0)
    assert deriv == pytest.approx([0.0, 0.0], abs=1e-12)
    # 1 N more lifts it at 1/M m/s^2
    _, deriv = evaluate(load, float, [0.3, 0.0], M * rig.g + 1.0, 0.0, 0.0)
    assert deriv[1] == pytest.approx(1.0 / M, rel=1e-9)


def test_free_fall_without_forces():
    _, deriv = evaluate(SuspendedLoad(RIG), float, [1.0, -0.5], 0.0, 0.0, 0.0)
    assert deriv == pytest.approx([-0.5, -RIG.g], rel=1e-14)


def test_bad_constructor_argument_names_it():
    with pytest.raises(ValueError, match="rig"):
        SuspendedLoad(rig=45.0)
