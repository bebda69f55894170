"""The landing buffering phase: the closed loop from touchdown (paper Section 3.4, 4.2).

``build_landing`` wires one run that starts AT touchdown (``x1 = x2 = 0``, both moving
down at the touchdown speed ``sqrt(2 a_r h)``, PAM at ``x_p0`` and ``u0``)::

    plant --> [noise] --> measured omega, omega_dot, F_p, x1, x1_dot, x2, x2_dot
    landing controller --> tau command --> [Saturation] --> [ZeroOrderHold] --> plant tau
                       --> pressure command (clipped to [u_min, u_max] by the law)
                           --> [ZeroOrderHold] --> plant pressure_command

The controller is looked up by name in ``LANDING_CONTROLLERS``
(:func:`register_landing_controller` adds one):

- ``pdtrc`` (the paper's): impedance motor law (eqs. 24-26) with ``d_hat`` from the PdT
  observer in its load-cell form, and a PAM law chosen by ``pam_law``: ``pdt`` (the PdT
  sliding-mode law, eqs. 27-29), ``force_tracking`` (inverts f_y for ``F_p = F_s``) or
  ``constant`` (``u0``).
- ``ofmpc``: a linear MPC of the landing (``LandingMpcController``), parameters
  ``params.landing_ofmpc``.
- ``ffpid``: PID on the force error for the PAM plus PD on the PAM slack and the
  feedforward ``r F_p`` for the motor (``LandingPidController``), parameters
  ``params.landing_ffpid`` (``LandingFfPidParams()`` until then).

Torque saturation and the zero-order hold (``sensors.sample_period > 0``) are the shared
wiring's (:func:`~sgo_drake.diagrams.wiring.add_torque_to_rig`); the pressure is clipped
by each PAM law and held like the torque (:func:`~sgo_drake.diagrams.wiring.add_hold`).

The same adders serve :func:`sgo_drake.diagrams.mission.build_mission`, which routes
them through a ``PhaseSupervisor``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.diagrams.controllers import add_observer
from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.registry import LANDING_CONTROLLERS
from sgo_drake.diagrams.plant import PlantState, add_plant
from sgo_drake.diagrams.signals import SignalSet, add_signal_logger, meshcat_view
from sgo_drake.diagrams.taps import NO_TAPS, Taps
from sgo_drake.diagrams.wiring import (TAPS_TYPES, add_hold, add_landing_probes,
                                       add_pressure_to_rig, add_rig_inputs,
                                       add_torque_to_rig, check_builder_args,
                                       check_full_plant, log_measured_signals,
                                       log_plant_signals)
from sgo_drake.params import check_choice, LandingFfPidParams, LandingOfMpcParams
from sgo_drake.params import OperatingPoint, Scenario, SgoParams, operating_point
from sgo_drake.systems.impedance_motor_controller import ImpedanceMotorController
from sgo_drake.systems.landing_mpc_controller import LandingMpcController
from sgo_drake.systems.landing_pid_controller import LandingPidController
from sgo_drake.systems.pdt_landing_pam_controller import (ForceTrackingPamController,
                                                          PdTLandingPamController, static_sag)
from sgo_drake.systems._checks import OPERATING_POINT_HINT, expect_instance

#: PAM laws of the ``pdtrc`` landing controller.
PAM_LAWS = ("pdt", "force_tracking", "constant")

#: Initial states of a landing run (``build_landing(start=...)``).
LANDING_STARTS = ("touchdown", "rest")

#: Tap points of the landing and mission builders: point -> its injection's name.
LANDING_TAP_POINTS = {"d": "d", "d_load": "d_load", "force": "n_force", "tau": "tau_in",
                      "pressure": "u_in"}


# --------------------------------------------------------------------------------------
# The registry.


@dataclass
class LandingControllerInputs:
    """What a landing controller may connect to.

    ``measured`` holds the sensor ports (noisy where noise is on): ``omega``,
    ``omega_dot``, ``F_p``, ``x1``, ``x1_dot``, ``x2``, ``x2_dot``. ``params`` is the
    controller's nominal model; ``operating_point`` the nominal PAM operating point of the
    gravity target (``F_s``, ``u0``, ``K_a``, ``K_b``, ``K_c``). ``observer`` is an
    already-built load-cell PdT observer to reuse (the mission shares one between the
    phases), or None to add one. ``initial_state`` is the rig state at touchdown the
    controller may start from (a landing-only run), or None (a mission: the controller's
    state runs from the start of the descent).
    """

    builder: object
    params: SgoParams
    a_r: float
    operating_point: OperatingPoint
    measured: dict
    sample_period: float = 0.0
    pam_law: str = "pdt"
    observer: object = None
    initial_state: PlantState | None = None


@dataclass
class LandingControllerPorts:
    """What a landing controller gives back to the builder."""

    tau_command: object  # output port, N m, before saturation
    pressure_command: object  # output port, bar, already clipped to [u_min, u_max]
    tau_applied_inputs: list = field(default_factory=list)  # inputs fed the applied torque
    pressure_applied_inputs: list = field(default_factory=list)  # ... the applied pressure
    phase_inputs: list = field(default_factory=list)  # inputs fed the phase (0 or 1)
    logged: dict = field(default_factory=dict)  # extra signals to log, name -> port
    systems: dict = field(default_factory=dict)  # its systems, by role
    holds_output: bool = False  # a discrete controller: the builder adds no zero-order hold
    initializers: list = field(default_factory=list)  # fn(root_context) at initialisation


#: :meth:`~sgo_drake.diagrams.registry.ControllerRegistry.register` of the landing registry.
register_landing_controller = LANDING_CONTROLLERS.register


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


@register_landing_controller("pdtrc")
def add_landing_pdtrc(ci: LandingControllerInputs) -> LandingControllerPorts:
    """Impedance motor law (eq. 26) with the load-cell PdT observer, and the PAM law
    ``ci.pam_law`` (``pdt``: eq. 29)."""
    b = ci.builder
    p = ci.params
    observer = ci.observer
    tau_applied = []
    if observer is None:
        observer = add_load_cell_observer(b, p, ci.measured, ci.sample_period,
                                          name="landing_observer")
        tau_applied.append(observer.GetInputPort("tau_applied"))
    motor = b.AddNamedSystem("impedance", ImpedanceMotorController(p.rig, p.landing))
    _connect_states(b, ci.measured, motor)
    b.Connect(ci.measured["F_p"], motor.GetInputPort("cable_force"))
    b.Connect(observer.GetOutputPort("d_hat"), motor.GetInputPort("d_hat"))
    law, logged = add_pam_law(b, p, ci.operating_point, ci.measured, ci.pam_law)
    logged = dict(logged)
    if ci.observer is None:
        logged["d_hat"] = observer.GetOutputPort("d_hat")
    return LandingControllerPorts(
        tau_command=motor.GetOutputPort("tau"), pressure_command=law.get_output_port(0),
        tau_applied_inputs=tau_applied, logged=logged,
        systems={"observer": observer, "motor_controller": motor, "pam_controller": law})


def _only_own_pam_law(name: str, pam_law: str) -> None:
    if pam_law != "pdt":
        raise ValueError(f"pam_law = {pam_law!r} is invalid for controller {name!r}: the "
                         "baselines command the pressure themselves; pam_law selects the PAM "
                         "law of 'pdtrc' only (leave it at the default 'pdt')")


def landing_ofmpc_params(params) -> LandingOfMpcParams:
    """The landing OF-MPC parameters of ``params``."""
    return params.landing_ofmpc


def landing_ffpid_params(params) -> LandingFfPidParams:
    """The landing FF-PID parameters of ``params``."""
    return params.landing_ffpid


@register_landing_controller("ffpid")
def add_landing_ffpid(ci: LandingControllerInputs) -> LandingControllerPorts:
    """Force PID on the PAM, slack PD plus ``r F_p`` on the motor (no observer).

    The builder feeds the pressure actually commanded to the rig to ``pressure_applied``
    (anti-windup; in a mission ``u0`` before touchdown, so the switch is bumpless).
    """
    _only_own_pam_law("ffpid", ci.pam_law)
    b = ci.builder
    p = ci.params
    controller = b.AddNamedSystem("landing_ffpid", LandingPidController(
        p.rig, p.landing, p.descent, landing_ffpid_params(p), p.limits, ci.operating_point))
    _connect_states(b, ci.measured, controller)
    b.Connect(ci.measured["F_p"], controller.GetInputPort("cable_force"))
    return LandingControllerPorts(
        tau_command=controller.GetOutputPort("tau"),
        pressure_command=controller.GetOutputPort("pressure_command"),
        pressure_applied_inputs=[controller.GetInputPort("pressure_applied")],
        logged={"u_unsaturated": controller.GetOutputPort("pressure_unsaturated")},
        systems={"controller": controller})


@register_landing_controller("ofmpc")
def add_landing_ofmpc(ci: LandingControllerInputs) -> LandingControllerPorts:
    """Landing OF-MPC: observer on x1, omega, x2, F_p and the applied torque and pressure;
    one QP per period once the phase input is 1 (a mission's descent runs its observer
    only). Logs ``d_hat``, ``d_load_hat`` and the QP counters."""
    _only_own_pam_law("ofmpc", ci.pam_law)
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
    mpc = landing_ofmpc_params(p)
    s = p.sensors  # the Kalman filter never assumes a better sensor than the rig has
    mpc = dataclasses.replace(mpc, omega_noise_std=max(mpc.omega_noise_std, s.omega_noise_std),
                              force_noise_std=max(mpc.force_noise_std, s.force_noise_std))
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
    return LandingControllerPorts(
        tau_command=controller.GetOutputPort("tau"),
        pressure_command=controller.GetOutputPort("pressure_command"),
        tau_applied_inputs=[controller.GetInputPort("tau_applied")],
        pressure_applied_inputs=[controller.GetInputPort("pressure_applied")],
        phase_inputs=[controller.GetInputPort("enable")],
        logged=logged, systems={"controller": controller}, holds_output=True)


# --------------------------------------------------------------------------------------
# Shared wiring.


def landing_rest_state(params: SgoParams, a_r: float) -> PlantState:
    """The landing loop's rest point: the load at the static sag ``x2_star = -M a_r / k_l``
    (the support carries ``M a_r``), ``x1 = x2`` (PAM at ``x_p0``, carrying ``F_s`` at
    ``u0``), all at rest; ``tau = r F_s + tau_w`` holds the drum. With the shifted surface
    (R-14) the PdT law's ``s2`` is 0 there and it commands exactly ``u0``."""
    expect_instance("landing_rest_state", "params", params, SgoParams)
    rig = params.rig
    op = operating_point(params, a_r)
    x2_star = static_sag(rig, params.support, a_r)
    return PlantState(x1=x2_star, omega=0.0, x2=x2_star, x2_dot=0.0, u=op.u0,
                      tau=rig.r * op.F_s + rig.drum_weight_torque)


