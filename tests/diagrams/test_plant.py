"""The assembled rig: energy, the rigid-PAM limit, and linearisation at the 1 g hang."""

import dataclasses

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, FirstOrderTaylorApproximation
from scipy.integrate import quad

from sgo_drake.diagrams.plant import (add_plant, build_plant_diagram, descent_equilibrium,
                                      hang_at_1g, set_plant_state)
from sgo_drake.params import PamParams, RigParams, Scenario, SgoParams, operating_point

MOON = Scenario(target="moon").a_r


def _plant_with_constant_inputs(params, variant, tau, u):
    builder = DiagramBuilder()
    h = add_plant(builder, params, variant)
    sources = {"tau": tau, "drum_disturbance": 0.0, "load_disturbance": 0.0}
    if variant == "full":
        sources["pressure_command"] = u
    for name, value in sources.items():
        src = builder.AddSystem(ConstantVectorSource([value]))
        builder.Connect(src.get_output_port(), h.inputs[name])
    return builder.Build(), h


def _energy(params, u, tau, x1, omega, x2, x2_dot):
    """Kinetic + gravity + PAM + support potential energy, less the work of the constant
    torque tau (its potential -tau x1 / R, exact for r = R); zero damping assumed (J)."""
    rig, pam, sup = params.rig, params.pam, params.support
    kinetic = 0.5 * rig.J_L * omega**2 + 0.5 * rig.M * x2_dot**2
    gravity = rig.M * rig.g * x2
    x_p = pam.x_p0 + x1 - x2
    pam_energy = quad(lambda s: max(0.0, pam.force_unclamped(s, 0.0, u)), pam.x_p0, x_p,
                      limit=200)[0]
    support = 0.5 * sup.k_l * min(x2, 0.0)**2
    return kinetic + gravity + pam_energy + support - tau * x1 / rig.R


def _run_drop(params, tau_fraction, h, t_final=2.0, accuracy=1e-8):
    """Constant torque tau_fraction * r M g and pressure u0, from rest at x_p0 and height h:
    the load sinks onto the support and bounces. Returns (u, tau, sampled states)."""
    op = operating_point(params, MOON)
    tau = tau_fraction * params.rig.r * params.rig.M * params.rig.g
    diagram, h_ = _plant_with_constant_inputs(params, "full", tau, op.u0)
    ctx = diagram.CreateDefaultContext()
    set_plant_state(h_, ctx, descent_equilibrium(params, MOON, h))
    sim = Simulator(diagram, ctx)
    integ = sim.get_mutable_integrator()
    integ.set_target_accuracy(accuracy)
    integ.set_maximum_step_size(1e-3)
    states = []
    for t in np.linspace(0, t_final, 201):
        sim.AdvanceTo(t)
        x1, omega = h_.motor_drum.GetMyContextFromRoot(ctx).get_continuous_state_vector() \
            .CopyToVector()
        x2, x2_dot = h_.load.GetMyContextFromRoot(ctx).get_continuous_state_vector() \
            .CopyToVector()
        states.append((x1, omega, x2, x2_dot))
    return op.u0, tau, np.array(states)


def _undamped(params):
    return dataclasses.replace(
        params, rig=dataclasses.replace(params.rig, c_r=0.0),
        pam=dataclasses.replace(params.pam, b11=0.0, b12=0.0, b21=0.0, b22=0.0),
        support=dataclasses.replace(params.support, c_l=0.0))


def test_energy_is_conserved_without_damping_or_input_power():
    params = _undamped(SgoParams())
    # with no torque the drum spins free and the PAM leaves its fit's range after ~0.1 s
    u, tau, states = _run_drop(params, 0.0, h=0.0, t_final=0.1)
    assert tau == 0.0
    assert states[:, 2].min() < -0.01  # the load compressed the support
    E = np.array([_energy(params, u, tau, *s) for s in states])
    assert np.max(np.abs(E - E[0])) < 1e-6 * params.rig.M * params.rig.g * 0.1


def test_energy_balance_with_constant_torque_over_2s():
    params = _undamped(SgoParams())
    u, tau, states = _run_drop(params, 0.9, h=0.05)
    assert states[:, 2].min() < -0.005  # contact with the support happened
    x_p = params.pam.x_p0 + states[:, 0] - states[:, 2]
    assert params.pam.valid_length_min < x_p.min() and x_p.max() < params.pam.valid_length_max
    E = np.array([_energy(params, u, tau, *s) for s in states])
    scale = params.rig.M * params.rig.g * 0.05
    assert np.max(np.abs(E - E[0])) < 1e-5 * scale


