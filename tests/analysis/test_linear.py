"""Linearisation of the descent closed loops: the physics of the linear models.

Hand derivation (reduced plant, paper eq. 7; boundary-layer law eq. 22; PdTDO eq. 15).
Deviations from the descent trajectory, w = omega - omega_ref, true J, c_r; nominal
Jbar, cbar (the controller's and observer's model)::

    tau   = -K_bl w - d_hat + (terms in the reference only)
    J w'  = tau + d - c_r w                          ->  omega' = -(K_bl + c_r)/J w - d_hat/J + d/J
    d_ap  = Jbar omega' + cbar omega + M g r - tau_a  (tau_a: the applied torque)
    d_hat' = -(G/eps_o) (d_hat - d_ap)

so d(d_ap)/d(omega) = -(Jbar/J)(K_bl + c_r) + cbar + K_bl (the omega_dot and tau_applied
paths), d(d_ap)/d(d_hat) = -Jbar/J + 1; with Jbar = J, cbar = c_r both vanish and the
observer pole p_o = G / eps_o decouples.
"""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.analysis.frequency import margins, write_loop_analysis
from sgo_drake.analysis.linear import (DiscreteStateError, LinearizationError, LinearModel,
                                       NoEquilibriumError, NotAnEquilibriumError,
                                       analysis_loop, close_loop,
                                       continuous_state_names, linearize,
                                       linearize_closed_loop,
                                       loop_transfer_model, ofmpc_linear_model, snapshot,
                                       trim)
from sgo_drake.diagrams.descent import build_descent
from sgo_drake.diagrams.plant import build_plant_diagram, set_plant_state, hang_at_1g
from sgo_drake.params import Scenario, SgoParams
from sgo_drake.scenarios import default_run
from sgo_drake.scenarios import linearize as linearize_config
from sgo_drake.systems.motor_drum import MotorDrum
from sgo_drake.systems.of_mpc_controller import (OutputFeedbackMpcController,
                                                 discretise_reduced_model)
from sgo_drake.systems.phase_supervisor import PhaseSupervisor

T_OP = 0.2  # s: after T_p and T_o, before touchdown


def hand_K_bl(d):
    """K_bl = c_p (alpha lam^(1-delta/2) eta^-delta + beta lam^(1+delta/2) eta^delta) + k/eta."""
    c_p = math.pi / (d.delta * d.T_p * math.sqrt(d.alpha * d.beta))
    return (c_p * (d.alpha * d.lam ** (1 - d.delta / 2) * d.eta_bl ** (-d.delta)
                   + d.beta * d.lam ** (1 + d.delta / 2) * d.eta_bl ** d.delta) + d.k / d.eta_bl)


def hand_p_o(o):
    """G / eps_o, G = pi / (2 delta_o T_o) (1/eps_o + eps_o)."""
    return math.pi / (2 * o.delta_o * o.T_o) * (1 / o.eps_o + o.eps_o) / o.eps_o


def rel_close(a, b, rtol):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.max(np.abs(b))
    return np.allclose(a, b, rtol=rtol, atol=rtol * scale * 1e-6)


@pytest.fixture(scope="module")
def params():
    return SgoParams()


@pytest.fixture(scope="module")
def moon():
    return Scenario(target="moon", t_final=1.1)


def test_pdtrc_closed_loop_matrix_matches_hand_derivation(params, moon):
    rig = params.rig
    K, p_o, J, c = hand_K_bl(params.descent), hand_p_o(params.observer), rig.J, rig.c_r
    assert abs((K + c) / J - 815.8) < 0.1 and abs(p_o - 1138.8) < 0.1
    cl = build_descent(params, moon, "pdtrc")
    m = linearize_closed_loop(cl, t=T_OP, inputs=["d"], outputs=["force_error"])
    assert m.state_names == ["motor_drum.x1", "motor_drum.omega", "pdt_observer.d_hat"]
    A = np.array([[0, rig.R, 0], [0, -(K + c) / J, -1 / J], [0, 0, -p_o]])
    B = np.array([[0], [1 / J], [p_o]])
    C = rig.M * rig.R * np.array([[0, -(K + c) / J, -1 / J]])  # F - F_r = M R omega'
    D = np.array([[rig.M * rig.R / J]])
    assert rel_close(m.A, A, 0.01) and rel_close(m.B, B, 0.01)
    assert rel_close(m.C, C, 0.01) and rel_close(m.D, D, 0.01)
    poles = np.sort(m.poles().real)
    assert poles[-1] == pytest.approx(0.0, abs=1e-9)  # x1: the drum position integrates
    assert poles[1] == pytest.approx(-(K + c) / J, rel=0.01)  # ~ -815.8 1/s
    assert poles[0] == pytest.approx(-p_o, rel=0.01)  # ~ -1138.8 1/s
    assert any("inside its boundary layer" in n for n in m.notes)