def touchdown_speed(a_r: float, h: float) -> float:
    """sqrt(2 a_r h) [m/s]: the speed of a load released from rest at h under a_r."""
    return math.sqrt(2.0 * a_r * h)


def touchdown_state(params: SgoParams, a_r: float, h: float) -> PlantState:
    """The rig at touchdown after an ideal descent from h: ``x1 = x2 = 0``, both moving down
    at ``sqrt(2 a_r h)``, PAM at ``x_p0`` and ``u0``; ``tau`` the impedance command there
    (``r F_s + (c_r / R) x1_dot + tau_w``, ``d_hat = 0``)."""
    expect_instance("touchdown_state", "params", params, SgoParams)
    rig = params.rig
    op = operating_point(params, a_r)
    v = touchdown_speed(a_r, h)
    tau = rig.r * op.F_s + rig.c_r / rig.R * (-v) + rig.drum_weight_torque
    return PlantState(x1=0.0, omega=-v / rig.R, x2=0.0, x2_dot=-v, u=op.u0, tau=tau)


# --------------------------------------------------------------------------------------
# The builder.


def build_landing(params: SgoParams, scenario: Scenario, controller: str = "pdtrc",
                  plant: str = "full", nominal: SgoParams | None = None,
                  log_period: float = 1e-3, pam_law: str = "pdt", taps: Taps | None = None,
                  start: str | None = None,
                  meshcat=None) -> ClosedLoop:
    """The landing closed loop of the paper's Section 4.2, from touchdown.

    Args:
        params: the true rig (the plant).
        scenario: gravity target, drop height ``h`` (sets the touchdown speed
            ``sqrt(2 a_r h)``), disturbance, time span (``t_final`` from touchdown),
            integrator.
        controller: a name in ``LANDING_CONTROLLERS`` (``pdtrc``, ``ofmpc``, ``ffpid``).
        plant: ``full`` only (the landing needs the PAM and the support).
        nominal: the controllers' model; the true ``params`` if None.
        log_period: sampling period of the logged signals (s).
        meshcat: a pydrake ``Meshcat`` to pose the rig in while simulating (live view,
            ``sgo_drake.visualization``), or None.
        pam_law: PAM law of ``pdtrc``: ``pdt`` (eq. 29), ``force_tracking`` or ``constant``
            (``u0``); the baselines accept only the default.
        taps: analysis taps (:mod:`sgo_drake.diagrams.taps`), or None. Tap points
            (:data:`LANDING_TAP_POINTS`): ``d`` and ``d_load`` (the disturbances),
            ``force`` (the measured load-cell force every controller reads; injection
            ``n_force``), ``tau`` (the torque applied to the rig and fed to the
            ``tau_applied`` inputs; injection ``tau_in``), ``pressure`` (the pressure
            command at the rig and the ``pressure_applied`` inputs; injection ``u_in``).
            Probes: the rig's outputs, ``force_error`` (``F_p - F_s``), ``slack``
            (``x1 - x2``), ``tau``, ``tau_command``, ``u_command`` and the controller's
            logged signals.
        start: ``touchdown`` (:func:`touchdown_state`) or ``rest`` (:func:`landing_rest_state`,
            the static sag where the landing loop is in equilibrium); None: ``rest`` if
            ``scenario.start == "rest"``, else ``touchdown``.

    Returns a :class:`ClosedLoop` (phase ``"landing"``).
    Logged: the rig's signals (``x1`` ... ``u``, ``x_p``), ``tau``, ``tau_command``,
    ``u_command``, ``F_ref`` (= ``F_s``), ``phase`` (1), ``d``, ``d_load`` and the
    controller's extras (``d_hat``; ``s2``, ``u_unsaturated`` for the PdT law).

    Raises TypeError (:class:`~sgo_drake.params.ParameterTypeError`, also a ValueError) for
    a wrong params object, ValueError for a bad choice or a ``sensors.sample_period`` past
    the sampled observer's stability bound (``pdtrc``).
    """
    build_args = dict(params=params, scenario=scenario, controller=controller, plant=plant,
                      nominal=nominal, log_period=log_period, pam_law=pam_law, taps=taps,
                      start=start, meshcat=meshcat)
    check_builder_args("build_landing", params, scenario, nominal, taps, TAPS_TYPES)
    check_choice("controller", controller, sorted(LANDING_CONTROLLERS))
    check_choice("pam_law", pam_law, PAM_LAWS)
    check_full_plant(plant, "landing")
    if scenario.start == "hang":
        raise ValueError("scenario.start = 'hang' is invalid for a landing run: allowed values "
                         "are 'equilibrium' (touchdown after an ideal descent from h) and "
                         "'rest' (at rest on the support at the static sag)")
    if start is None:
        start = "rest" if scenario.start == "rest" else "touchdown"
    check_choice("start", start, LANDING_STARTS)
    nominal = params if nominal is None else nominal
    a_r = scenario.a_r
    op = operating_point(params, a_r)  # raises early if no PAM operating point exists
    op_nominal = operating_point(nominal, a_r)
    period = params.sensors.sample_period
    builder = DiagramBuilder()
    systems: dict = {}
    initializers: list = []
    ph = add_plant(builder, params, plant)
    if start == "rest":
        initial = landing_rest_state(params, a_r)
    else:
        initial = touchdown_state(params, a_r, scenario.h)
    taps = taps or NO_TAPS
    drum_d, load_d, measured = add_rig_inputs(builder, params, scenario, ph, period, systems,
                                              taps)

    ci = LandingControllerInputs(builder=builder, params=nominal, a_r=a_r,
                                 operating_point=op_nominal, measured=measured,
                                 sample_period=period, pam_law=pam_law, observer=None,
                                 initial_state=initial)
    ports = LANDING_CONTROLLERS[controller](ci)
    systems.update(ports.systems)
    initializers.extend(ports.initializers)
    hold = 0.0 if ports.holds_output else period
    tau = add_torque_to_rig(builder, params, ph, ports.tau_command, hold, systems, taps,
                            ports.tau_applied_inputs)
    pressure = add_hold(builder, ports.pressure_command, hold, op.u0, "pressure_hold",
                        systems, initializers)
    pressure = add_pressure_to_rig(builder, ph, pressure, taps, ports.pressure_applied_inputs)

    phase = builder.AddNamedSystem("phase", ConstantVectorSource([1.0]))
    for port in ports.phase_inputs:
        builder.Connect(phase.get_output_port(), port)
    force_ref = builder.AddNamedSystem("force_ref", ConstantVectorSource([op_nominal.F_s]))
    signals = SignalSet()
    log_plant_signals(signals, ph)
    signals.add("F_ref", force_ref.get_output_port())
    signals.add("tau", tau)
    signals.add("tau_command", ports.tau_command)
    signals.add("u_command", pressure)
    signals.add("phase", phase.get_output_port())
    signals.add("d", drum_d)
    signals.add("d_load", load_d)
    log_measured_signals(signals, ph, measured)
    for name, port in ports.logged.items():
        signals.add(name, port)
    logger = add_signal_logger(builder, signals, log_period,
                               on_signals=meshcat_view(meshcat, params, scenario, "landing"))
    add_landing_probes(taps, ph, signals, force_ref.get_output_port())

    diagram = builder.Build()
    diagram.set_name(f"landing_{scenario.target}_{controller}_{plant}"
                     + ("" if taps is NO_TAPS else "_taps"))
    return ClosedLoop(diagram=diagram, params=params, scenario=scenario,
                      controller=controller, plant=ph, logger=logger,
                      signal_names=signals.names, initial_state=initial,
                      systems=systems, phase="landing", initializers=initializers,
                      taps=None if taps is NO_TAPS else taps, nominal=nominal,
                      input_values=taps.initializers(diagram), builder=build_landing,
                      build_args=build_args, operating_point=op_nominal,
                      tap_points=dict(LANDING_TAP_POINTS))