def test_energy_decreases_with_damping():
    params = SgoParams()
    u, tau, states = _run_drop(params, 0.9, h=0.05, t_final=1.0)
    E = np.array([_energy(params, u, tau, *s) for s in states])
    assert np.all(np.diff(E) < 1e-9 * abs(E[0]) + 1e-9)  # never gains energy
    kinetic = 0.5 * params.rig.J_L * states[:, 1]**2 + 0.5 * params.rig.M * states[:, 3]**2
    assert E[0] - E[-1] > 0.9 * kinetic.max()  # the impact energy was dissipated
    assert kinetic[-1] < 1e-3 * kinetic.max()  # and the rig has come to rest


def test_reduced_model_is_the_stiff_pam_limit():
    """eq. (7) against the two-DOF rig with a very stiff, well damped PAM (same torque)."""
    rig = RigParams()
    K = 2.0e7  # N/m
    F0 = rig.M * rig.g
    x_p0 = 0.25
    mu = rig.J_L / (rig.r * rig.R) * rig.M / (rig.J_L / (rig.r * rig.R) + rig.M)
    stiff = PamParams(f1=F0 - K * x_p0, f2=0.0, k11=K, k12=0.0, k21=0.0, k22=0.0,
                      b11=2 * 0.7 * np.sqrt(K * mu), b12=0.0, x_p0=x_p0)
    params = SgoParams(rig=rig, pam=stiff)
    tau = 0.8 * rig.M * rig.g * rig.r  # the load accelerates downwards
    omegas = {}
    for variant in ("reduced", "full"):
        diagram, h = _plant_with_constant_inputs(params, variant, tau, 0.0)
        ctx = diagram.CreateDefaultContext()
        set_plant_state(h, ctx, descent_equilibrium(SgoParams(), MOON, 1.0))
        sim = Simulator(diagram, ctx)
        sim.get_mutable_integrator().set_target_accuracy(1e-8)
        sim.get_mutable_integrator().set_maximum_step_size(1e-4)
        out = []
        for t in np.linspace(0, 0.5, 51):
            sim.AdvanceTo(t)
            out.append(h.motor_drum.GetMyContextFromRoot(ctx).get_continuous_state_vector()[1])
        omegas[variant] = np.array(out)
    scale = np.max(np.abs(omegas["reduced"]))
    assert scale > 1.0  # it really moved
    assert np.max(np.abs(omegas["full"] - omegas["reduced"])) < 0.01 * scale


def test_linearize_at_1g_hang_gives_two_mass_mode():
    params = SgoParams()
    op = operating_point(params, MOON)
    diagram, h = build_plant_diagram(params, "full")
    ctx = diagram.CreateDefaultContext()
    hang = hang_at_1g(params, 1.0, op.u0)
    set_plant_state(h, ctx, hang)
    for name, value in {"tau": hang.tau, "pressure_command": hang.u, "drum_disturbance": 0.0,
                        "load_disturbance": 0.0}.items():
        diagram.GetInputPort(name).FixValue(ctx, [value])
    # an equilibrium: zero derivatives
    np.testing.assert_allclose(diagram.EvalTimeDerivatives(ctx).CopyToVector(), 0, atol=1e-9)
    lin = FirstOrderTaylorApproximation(diagram, ctx)
    eig = np.linalg.eigvals(lin.A())
    mode = eig[np.abs(eig.imag) > 1e-6]
    assert mode.size == 2

    # hand derivation: drum side of reflected mass J_L / (r R) against the load M,
    # coupled by the PAM's K_a and K_b at the hang length
    rig, pam = params.rig, params.pam
    x_p = pam.x_p0 + hang.x1 - hang.x2
    K_a = (pam.k11 + pam.k12 * hang.u) + 2 * (pam.k21 + pam.k22 * hang.u) * x_p
    K_b = pam.b11 + pam.b12 * hang.u
    m1, m2 = rig.J_L / (rig.r * rig.R), rig.M
    mu = m1 * m2 / (m1 + m2)
    expected = np.roots([mu, K_b, K_a])
    got = np.sort_complex(mode)
    np.testing.assert_allclose(np.sort_complex(expected), got, rtol=0.01)