def test_pdtrc_observer_couples_through_omega_dot_and_tau_applied_under_mismatch(params, moon):
    nominal = dataclasses.replace(params, rig=dataclasses.replace(params.rig, J_m=1.5e-2))
    Jb, J, c = nominal.rig.J, params.rig.J, params.rig.c_r
    assert Jb / J > 1.05
    K, p_o = hand_K_bl(params.descent), hand_p_o(params.observer)
    cl = build_descent(params, moon, "pdtrc", nominal=nominal)  # nominal recovered from it
    m = linearize_closed_loop(cl, t=T_OP, inputs=["d"], outputs=["omega_error"])
    A = np.array([[0, params.rig.R, 0],
                  [0, -(K + c) / J, -1 / J],
                  [0, -p_o * ((Jb / J) * (K + c) - (c + K)), -p_o * Jb / J]])
    B = np.array([[0], [1 / J], [p_o * Jb / J]])
    assert rel_close(m.A, A, 0.01) and rel_close(m.B, B, 0.01)
    assert abs(m.A[2, 1]) > 1e4  # the coupling is real, not rounding


def test_ffpid_closed_loop_is_the_pi_double_pole(params, moon):
    rig = params.rig
    J, c = rig.J, rig.c_r
    p = (hand_K_bl(params.descent) + c) / J
    kp, ki = 2 * J * p - c, J * p * p  # double_pole rule
    cl = build_descent(params, moon, "ffpid")
    m = linearize_closed_loop(cl, t=T_OP, inputs=["d"], outputs=["omega_error"])
    assert m.state_names == ["motor_drum.x1", "motor_drum.omega", "ffpid.q"]
    A = np.array([[0, rig.R, 0], [0, -(kp + c) / J, -ki / J], [0, 1, 0]])
    assert rel_close(m.A, A, 0.01)
    s = np.sort(m.poles().real)
    assert s[0] == pytest.approx(-p, rel=0.01) and s[1] == pytest.approx(-p, rel=0.01)


