"""The paper's baselines (Section 4) as descent controller kinds: ``ffpid`` and ``ofmpc``.

Declared in the registry (``registry.py``) on import; ``controllers.py`` imports this
module, which imports only the registry. Their parameters are ``params.ffpid`` and
``params.ofmpc``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from sgo_drake.diagrams.registry import ControllerConfig, ControllerInputs, ControllerPorts
from sgo_drake.systems.ff_pid_controller import FeedforwardPidController
from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController


def ofmpc_run_params(params):
    """``params.ofmpc`` as the loop runs it: the Kalman filter's speed noise at least
    ``params.sensors.omega_noise_std`` (it never assumes a better sensor than the rig's)."""
    mpc = params.ofmpc
    if params.sensors.omega_noise_std > mpc.omega_noise_std:
        mpc = dataclasses.replace(mpc, omega_noise_std=params.sensors.omega_noise_std)
    return mpc


def _connect_reference(ci: ControllerInputs, controller) -> None:
    for name, source in (("omega", ci.measured["omega"]),
                         ("omega_ref", ci.reference["omega_ref"]),
                         ("omega_ref_dot", ci.reference["omega_ref_dot"])):
        ci.builder.Connect(source, controller.GetInputPort(name))


@dataclass(frozen=True)
class DescentFfPid(ControllerConfig, phase="descent", name="ffpid"):
    """Feedforward PID (no observer); anti-windup from the applied torque."""

    def add(self, ci: ControllerInputs) -> ControllerPorts:
        p = ci.params
        controller = ci.builder.AddNamedSystem(
            "ffpid", FeedforwardPidController(p.rig, p.descent, p.ffpid, p.observer,
                                              p.limits, saturate=False))
        _connect_reference(ci, controller)
        return ControllerPorts(
            tau_command=controller.GetOutputPort("tau"),
            feeds={"tau_applied": [controller.GetInputPort("tau_applied")]},
            logged={"tau_feedforward": controller.GetOutputPort("tau_feedforward")},
            systems={"controller": controller})


@dataclass(frozen=True)
class DescentOfMpc(ControllerConfig, phase="descent", name="ofmpc"):
    """Output-feedback MPC: observer on the measured omega and the applied torque, one QP
    per period. The Kalman filter's speed noise is at least ``sensors.omega_noise_std``.
    Logs ``d_hat`` and the QP counters ``qp_failures``, ``qp_slow_solves``, ``qp_solve_time``.
    Its parameters: :func:`ofmpc_run_params`.
    """

    def add(self, ci: ControllerInputs) -> ControllerPorts:
        rig = ci.params.rig
        mpc = ofmpc_run_params(ci.params)
        # the command before the first update: the descent equilibrium torque
        # (omega_dot = -a_r/R), clipped to the limits (which a test may set tight)
        lim = ci.params.limits
        tau0 = rig.J * (-ci.a_r / rig.R) + rig.M * rig.g * rig.r + rig.drum_weight_torque
        tau0 = min(max(tau0, lim.tau_min), lim.tau_max)
        controller = ci.builder.AddNamedSystem(
            "ofmpc", OutputFeedbackMpcController(rig, mpc, lim,
                                                 initial_omega=0.0, initial_torque=tau0))
        _connect_reference(ci, controller)
        logged = {name: controller.GetOutputPort(name)
                  for name in ("d_hat", "qp_failures", "qp_slow_solves", "qp_solve_time")}
        return ControllerPorts(
            tau_command=controller.GetOutputPort("tau"),
            feeds={"tau_applied": [controller.GetInputPort("tau_applied")]},
            logged=logged, systems={"controller": controller}, holds_output=True)
