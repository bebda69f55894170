"""The descent closed loop: plant, disturbances, sensors, a controller, and logging.

``build_descent`` wires one run of the paper's descent phase (Section 4.1)::

    DescentReference --> controller --> [Saturation] --> [ZeroOrderHold] --> tau --> plant
    plant --> [noise] --> measured omega, F_p --> controller (and its observer)
    plant omega_dot, or FilteredDerivative(measured omega) --> observer

The controller is a kind of :mod:`sgo_drake.diagrams.registry` (by name, or its config). The full plant holds the
PAM at the constant pressure u0 throughout the descent. The shared pieces (disturbances,
sensors, torque path) are :mod:`sgo_drake.diagrams.wiring`'s.
"""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.diagrams.controllers import ControllerInputs, add_controller, controller_config
from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.plant import add_plant, descent_equilibrium, hang_at_1g
from sgo_drake.diagrams.signals import SignalSet, add_signal_logger, meshcat_view
from sgo_drake.diagrams.taps import NO_TAPS, Taps
from sgo_drake.diagrams.wiring import (TAPS_TYPES, add_rig_inputs, add_torque_to_rig,
                                       check_builder_args, check_not_resting)
from sgo_drake.params import Scenario, SgoParams, operating_point
from sgo_drake.systems.descent_reference import DescentReference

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
    build_args = dict(params=params, scenario=scenario, controller=controller, plant=plant,
                      nominal=nominal, log_period=log_period, taps=taps, meshcat=meshcat)
    check_builder_args("build_descent", params, scenario, nominal, taps, TAPS_TYPES)
    config = controller_config("descent", controller)
    check_not_resting(scenario, "descent")
    nominal = params if nominal is None else nominal
    a_r = scenario.a_r
    op = operating_point(params, a_r)  # raises early if no PAM operating point exists
    period = params.sensors.sample_period
    builder = DiagramBuilder()
    systems: dict = {}
    ph = add_plant(builder, params, plant)
    taps = taps or NO_TAPS
    drum_d, load_d, measured = add_rig_inputs(builder, params, scenario, ph, period, systems,
                                              taps, speed_tap=True)
    if plant == "full":
        pressure = builder.AddNamedSystem("pressure_u0", ConstantVectorSource([op.u0]))
        builder.Connect(pressure.get_output_port(), ph.inputs["pressure_command"])

    ref = builder.AddNamedSystem("reference", DescentReference(nominal.rig, a_r))
    reference = {name: ref.GetOutputPort(name)
                 for name in ("omega_ref", "omega_ref_dot", "force_ref")}
    ci = ControllerInputs(builder=builder, params=nominal, a_r=a_r, measured=measured,
                          operating_point=operating_point(nominal, a_r), reference=reference,
                          sample_period=period)
    ports = add_controller(config, ci)
    systems.update(ports.systems)
    hold = 0.0 if ports.holds_output else period
    tau = add_torque_to_rig(builder, params, ph, ports.tau_command, hold, systems, taps,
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
    signals.add("d", drum_d)
    signals.add("d_load", load_d)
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

    diagram = builder.Build()
    diagram.set_name(f"descent_{scenario.target}_{config.name}_{plant}"
                     + ("" if taps is NO_TAPS else "_taps"))
    if scenario.start == "hang":  # released from a static 1 g hang at u0
        initial = hang_at_1g(params, scenario.h, op.u0)
    else:
        initial = descent_equilibrium(params, a_r, scenario.h)
    return ClosedLoop(diagram=diagram, params=params, scenario=scenario, controller=config.name,
                      plant=ph, logger=logger, signal_names=signals.names,
                      initial_state=initial, systems=systems, nominal=nominal,
                      taps=None if taps is NO_TAPS else taps,
                      input_values=taps.initializers(diagram), builder=build_descent,
                      build_args=build_args, operating_point=ci.operating_point,
                      tap_points=dict(DESCENT_TAP_POINTS), controllers={"descent": config})