def test_pdtrc_loop_at_the_torque_is_the_boundary_layer_gain_over_the_plant(params, moon):
    """Applied torque measured on the plant side: d_ap = d exactly, the observer drops out,
    L = K_bl / (J s + c_r); closed-form margins."""
    K, J, c = hand_K_bl(params.descent), params.rig.J, params.rig.c_r
    cl = analysis_loop(build_descent(params, moon, "pdtrc"))
    L = loop_transfer_model(cl, t=T_OP, break_signal="tau")
    w = np.array([1.0, 30.0, 815.0, 1e4])
    assert np.allclose(L.frequency_response(w), K / (J * 1j * w + c), rtol=1e-6)
    m = margins(np.geomspace(1e-1, 1e5, 200), L)
    w_gc = math.sqrt(K * K - c * c) / J
    assert m["gain_crossover_rad_s"] == pytest.approx(w_gc, rel=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(180 - math.degrees(math.atan2(w_gc * J, c)),
                                                  rel=1e-6)
    assert math.isinf(m["gain_margin_db"]) and math.isnan(m["phase_crossover_rad_s"])
    assert m["bandwidth_rad_s"] == pytest.approx(math.sqrt((c + K) ** 2 - 2 * c * c) / J,
                                                 rel=1e-6)


def test_ffpid_loop_keeps_its_anti_windup_path_closed_on_the_plant_side(params, moon):
    """q' = w - (tau_a - tau_c)/(K_i T_t), T_t = K_p/K_i: with tau_a the plant-side torque,
    L = K_p P - K_i / (K_p s + K_i); measured on the controller side, L = (K_p + K_i/s) P."""
    J, c = params.rig.J, params.rig.c_r
    p = (hand_K_bl(params.descent) + c) / J
    kp, ki = 2 * J * p - c, J * p * p
    cl = analysis_loop(build_descent(params, moon, "ffpid"))
    ctx = snapshot(cl, T_OP)
    w = np.array([3.0, 100.0, 1000.0, 5e4])
    s = 1j * w
    P = 1 / (J * s + c)
    plant_side = loop_transfer_model(cl, ctx, "tau")
    assert np.allclose(plant_side.frequency_response(w), kp * P - ki / (kp * s + ki), rtol=1e-6)
    ctrl_side = loop_transfer_model(cl, ctx, "tau", applied_torque="controller")
    assert np.allclose(ctrl_side.frequency_response(w), (kp + ki / s) * P, rtol=1e-6)


@pytest.mark.parametrize("controller", ["pdtrc", "ffpid", "ofmpc"])
def test_input_sensitivity_equals_one_over_one_plus_L(params, moon, controller):
    cl = analysis_loop(build_descent(params, moon, controller))
    ctx = snapshot(cl, T_OP)
    closed = linearize_closed_loop(cl, ctx, inputs=["tau_in"], outputs=["tau"])
    L = loop_transfer_model(cl, ctx, "tau")
    assert closed.dt == L.dt == (params.ofmpc.period if controller == "ofmpc" else 0.0)
    w = np.array([5.0, 200.0, 900.0, 3000.0])
    assert np.allclose(closed.frequency_response(w), 1 / (1 + L.frequency_response(w)),
                       rtol=1e-8)
    # closing the open loop algebraically gives the same poles
    open_model = linearize_closed_loop(cl, ctx, inputs=["tau"], outputs=["tau_return"],
                                       break_signal="tau")
    reclosed = close_loop(open_model, "tau", "tau_return")
    assert np.allclose(np.sort_complex(reclosed.poles()), np.sort_complex(closed.poles()),
                       rtol=1e-6, atol=1e-9)


def test_ofmpc_discrete_closed_loop_poles_follow_the_separation_principle(params, moon):
    law = OutputFeedbackMpcController(params.rig, params.ofmpc,
                                      params.limits).unconstrained_gain()
    a, b = discretise_reduced_model(params.rig, law.period)
    K1, _, K3 = law.K_state[0]
    control = np.linalg.eigvals([[a + b * K1, b * K3], [K1, K3]])  # perfect state
    estimator = np.linalg.eigvals((np.eye(2) - law.L @ law.C) @ law.A)
    m = ofmpc_linear_model(params, moon)
    assert m.dt == law.period
    expected = np.sort_complex(np.concatenate([[1.0], control, estimator]))  # 1: x1
    assert np.allclose(np.sort_complex(m.poles()), expected, atol=1e-9)
    assert np.all(np.abs(m.poles()[np.abs(m.poles() - 1) > 1e-9]) < 1)


def test_sampled_controller_is_refused_with_advice(params, moon):
    sampled = dataclasses.replace(params, sensors=dataclasses.replace(params.sensors,
                                                                      sample_period=1e-4))
    cl = build_descent(sampled, moon, "pdtrc")
    with pytest.raises(DiscreteStateError) as err:
        linearize_closed_loop(cl, cl.create_context(), inputs=["d"], outputs=["force_error"])
    text = str(err.value)
    assert isinstance(err.value, ValueError)
    assert "discrete" in text and "torque_hold" in text and "pdt_observer" in text
    assert "continuous counterpart" in text and "sample_period = 0" in text
    assert "fix the phase on an input" in text


def test_witness_phase_supervisor_is_refused_with_advice(params):
    b = DiagramBuilder()
    drum = b.AddNamedSystem("motor_drum", MotorDrum(params.rig, "reduced"))
    sup = b.AddNamedSystem("phase", PhaseSupervisor(mode="witness"))
    b.Connect(drum.GetOutputPort("x1"), sup.GetInputPort("x2"))
    for name in ("tau_descent", "tau_landing", "pressure_descent", "pressure_landing"):
        src = b.AddSystem(ConstantVectorSource([35.0]))
        b.Connect(src.get_output_port(), sup.GetInputPort(name))
    b.Connect(sup.GetOutputPort("tau"), drum.GetInputPort("tau"))
    for name in ("drum_disturbance", "load_disturbance"):
        src = b.AddSystem(ConstantVectorSource([0.0]))
        b.Connect(src.get_output_port(), drum.GetInputPort(name))
    b.ExportOutput(drum.GetOutputPort("omega"), "omega")
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    with pytest.raises(DiscreteStateError) as err:
        linearize(diagram, ctx, None, "omega", allow_non_equilibrium=True)
    assert "PhaseSupervisor(mode='input')" in str(err.value)
    assert "phase" in str(err.value)


def test_non_equilibrium_without_snapshot_time_says_so(params, moon):
    cl = build_descent(params, moon, "pdtrc")
    ctx = cl.create_context()  # t = 0: at rest, but omega_dot = -a_r / R
    with pytest.raises(NotAnEquilibriumError) as err:
        linearize_closed_loop(cl, ctx, inputs=["d"], outputs=["force_error"])
    text = str(err.value)
    assert "not an equilibrium" in text and "snapshot" in text and "ramps" in text
    assert "motor_drum.omega" in text
    taylor = linearize_closed_loop(cl, ctx, inputs=["d"], outputs=["force_error"],
                                   allow_non_equilibrium=True)
    assert taylor.operating_point["xdot0"][1] == pytest.approx(-moon.a_r / params.rig.R)
    along = linearize_closed_loop(cl, t=T_OP, inputs=["d"], outputs=["force_error"])
    assert np.allclose(taylor.A, along.A, rtol=1e-9, atol=1e-9)  # time-invariant errors


def test_trim_finds_the_hold_torque_and_linearize_uses_it(params):
    diagram, _ = build_plant_diagram(params, "reduced")
    ctx = diagram.CreateDefaultContext()
    for i in range(diagram.num_input_ports()):
        diagram.get_input_port(i).FixValue(ctx, [0.0])
    ctx.SetContinuousState([1.0, 0.3])
    eq = trim(diagram, ctx, free_states=["omega"], free_inputs=["tau"])
    rig = params.rig
    assert diagram.GetInputPort("tau").Eval(eq)[0] == pytest.approx(rig.M * rig.g * rig.r)
    assert eq.get_continuous_state_vector().CopyToVector() == pytest.approx([1.0, 0.0])
    m = linearize(diagram, eq, "tau", "omega")
    assert "Drake Linearize" in m.notes[0]
    assert np.allclose(m.A, [[0, rig.R], [0, -rig.c_r / rig.J]])
    assert np.allclose(m.B, [[0], [1 / rig.J]])


def test_trim_of_the_descent_reports_no_equilibrium(params, moon):
    cl = build_descent(params, moon, "pdtrc")
    with pytest.raises(NoEquilibriumError) as err:
        trim(cl.diagram, cl.create_context())
    assert isinstance(err.value, ValueError)
    assert "no equilibrium" in str(err.value) and "snapshot" in str(err.value)


def test_constant_output_is_refused_instead_of_crashing(params):
    diagram, _ = build_plant_diagram(params, "reduced")
    ctx = diagram.CreateDefaultContext()
    for i in range(diagram.num_input_ports()):
        diagram.get_input_port(i).FixValue(ctx, [0.0])
    with pytest.raises(LinearizationError, match="does not depend"):
        linearize(diagram, ctx, "tau", "F_g", allow_non_equilibrium=True)


def test_state_names_follow_drake_ordering_on_the_full_plant(params):
    diagram, h = build_plant_diagram(params, "full")
    names = continuous_state_names(diagram)
    ctx = diagram.CreateDefaultContext()
    set_plant_state(h, ctx, hang_at_1g(params, 1.0, 3.0))
    x = dict(zip(names, ctx.get_continuous_state_vector().CopyToVector()))
    st = hang_at_1g(params, 1.0, 3.0)
    assert x["motor_drum.x1"] == st.x1 and x["load.x2"] == st.x2
    assert set(names) >= {"motor_drum.omega", "load.x2_dot"}


def test_linear_model_npz_round_trip(tmp_path):
    m = LinearModel([[-1.0, 2.0], [0.0, -3.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.5]],
                    ["a", "b"], ["u"], ["y"], 0.0, ["note"], {"t": 0.1})
    m.to_npz(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as f:
        assert {"A", "B", "C", "D", "state_names", "input_names", "output_names"} <= set(f)
        assert list(f["state_names"]) == ["a", "b"]
    back = LinearModel.from_npz(tmp_path / "m.npz")
    w = np.array([0.3, 3.0])
    assert np.allclose(back.frequency_response(w), m.frequency_response(w))
    assert back.notes == ["note"] and back.operating_point["t"] == pytest.approx(0.1)


@pytest.mark.parametrize("controller", ["pdtrc", "ofmpc"])
def test_linearize_run_writes_models_margins_and_bode(tmp_path, controller):
    import json

    config = dataclasses.replace(default_run("descent-moon"), controller=controller)
    analysis, info = linearize_config(config)
    write_loop_analysis(analysis, tmp_path, info)
    assert {p.name for p in tmp_path.iterdir()} >= {"closed_loop.npz", "loop.npz",
                                                    "margins.json", "bode.png"}
    doc = json.loads((tmp_path / "margins.json").read_text())
    keys = ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s",
            "phase_crossover_rad_s", "peak_sensitivity", "bandwidth_rad_s")
    assert set(keys) <= set(doc)
    loop = LinearModel.from_npz(tmp_path / "loop.npz")
    again = margins(np.geomspace(1e-1, 1e5, 300), loop)
    assert again["gain_crossover_rad_s"] == pytest.approx(doc["gain_crossover_rad_s"], rel=1e-9)
    assert doc["peak_sensitivity"] >= 1.0
    closed = LinearModel.from_npz(tmp_path / "closed_loop.npz")
    assert closed.input_names == ["tau_in", "d", "d_load"]
    assert "force_error" in closed.output_names
    if controller == "ofmpc":
        assert closed.dt == pytest.approx(1e-3) and loop.dt == pytest.approx(1e-3)
        assert doc["phase_crossover_rad_s"] == pytest.approx(math.pi / 1e-3)
    else:
        assert doc["gain_margin_db"] == "inf"  # no phase crossover: infinite
