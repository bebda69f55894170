"""The landing controller kinds (paper Section 3.4; the baselines of Section 4.2).

- ``pdtrc`` (:class:`LandingPdtrc`, the paper's): impedance motor law (eqs. 24-26) with
  ``d_hat`` from the PdT observer in its load-cell form, and a PAM law chosen by
  ``pam_law``: ``pdt`` (the PdT sliding-mode law, eqs. 27-29), ``force_tracking`` (inverts
  f_y for ``F_p = F_s``) or ``constant`` (``u0``).
- ``ofmpc`` (:class:`LandingOfMpc`): a linear MPC of the landing
  (``LandingMpcController``), parameters ``params.landing_ofmpc``.
- ``ffpid`` (:class:`LandingFfPid`): PID on the force error for the PAM plus PD on the
  PAM slack and the feedforward ``r F_p`` for the motor (``LandingPidController``),
  parameters ``params.landing_ffpid``.

Declared in the registry (``registry.py``) on import; ``controllers.py`` imports this
module. Each PAM law clips its pressure to ``[u_min, u_max]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.diagrams.registry import ControllerConfig, ControllerInputs, ControllerPorts
from sgo_drake.diagrams.wiring import add_observer
from sgo_drake.params import OperatingPoint, SgoParams, check_choice
from sgo_drake.systems.checks import OPERATING_POINT_HINT, expect_instance
from sgo_drake.systems.impedance_motor_controller import ImpedanceMotorController
from sgo_drake.systems.landing_mpc_controller import LandingMpcController
from sgo_drake.systems.landing_pid_controller import LandingPidController
from sgo_drake.systems.pdt_landing_pam_controller import (ForceTrackingPamController,
                                                          PdTLandingPamController)

#: PAM laws of the ``pdtrc`` landing controller.
PAM_LAWS = ("pdt", "force_tracking", "constant")



def add_load_cell_observer(builder, params: SgoParams, measured: dict, sample_period: float,
                           name: str = "pdt_observer"):
    """The PdT observer (eq. 15) in its load-cell form, wired to the measurements.

    Its ``tau_applied`` input is left for the builder (the applied torque). Raises
    ValueError if ``sample_period`` (``sensors.sample_period``) is past the sampled
    observer's stability bound.
    """
    expect_instance("add_load_cell_observer", "params", params, SgoParams)
    return add_observer(builder, params, measured, sample_period, "load_cell", name)


def _connect_states(builder, measured: dict, system) -> None:
    for name in ("x1", "x1_dot", "x2", "x2_dot"):
        builder.Connect(measured[name], system.GetInputPort(name))


def add_pam_law(builder, params: SgoParams, op: OperatingPoint, measured: dict, pam_law: str,
                name: str = "pam_law"):
    """The PAM pressure law ``pam_law`` (one of :data:`PAM_LAWS`). Returns (system, logged)."""
    expect_instance("add_pam_law", "params", params, SgoParams)
    expect_instance("add_pam_law", "op", op, OperatingPoint, hint=OPERATING_POINT_HINT)
    if pam_law == "pdt":
        law = builder.AddNamedSystem(name, PdTLandingPamController(
            params.rig, params.landing, params.support, params.limits, op,
            boundary_layer=params.landing.boundary_layer))
        _connect_states(builder, measured, law)
        logged = {"s2": law.GetOutputPort("sliding_variable"),
                  "u_unsaturated": law.GetOutputPort("pressure_unsaturated")}
        return law, logged
    if pam_law == "force_tracking":
        law = builder.AddNamedSystem(name, ForceTrackingPamController(
            params.pam, params.limits, op.F_s))
        _connect_states(builder, measured, law)
        return law, {}
    if pam_law == "constant":
        u0 = min(max(op.u0, params.limits.u_min), params.limits.u_max)
        return builder.AddNamedSystem(name, ConstantVectorSource([u0])), {}
    raise ValueError(f"pam_law = {pam_law!r} is invalid: allowed values are "
                     f"{', '.join(PAM_LAWS)}")


@dataclass(frozen=True)
class LandingPdtrc(ControllerConfig, phase="landing", name="pdtrc"):
    """Impedance motor law (eq. 26) with the load-cell PdT observer (its own, or the shared
    one of a mission), and the PAM law ``pam_law`` (``pdt``: eq. 29)."""

    pam_law: str = "pdt"
    shares_observer = True

    def __post_init__(self):
        check_choice("pam_law", self.pam_law, PAM_LAWS)

    def add(self, ci: ControllerInputs) -> ControllerPorts:
        b = ci.builder
        p = ci.params
        observer = ci.observer
        feeds = {}
        if observer is None:
            observer = add_load_cell_observer(b, p, ci.measured, ci.sample_period,
                                              name="landing_observer")
            feeds = {"tau_applied": [observer.GetInputPort("tau_applied")]}
        motor = b.AddNamedSystem("impedance", ImpedanceMotorController(p.rig, p.landing))
        _connect_states(b, ci.measured, motor)
        b.Connect(ci.measured["F_p"], motor.GetInputPort("cable_force"))
        b.Connect(observer.GetOutputPort("d_hat"), motor.GetInputPort("d_hat"))
        law, logged = add_pam_law(b, p, ci.operating_point, ci.measured, self.pam_law)
        logged = dict(logged)
        if ci.observer is None:
            logged["d_hat"] = observer.GetOutputPort("d_hat")
        return ControllerPorts(
            tau_command=motor.GetOutputPort("tau"), pressure_command=law.get_output_port(0),
            feeds=feeds, logged=logged,
            systems={"observer": observer, "motor_controller": motor, "pam_controller": law})


@dataclass(frozen=True)
class LandingFfPid(ControllerConfig, phase="landing", name="ffpid"):
    """Force PID on the PAM, slack PD plus ``r F_p`` on the motor (no observer).

    The builder feeds the pressure actually commanded to the rig to ``pressure_applied``
    (anti-windup; in a mission ``u0`` before touchdown, so the switch is bumpless).
    """

    def add(self, ci: ControllerInputs) -> ControllerPorts:
        p = ci.params
        controller = ci.builder.AddNamedSystem("landing_ffpid", LandingPidController(
            p.rig, p.landing, p.descent, p.landing_ffpid, p.limits, ci.operating_point))
        _connect_states(ci.builder, ci.measured, controller)
        ci.builder.Connect(ci.measured["F_p"], controller.GetInputPort("cable_force"))
        return ControllerPorts(
            tau_command=controller.GetOutputPort("tau"),
            pressure_command=controller.GetOutputPort("pressure_command"),
            feeds={"pressure_applied": [controller.GetInputPort("pressure_applied")]},
            logged={"u_unsaturated": controller.GetOutputPort("pressure_unsaturated")},
            systems={"controller": controller})


@dataclass(frozen=True)
class LandingOfMpc(ControllerConfig, phase="landing", name="ofmpc"):
    """Landing OF-MPC: observer on x1, omega, x2, F_p and the applied torque and pressure;
    one QP per period once the phase input is 1 (a mission's descent runs its observer
    only). Logs ``d_hat``, ``d_load_hat`` and the QP counters."""

    def add(self, ci: ControllerInputs) -> ControllerPorts:
        b = ci.builder
        p = ci.params
        lim = p.limits
        rig = p.rig
        op = ci.operating_point
        if ci.initial_state is not None:
            tau0 = ci.initial_state.tau
        else:
            tau0 = rig.r * op.F_s + rig.drum_weight_torque
        tau0 = min(max(tau0, lim.tau_min), lim.tau_max)
        u0 = min(max(op.u0, lim.u_min), lim.u_max)
        s = p.sensors  # the Kalman filter never assumes a better sensor than the rig has
        mpc = dataclasses.replace(
            p.landing_ofmpc, omega_noise_std=max(p.landing_ofmpc.omega_noise_std,
                                                 s.omega_noise_std),
            force_noise_std=max(p.landing_ofmpc.force_noise_std, s.force_noise_std))
        controller = b.AddNamedSystem("landing_ofmpc", LandingMpcController(
            rig, p.support, mpc, lim, op, initial_torque=tau0,
            initial_pressure=u0, gated=True,
            pressure_time_constant=p.pam.pressure_time_constant))
        for name in ("x1", "omega", "x2"):
            b.Connect(ci.measured[name], controller.GetInputPort(name))
        b.Connect(ci.measured["F_p"], controller.GetInputPort("cable_force"))
        logged = {name: controller.GetOutputPort(name)
                  for name in ("d_hat", "d_load_hat", "qp_failures", "qp_slow_solves",
                               "qp_solve_time")}
        return ControllerPorts(
            tau_command=controller.GetOutputPort("tau"),
            pressure_command=controller.GetOutputPort("pressure_command"),
            feeds={"tau_applied": [controller.GetInputPort("tau_applied")],
                   "pressure_applied": [controller.GetInputPort("pressure_applied")],
                   "phase": [controller.GetInputPort("enable")]},
            logged=logged, systems={"controller": controller}, holds_output=True)
