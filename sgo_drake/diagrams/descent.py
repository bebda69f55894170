"""The descent closed loop: plant, disturbances, sensors, a controller, and logging.

``build_descent`` wires one run of the paper's descent phase (Section 4.1)::

    DescentReference --> controller --> [Saturation] --> [ZeroOrderHold] --> tau --> plant
    plant --> [noise] --> measured omega, F_p --> controller (and its observer)
    plant omega_dot, or FilteredDerivative(measured omega) --> observer

The controller is a descent kind (:mod:`sgo_drake.diagrams.registry`), by name or config.
The full plant holds the PAM at the constant pressure u0 throughout the descent. The
shared pieces (start, disturbances, sensors, torque path) are
:mod:`sgo_drake.diagrams.wiring`'s.
"""

from __future__ import annotations

from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.diagrams.controllers import controller_config
from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.plant import descent_equilibrium, hang_at_1g
from sgo_drake.diagrams.signals import SignalSet, add_signal_logger, meshcat_view
from sgo_drake.diagrams.taps import Taps
from sgo_drake.diagrams.wiring import (TAPS_TYPES, add_torque_to_rig, check_builder_args,
                                       check_not_resting, start_loop)
from sgo_drake.params import Scenario, SgoParams

#: Tap points of the descent builder: point -> its injection's name.
DESCENT_TAP_POINTS = {"d": "d", "d_load": "d_load", "force": "n_force", "omega": "n_omega",
                      "tau": "tau_in"}


def build_descent(params: SgoParams, scenario: Scenario, controller: str = "pdtrc",
                  plant: str = "reduced", nominal: SgoParams | None = None,
                  log_period: float = 1e-3, taps: Taps | None = None,
                  meshcat=None) -> ClosedLoop:
    """The descent closed loop of the paper's Section 4.1.

    Args:
        params: the true rig (the plant).
        scenario: gravity target, drop height, disturbance, time span, integrator.
        controller: a name in ``DESCENT_CONTROLLERS`` (``pdtrc``, and the baselines), or a
            descent :class:`~sgo_drake.diagrams.registry.ControllerConfig`.
        plant: ``reduced`` (paper eq. 7) or ``full`` (the two-DOF rig).
        nominal: the controllers' model; the true ``params`` if None.
        log_period: sampling period of the logged signals (s).
        taps: analysis taps (:mod:`sgo_drake.diagrams.taps`), or None. Tap points
            (:data:`DESCENT_TAP_POINTS`): ``d`` and ``d_load`` (the disturbances),
            ``force`` (the measured load-cell force; injection ``n_force``), ``omega``
            (the measured drum speed every controller, observer and the acceleration
            filter read; injection ``n_omega``; cut there, ``omega_return`` is the rig's
            speed), ``tau`` (the torque at the rig after saturation and hold; injection
            ``tau_in``; the ``tau_applied`` inputs measure the side ``taps.applied_torque``
            names). Probes: the logged signals, ``omega_error``, ``velocity_error``,
            ``force_error`` (against the reference) and the cut's ``<point>_return``.
        meshcat: a pydrake ``Meshcat`` to pose the rig in while simulating (live view,
            ``sgo_drake.visualization``), or None.

    Raises TypeError (:class:`~sgo_drake.params.ParameterTypeError`, also a ValueError) for
    a wrong params object, ValueError for a bad choice or a ``sensors.sample_period`` past
    the sampled observer's stability bound (``pdtrc``;
    :func:`~sgo_drake.systems.pdt_observer.max_sample_period`).
    """
    build_args = dict(locals())  # first: the arguments as given (ClosedLoop.rebuild)
    check_builder_args("build_descent", params, scenario, nominal, taps, TAPS_TYPES)
    config = controller_config("descent", controller)
    check_not_resting(scenario, "descent")
    parts = start_loop(params, scenario, nominal, plant, taps, speed_tap=True)
    builder, ph, measured, taps = parts.builder, parts.ph, parts.measured, parts.taps
    if plant == "full":
        pressure = builder.AddNamedSystem("pressure_u0", ConstantVectorSource([parts.op.u0]))
        builder.Connect(pressure.get_output_port(), ph.inputs["pressure_command"])

    reference = parts.add_descent_reference()
    ports = parts.add_controller(config, reference=reference)
    hold = 0.0 if ports.holds_output else parts.period
    tau = add_torque_to_rig(builder, params, ph, ports.tau_command, hold, parts.systems, taps,
                            ports.fed("tau_applied"))

    signals = SignalSet()
    for name in ("x1", "x1_dot", "omega", "omega_dot", "x2", "x2_dot", "F_p", "F_g"):
        signals.add(name, ph.outputs[name])
    if "u" in ph.outputs:
        signals.add("u", ph.outputs["u"])
    signals.add("omega_ref", reference["omega_ref"])
    signals.add("F_ref", reference["force_ref"])
    signals.add("tau", tau)
    signals.add("tau_command", ports.tau_command)
    signals.add("d", parts.drum_d)
    signals.add("d_load", parts.load_d)
    if measured["omega"] is not ph.outputs["omega"]:
        signals.add("omega_meas", measured["omega"])
    if measured["omega_dot"] is not ph.outputs["omega_dot"]:
        signals.add("omega_dot_meas", measured["omega_dot"])
    for name, port in ports.logged.items():
        signals.add(name, port)
    logger = add_signal_logger(builder, signals, log_period,
                               on_signals=meshcat_view(meshcat, params, scenario, "descent"))
    for name, port in signals.ports.items():
        taps.probe(name, port)
    taps.probe_descent_errors(ph.outputs, reference, params.rig.R)
    taps.finish(ph.outputs["omega"])

    if scenario.start == "hang":  # released from a static 1 g hang at u0
        initial = hang_at_1g(params, scenario.h, parts.op.u0)
    else:
        initial = descent_equilibrium(params, scenario.a_r, scenario.h)
    return parts.closed_loop(f"descent_{scenario.target}_{config.name}_{plant}", logger,
                             signals, initial, "descent", build_descent, build_args,
                             DESCENT_TAP_POINTS, {"descent": config})
