"""The landing buffering phase: the closed loop from touchdown (paper Section 3.4, 4.2).

``build_landing`` wires one run that starts AT touchdown (``x1 = x2 = 0``, both moving
down at the touchdown speed ``sqrt(2 a_r h)``, PAM at ``x_p0`` and ``u0``)::

    plant --> [noise] --> measured omega, omega_dot, F_p, x1, x1_dot, x2, x2_dot
    landing controller --> tau command --> [Saturation] --> [ZeroOrderHold] --> plant tau
                       --> pressure command (clipped to [u_min, u_max] by the law)
                           --> [ZeroOrderHold] --> plant pressure_command

The controller is a landing kind, given by name or as its config: ``pdtrc`` (the
paper's: impedance motor law, eqs. 24-26, and the PAM law ``pam_law``), ``ofmpc`` or
``ffpid`` (``landing_controllers.py``); declaring a
:class:`~sgo_drake.diagrams.registry.ControllerConfig` adds one.

Torque saturation and the zero-order hold (``sensors.sample_period > 0``) are the shared
wiring's (:func:`~sgo_drake.diagrams.wiring.add_torque_to_rig`); the pressure is clipped
by each PAM law and held like the torque (:func:`~sgo_drake.diagrams.wiring.add_hold`).

The same kinds serve :func:`sgo_drake.diagrams.mission.build_mission`, which routes
them through a ``PhaseSupervisor``.
"""

from __future__ import annotations

import math

from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.diagrams.controllers import controller_config
from sgo_drake.diagrams.landing_controllers import PAM_LAWS
from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.plant import PlantState
from sgo_drake.diagrams.signals import SignalSet, add_signal_logger, meshcat_view
from sgo_drake.diagrams.taps import Taps
from sgo_drake.diagrams.wiring import (TAPS_TYPES, add_hold, add_landing_probes,
                                       add_pressure_to_rig, add_torque_to_rig,
                                       check_builder_args, check_full_plant,
                                       log_measured_signals, log_plant_signals, start_loop)
from sgo_drake.params import Scenario, SgoParams, check_choice, operating_point
from sgo_drake.systems.pdt_landing_pam_controller import static_sag
from sgo_drake.systems.checks import expect_instance

#: Initial states of a landing run (``build_landing(start=...)``).
LANDING_STARTS = ("touchdown", "rest")

#: Tap points of the landing and mission builders: point -> its injection's name.
LANDING_TAP_POINTS = {"d": "d", "d_load": "d_load", "force": "n_force", "tau": "tau_in",
                      "pressure": "u_in"}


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
        controller: a name in ``LANDING_CONTROLLERS`` (``pdtrc``, ``ofmpc``, ``ffpid``), or
            a landing :class:`~sgo_drake.diagrams.registry.ControllerConfig`
            (``LandingPdtrc(pam_law=...)``).
        plant: ``full`` only (the landing needs the PAM and the support).
        nominal: the controllers' model; the true ``params`` if None.
        log_period: sampling period of the logged signals (s).
        meshcat: a pydrake ``Meshcat`` to pose the rig in while simulating (live view,
            ``sgo_drake.visualization``), or None.
        pam_law: PAM law of ``pdtrc``: ``pdt`` (eq. 29), ``force_tracking`` or ``constant``
            (``u0``); the baselines accept only the default (so does a config given as
            ``controller``, which carries its own).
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
    build_args = dict(locals())  # first: the arguments as given (ClosedLoop.rebuild)
    check_builder_args("build_landing", params, scenario, nominal, taps, TAPS_TYPES)
    check_choice("pam_law", pam_law, PAM_LAWS)
    config = controller_config("landing", controller,
                               pam_law=None if pam_law == "pdt" else pam_law)
    check_full_plant(plant, "landing")
    if scenario.start == "hang":
        raise ValueError("scenario.start = 'hang' is invalid for a landing run: allowed values "
                         "are 'equilibrium' (touchdown after an ideal descent from h) and "
                         "'rest' (at rest on the support at the static sag)")
    if start is None:
        start = "rest" if scenario.start == "rest" else "touchdown"
    check_choice("start", start, LANDING_STARTS)
    parts = start_loop(params, scenario, nominal, plant, taps)
    builder, ph, taps, op = parts.builder, parts.ph, parts.taps, parts.op
    if start == "rest":
        initial = landing_rest_state(params, scenario.a_r)
    else:
        initial = touchdown_state(params, scenario.a_r, scenario.h)

    ports = parts.add_controller(config, initial_state=initial)
    hold = 0.0 if ports.holds_output else parts.period
    tau = add_torque_to_rig(builder, params, ph, ports.tau_command, hold, parts.systems, taps,
                            ports.fed("tau_applied"))
    pressure = add_hold(builder, ports.pressure_command, hold, op.u0, "pressure_hold",
                        parts.systems, parts.initializers)
    pressure = add_pressure_to_rig(builder, ph, pressure, taps, ports.fed("pressure_applied"))

    phase = builder.AddNamedSystem("phase", ConstantVectorSource([1.0]))
    for port in ports.fed("phase"):
        builder.Connect(phase.get_output_port(), port)
    force_ref = builder.AddNamedSystem("force_ref",
                                       ConstantVectorSource([parts.op_nominal.F_s]))
    signals = SignalSet()
    log_plant_signals(signals, ph)
    signals.add("F_ref", force_ref.get_output_port())
    signals.add("tau", tau)
    signals.add("tau_command", ports.tau_command)
    signals.add("u_command", pressure)
    signals.add("phase", phase.get_output_port())
    signals.add("d", parts.drum_d)
    signals.add("d_load", parts.load_d)
    log_measured_signals(signals, ph, parts.measured)
    for name, port in ports.logged.items():
        signals.add(name, port)
    logger = add_signal_logger(builder, signals, log_period,
                               on_signals=meshcat_view(meshcat, params, scenario, "landing"))
    add_landing_probes(taps, ph, signals, force_ref.get_output_port())
    return parts.closed_loop(f"landing_{scenario.target}_{config.name}_{plant}", logger,
                             signals, initial, "landing", build_landing, build_args,
                             LANDING_TAP_POINTS, {"landing": config})
