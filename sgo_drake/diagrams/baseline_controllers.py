"""The paper's baselines (Section 4) as descent controllers: ``ffpid`` and ``ofmpc``.

Registered in ``DESCENT_CONTROLLERS`` (``registry.py``) on import; ``controllers.py``
imports this module, which imports only the registry. Their parameters are
``params.ffpid`` and ``params.ofmpc``.
"""

from __future__ import annotations

import dataclasses

from sgo_drake.params import FfPidParams, OfMpcParams
from sgo_drake.diagrams.registry import DESCENT_CONTROLLERS, ControllerInputs, ControllerPorts
from sgo_drake.systems.ff_pid_controller import FeedforwardPidController
from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController


def ffpid_params(params) -> FfPidParams:
    """The FF-PID parameters of ``params``."""
    return params.ffpid


def ofmpc_params(params) -> OfMpcParams:
    """The OF-MPC parameters of ``params``."""
    return params.ofmpc


@DESCENT_CONTROLLERS.register("ffpid")
def add_ffpid(ci: ControllerInputs) -> ControllerPorts:
    """Feedforward PID (no observer); anti-windup from the applied torque."""
    b = ci.builder
    p = ci.params
    controller = b.AddNamedSystem(
        "ffpid", FeedforwardPidController(p.rig, p.descent, ffpid_params(p), p.observer,
                                          p.limits, saturate=False))
    b.Connect(ci.measured["omega"], controller.GetInputPort("omega"))
    b.Connect(ci.reference["omega_ref"], controller.GetInputPort("omega_ref"))
    b.Connect(ci.reference["omega_ref_dot"], controller.GetInputPort("omega_ref_dot"))
    return ControllerPorts(
        tau_command=controller.GetOutputPort("tau"),
        tau_applied_inputs=[controller.GetInputPort("tau_applied")],
        logged={"tau_feedforward": controller.GetOutputPort("tau_feedforward")},
        systems={"controller": controller})


@DESCENT_CONTROLLERS.register("ofmpc")
def add_ofmpc(ci: ControllerInputs) -> ControllerPorts:
    """Output-feedback MPC: observer on the measured omega and the applied torque, one QP
    per period. The Kalman filter's speed noise is at least ``sensors.omega_noise_std``.
    Logs ``d_hat`` and the QP counters ``qp_failures``, ``qp_slow_solves``, ``qp_solve_time``.
    """
    b = ci.builder
    rig = ci.params.rig
    mpc = ofmpc_params(ci.params)
    sensor_noise = ci.params.sensors.omega_noise_std
    if sensor_noise > mpc.omega_noise_std:  # the Kalman filter never assumes a better sensor
        mpc = dataclasses.replace(mpc, omega_noise_std=sensor_noise)
    # the command before the first update: the descent equilibrium torque (omega_dot = -a_r/R)
    # (clipped to the limits, which a test may set tight)
    lim = ci.params.limits
    tau0 = rig.J * (-ci.a_r / rig.R) + rig.M * rig.g * rig.r + rig.drum_weight_torque
    tau0 = min(max(tau0, lim.tau_min), lim.tau_max)
    controller = b.AddNamedSystem(
        "ofmpc", OutputFeedbackMpcController(rig, mpc, lim,
                                             initial_omega=0.0, initial_torque=tau0))
    b.Connect(ci.measured["omega"], controller.GetInputPort("omega"))
    b.Connect(ci.reference["omega_ref"], controller.GetInputPort("omega_ref"))
    b.Connect(ci.reference["omega_ref_dot"], controller.GetInputPort("omega_ref_dot"))
    logged = {name: controller.GetOutputPort(name)
              for name in ("d_hat", "qp_failures", "qp_slow_solves", "qp_solve_time")}
    return ControllerPorts(
        tau_command=controller.GetOutputPort("tau"),
        tau_applied_inputs=[controller.GetInputPort("tau_applied")],
        logged=logged,
        systems={"controller": controller},
        holds_output=True)
