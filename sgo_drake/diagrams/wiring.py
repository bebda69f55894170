"""The wiring every closed-loop builder shares: one place for each path into and out of
the rig.

=========================  ==============================================================
the disturbances           :func:`add_disturbances` (drum torque d1 / d2, load force)
the sensors                :func:`add_sensors` (noise, the tap on the measured speed, the
                           filtered acceleration)
the rig's inputs           :func:`add_rig_inputs` (disturbances into the rig through their
                           taps, the measurements, the load-cell tap)
the torque path            :func:`add_torque_to_rig` (:func:`add_torque_path`:
                           saturation, zero-order hold; the tap; the applied-torque inputs)
the PAM (pressure) path    :func:`add_hold` (the held pressure command) and
                           :func:`add_pressure_to_rig` (the tap, the applied-pressure inputs)
the PdT observer           :func:`add_observer` (either form, for every controller kind)
a loop's start             :func:`start_loop` (the builder, the rig and its inputs, the
                           operating points) and :meth:`LoopParts.add_controller`
=========================  ==============================================================

The plant itself is :func:`sgo_drake.diagrams.plant.add_plant`; each controller is wired
by its kind's ``add`` (``sgo_drake.diagrams.controllers`` lists them all), called through
:func:`sgo_drake.diagrams.registry.add_controller`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydrake.common import RandomDistribution
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Adder, ConstantVectorSource, Gain, RandomSource,
                                        Saturation, ZeroOrderHold)

from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.plant import PlantHandles, PlantState, add_plant
from sgo_drake.diagrams.registry import (ControllerConfig, ControllerInputs, ControllerPorts,
                                         add_controller)
from sgo_drake.diagrams.signals import SignalSet
from sgo_drake.diagrams.taps import NO_TAPS, Taps
from sgo_drake.params import OperatingPoint, Scenario, SgoParams, operating_point
from sgo_drake.systems.checks import expect_instance
from sgo_drake.systems.descent_reference import DescentReference
from sgo_drake.systems.disturbances import DrumTorqueDisturbance, IrregularForceDisturbance
from sgo_drake.systems.pdt_observer import PdTDisturbanceObserver, check_sample_period
from sgo_drake.systems.sensors import FilteredDerivative

#: What the builders accept as ``taps`` (besides None).
TAPS_TYPES = (Taps, type(NO_TAPS))


def check_builder_args(owner: str, params, scenario, nominal=None, taps=None,
                       taps_type=None) -> None:
    """TypeError naming ``owner`` and the argument unless ``params`` is an SgoParams,
    ``scenario`` a Scenario, ``nominal`` None or an SgoParams (and ``taps`` None or a
    ``taps_type``)."""
    expect_instance(owner, "params", params, SgoParams)
    expect_instance(owner, "scenario", scenario, Scenario)
    expect_instance(owner, "nominal", nominal, SgoParams, optional=True)
    if taps_type is not None:
        expect_instance(owner, "taps", taps, taps_type, optional=True, expected="Taps")


def _noisy(builder, name, port, std, period, size=1):
    """``port`` plus white Gaussian noise of ``std`` held for ``period``; ``port`` if std = 0."""
    if std <= 0:
        return port
    noise = builder.AddNamedSystem(f"{name}_noise", RandomSource(
        RandomDistribution.kGaussian, size, period))
    gain = builder.AddNamedSystem(f"{name}_noise_gain", Gain(std, size))
    adder = builder.AddNamedSystem(f"{name}_meas", Adder(2, size))
    builder.Connect(noise.get_output_port(), gain.get_input_port())
    builder.Connect(port, adder.get_input_port(0))
    builder.Connect(gain.get_output_port(), adder.get_input_port(1))
    return adder.get_output_port()


def check_not_resting(scenario: Scenario, what: str) -> None:
    """Refuse ``scenario.start = 'rest'`` (the landing's rest on the support) for a run that
    starts with the descent."""
    expect_instance("check_not_resting", "scenario", scenario, Scenario)
    if scenario.start == "rest":
        raise ValueError(f"scenario.start = 'rest' is invalid for a {what} run: allowed values "
                         "are 'equilibrium' and 'hang' ('rest', on the support at the static "
                         "sag, is a landing start)")


def add_disturbances(builder, scenario: Scenario, t_final: float):
    """Drum-torque (d1, d2) and load-force (irregular) disturbance sources."""
    expect_instance("add_disturbances", "scenario", scenario, Scenario)
    dist = scenario.disturbance
    drum_kind = dist.kind if dist.kind in ("d1", "d2") else "none"
    drum = builder.AddNamedSystem("drum_disturbance", DrumTorqueDisturbance(drum_kind, dist.scale))
    if dist.kind == "irregular":
        load = builder.AddNamedSystem("load_disturbance", IrregularForceDisturbance(
            peak=dist.irregular_peak, bandwidth_hz=dist.irregular_bandwidth,
            seed=dist.irregular_seed, duration=max(t_final, 1.0)))
        load_port = load.GetOutputPort("disturbance")
    else:
        load = builder.AddNamedSystem("load_disturbance", ConstantVectorSource([0.0]))
        load_port = load.get_output_port()
    return drum.GetOutputPort("disturbance"), load_port


def add_sensors(builder, params: SgoParams, plant: PlantHandles, period: float, systems: dict,
                speed_taps=NO_TAPS):
    """Measured signals (noise, filtered acceleration) as a name -> port dict. The measured
    speed passes the tap point ``omega`` of ``speed_taps`` (injection ``n_omega``) before
    the controllers and the acceleration filter read it."""
    expect_instance("add_sensors", "params", params, SgoParams)
    s = params.sensors
    noise_period = period if period > 0 else 1e-3
    measured = dict(plant.outputs)
    measured["omega"] = speed_taps.route("omega", _noisy(
        builder, "omega", plant.outputs["omega"], s.omega_noise_std, noise_period), "n_omega")
    measured["F_p"] = _noisy(builder, "force", plant.outputs["F_p"], s.force_noise_std,
                             noise_period)
    if s.acceleration_source == "filtered":
        deriv = builder.AddNamedSystem("acceleration_filter",
                                       FilteredDerivative(s.derivative_time_constant))
        builder.Connect(measured["omega"], deriv.GetInputPort("signal"))
        measured["omega_dot"] = deriv.GetOutputPort("derivative")
        systems["acceleration_filter"] = deriv
    return measured


def add_torque_path(builder, params: SgoParams, tau_command, period: float, systems: dict):
    """Controller torque -> saturation (if on) -> zero-order hold (if period > 0)."""
    expect_instance("add_torque_path", "params", params, SgoParams)
    tau = tau_command
    if params.sensors.saturate_torque:
        sat = builder.AddNamedSystem("torque_saturation", Saturation(
            [params.limits.tau_min], [params.limits.tau_max]))
        builder.Connect(tau, sat.get_input_port())
        tau = sat.get_output_port()
        systems["torque_saturation"] = sat
    if period > 0:
        zoh = builder.AddNamedSystem("torque_hold", ZeroOrderHold(period, 1))
        builder.Connect(tau, zoh.get_input_port())
        tau = zoh.get_output_port()
        systems["torque_hold"] = zoh
    return tau


def add_torque_to_rig(builder, params: SgoParams, ph: PlantHandles, tau_command,
                      period: float, systems: dict, taps, applied_inputs) -> object:
    """The torque path into the rig: :func:`add_torque_path`, the tap point ``tau``
    (injection ``tau_in``), the rig's ``tau`` input, and every ``tau_applied`` input of
    ``applied_inputs`` on the side the taps name (the rig's by default). Returns the
    torque at the rig."""
    tau_controller = add_torque_path(builder, params, tau_command, period, systems)
    tau = taps.route("tau", tau_controller, "tau_in")
    builder.Connect(tau, ph.inputs["tau"])
    for port in applied_inputs:
        builder.Connect(taps.applied(tau, tau_controller), port)
    return tau


def add_pressure_to_rig(builder, ph: PlantHandles, pressure_command, taps,
                        applied_inputs) -> object:
    """The PAM path into the rig: the (held) pressure command through the tap point
    ``pressure`` (injection ``u_in``) into the rig's ``pressure_command`` input and every
    ``pressure_applied`` input of ``applied_inputs``. Returns the pressure at the rig."""
    pressure = taps.route("pressure", pressure_command, "u_in")
    builder.Connect(pressure, ph.inputs["pressure_command"])
    for port in applied_inputs:
        builder.Connect(pressure, port)
    return pressure


def add_hold(builder, port, period: float, initial: float, name: str, systems: dict,
             initializers: list):
    """``port`` through a ZeroOrderHold of ``period`` starting at ``initial``; ``port`` if
    period = 0."""
    if period <= 0:
        return port
    zoh = builder.AddNamedSystem(name, ZeroOrderHold(period, 1))
    builder.Connect(port, zoh.get_input_port())
    systems[name] = zoh

    def init(root_context, zoh=zoh, value=float(initial)):
        zoh.SetVectorState(zoh.GetMyMutableContextFromRoot(root_context), [value])

    initializers.append(init)
    return zoh.get_output_port()


def add_rig_inputs(builder, params: SgoParams, scenario: Scenario, ph: PlantHandles,
                   period: float, systems: dict, taps, speed_tap: bool = False):
    """The scenario's disturbances into the rig and the measured signals, through the tap
    points ``d``, ``d_load``, ``force`` and, with ``speed_tap`` (the descent), ``omega``
    (``taps`` is attached here, before its first point). Returns (drum disturbance, load
    disturbance, measured ports by name)."""
    expect_instance("add_rig_inputs", "params", params, SgoParams)
    expect_instance("add_rig_inputs", "scenario", scenario, Scenario)
    taps.attach(builder)
    drum_d, load_d = add_disturbances(builder, scenario, scenario.t_final)
    drum_d, load_d = taps.route("d", drum_d), taps.route("d_load", load_d)
    builder.Connect(drum_d, ph.inputs["drum_disturbance"])
    builder.Connect(load_d, ph.inputs["load_disturbance"])
    measured = add_sensors(builder, params, ph, period, systems,
                           taps if speed_tap else NO_TAPS)
    measured["F_p"] = taps.route("force", measured["F_p"], "n_force")
    return drum_d, load_d, measured


def add_landing_probes(taps, ph: PlantHandles, signals: SignalSet, force_ref) -> None:
    """Offer the logged signals, ``force_error`` and ``slack`` to ``taps``; export ``y``."""
    for name, port in signals.ports.items():
        taps.probe(name, port)
    taps.difference("force_error", ph.outputs["F_p"], force_ref)
    taps.difference("slack", ph.outputs["x1"], ph.outputs["x2"])
    taps.finish(ph.outputs["x2_dot"])


def log_plant_signals(signals: SignalSet, ph: PlantHandles) -> None:
    """The rig's signals every landing and mission run logs."""
    for name in ("x1", "x1_dot", "omega", "omega_dot", "x2", "x2_dot", "F_p", "F_g", "u"):
        signals.add(name, ph.outputs[name])
    signals.add("x_p", ph.outputs["x_p"])


def log_measured_signals(signals: SignalSet, ph: PlantHandles, measured: dict) -> None:
    if measured["omega"] is not ph.outputs["omega"]:
        signals.add("omega_meas", measured["omega"])
    if measured["omega_dot"] is not ph.outputs["omega_dot"]:
        signals.add("omega_dot_meas", measured["omega_dot"])
    if measured["F_p"] is not ph.outputs["F_p"]:
        signals.add("F_meas", measured["F_p"])


def check_full_plant(plant: str, what: str) -> None:
    if plant != "full":
        raise ValueError(f"plant = {plant!r} is invalid for the {what}: allowed value is "
                         "'full' (the landing needs the PAM and the support; the reduced "
                         "model has neither)")


def add_observer(builder, params, measured: dict, sample_period: float,
                 form: str = "descent", name: str = "pdt_observer"):
    """The PdT disturbance observer (eq. 15) in ``form`` (``descent``, or ``load_cell``:
    it also reads the measured ``F_p``) wired to the measurements; its ``tau_applied``
    input is left for the builder (the applied torque). The one place an observer is
    wired, for both phases.

    Raises ValueError if ``sample_period`` (``sensors.sample_period``) is past the sampled
    observer's stability bound (:func:`~sgo_drake.systems.pdt_observer.
    check_sample_period`).
    """
    check_sample_period(params.observer, sample_period)
    observer = builder.AddNamedSystem(
        name, PdTDisturbanceObserver(params.rig, params.observer, form=form,
                                     sample_period=sample_period))
    builder.Connect(measured["omega"], observer.GetInputPort("omega"))
    builder.Connect(measured["omega_dot"], observer.GetInputPort("omega_dot"))
    if form == "load_cell":
        builder.Connect(measured["F_p"], observer.GetInputPort("cable_force"))
    return observer


@dataclass
class LoopParts:
    """What every builder starts from (:func:`start_loop`) and adds to."""

    builder: DiagramBuilder
    params: SgoParams  # the true rig
    nominal: SgoParams  # the controllers' model
    scenario: Scenario
    taps: object
    op: OperatingPoint  # the rig's PAM operating point at the gravity target
    op_nominal: OperatingPoint  # the controllers' one
    ph: PlantHandles = None
    drum_d: object = None  # the drum disturbance port (after its tap)
    load_d: object = None  # the load disturbance port (after its tap)
    measured: dict = field(default_factory=dict)
    systems: dict = field(default_factory=dict)  # by role, for the ClosedLoop
    initializers: list = field(default_factory=list)  # fn(root_context) at initialisation

    @property
    def a_r(self) -> float:
        return self.scenario.a_r

    @property
    def period(self) -> float:
        """``sensors.sample_period`` of the rig (0: continuous)."""
        return self.params.sensors.sample_period

    def add_controller(self, config: ControllerConfig, role_prefix: str = "",
                       **inputs) -> ControllerPorts:
        """Wire ``config`` (:func:`~sgo_drake.diagrams.registry.add_controller`) to the
        measurements, the nominal model and ``inputs`` (``reference``, ``observer``,
        ``initial_state``); its systems join :attr:`systems` as ``role_prefix + role``."""
        ci = ControllerInputs(builder=self.builder, params=self.nominal, a_r=self.a_r,
                              measured=self.measured, operating_point=self.op_nominal,
                              sample_period=self.period, **inputs)
        ports = add_controller(config, ci)
        self.systems.update({role_prefix + role: s for role, s in ports.systems.items()})
        return ports

    def add_descent_reference(self) -> dict:
        """The descent reference of the nominal rig (``reference``): ``omega_ref``,
        ``omega_ref_dot``, ``force_ref`` ports."""
        ref = self.builder.AddNamedSystem("reference",
                                          DescentReference(self.nominal.rig, self.a_r))
        return {name: ref.GetOutputPort(name)
                for name in ("omega_ref", "omega_ref_dot", "force_ref")}

    def closed_loop(self, name: str, logger, signals: SignalSet, initial_state: PlantState,
                    phase: str, builder_fn, build_args: dict, tap_points: dict,
                    controllers: dict, more_input_values=None) -> ClosedLoop:
        """Build the diagram (``name``, plus ``_taps`` with taps) and its
        :class:`ClosedLoop`; ``more_input_values(diagram)`` gives further input fixes."""
        diagram = self.builder.Build()
        diagram.set_name(name + ("" if self.taps is NO_TAPS else "_taps"))
        input_values = self.taps.initializers(diagram)
        if more_input_values is not None:
            input_values += more_input_values(diagram)
        return ClosedLoop(diagram=diagram, params=self.params, scenario=self.scenario,
                          controller=next(iter(controllers.values())).name, plant=self.ph,
                          logger=logger, signal_names=signals.names,
                          initial_state=initial_state, systems=self.systems, phase=phase,
                          initializers=self.initializers,
                          taps=None if self.taps is NO_TAPS else self.taps,
                          nominal=self.nominal, input_values=input_values,
                          builder=builder_fn, build_args=build_args,
                          operating_point=self.op_nominal, tap_points=dict(tap_points),
                          controllers=controllers)


def start_loop(params: SgoParams, scenario: Scenario, nominal: SgoParams | None, plant: str,
               taps, speed_tap: bool = False) -> LoopParts:
    """A new builder with the rig (:func:`~sgo_drake.diagrams.plant.add_plant`), its
    disturbances and measurements (:func:`add_rig_inputs`) and the operating points.

    Raises ValueError early if the gravity target has no PAM operating point.
    """
    nominal = params if nominal is None else nominal
    parts = LoopParts(builder=DiagramBuilder(), params=params, nominal=nominal,
                      scenario=scenario, taps=taps or NO_TAPS,
                      op=operating_point(params, scenario.a_r),
                      op_nominal=operating_point(nominal, scenario.a_r))
    parts.ph = add_plant(parts.builder, params, plant)
    parts.drum_d, parts.load_d, parts.measured = add_rig_inputs(
        parts.builder, params, scenario, parts.ph, parts.period, parts.systems, parts.taps,
        speed_tap=speed_tap)
    return parts
