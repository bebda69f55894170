"""The descent closed loop: plant, disturbances, sensors, a controller, and logging.

``build_descent`` wires one run of the paper's descent phase (Section 4.1)::

    DescentReference --> controller --> [Saturation] --> [ZeroOrderHold] --> tau --> plant
    plant --> [noise] --> measured omega, F_p --> controller (and its observer)
    plant omega_dot, or FilteredDerivative(measured omega) --> observer

The controller is looked up by name in ``DESCENT_CONTROLLERS``. The full plant holds the
PAM at the constant pressure u0 throughout the descent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (Adder, ConstantVectorSource, Gain, RandomSource,
                                        Saturation, ZeroOrderHold)

from sgo_drake.diagrams.controllers import DESCENT_CONTROLLERS, ControllerInputs
from sgo_drake.diagrams.plant import (PlantHandles, PlantState, add_plant,
                                      descent_equilibrium, hang_at_1g, set_plant_state)
from sgo_drake.diagrams.signals import SIGNAL_UNITS, SignalSet, add_signal_logger, meshcat_view
from sgo_drake.params import check_choice, Scenario, SgoParams, operating_point
from sgo_drake.systems._checks import expect_instance
from sgo_drake.systems.descent_reference import DescentReference
from sgo_drake.systems.disturbances import DrumTorqueDisturbance, IrregularForceDisturbance
from sgo_drake.systems.sensors import FilteredDerivative


@dataclass
class ClosedLoop:
    """A built closed-loop diagram and everything needed to run and read it."""

    diagram: object
    params: SgoParams
    scenario: Scenario
    controller: str
    plant: PlantHandles
    logger: object
    signal_names: list
    initial_state: PlantState
    systems: dict = field(default_factory=dict)
    phase: str = "descent"
    #: extra ``fn(root_context)`` run by ``initialize`` (pressure holds, discrete states)
    initializers: list = field(default_factory=list)
    #: the analysis taps the diagram was built with (exported ``u``, ``y``), or None
    taps: object = None

    @property
    def units(self) -> dict:
        return {name: SIGNAL_UNITS.get(name, "-") for name in self.signal_names}

    def initialize(self, root_context) -> None:
        """Set the plant's initial state and the filters' states in ``root_context``."""
        set_plant_state(self.plant, root_context, self.initial_state)
        hold = self.systems.get("torque_hold")
        if hold is not None:  # the hold starts at the torque of the initial state
            lim = self.params.limits
            tau0 = min(max(self.initial_state.tau, lim.tau_min), lim.tau_max)
            hold.GetMyMutableContextFromRoot(root_context).SetDiscreteState([tau0])
        deriv = self.systems.get("acceleration_filter")
        if deriv is not None:
            ctx = deriv.GetMyMutableContextFromRoot(root_context)
            ctx.SetContinuousState(np.array([self.initial_state.omega]))
        for fn in self.initializers:
            fn(root_context)

    def create_context(self):
        """A default context of the diagram with the initial state set."""
        ctx = self.diagram.CreateDefaultContext()
        self.initialize(ctx)
        return ctx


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


def add_sensors(builder, params: SgoParams, plant: PlantHandles, period: float, systems: dict):
    """Measured signals (noise, filtered acceleration) as a name -> port dict."""
    expect_instance("add_sensors", "params", params, SgoParams)
    s = params.sensors
    noise_period = period if period > 0 else 1e-3
    measured = dict(plant.outputs)
    measured["omega"] = _noisy(builder, "omega", plant.outputs["omega"], s.omega_noise_std,
                               noise_period)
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


def build_descent(params: SgoParams, scenario: Scenario, controller: str = "pdtrc",
                  plant: str = "reduced", nominal: SgoParams | None = None,
                  log_period: float = 1e-3, meshcat=None) -> ClosedLoop:
    """The descent closed loop of the paper's Section 4.1.

    Args:
        params: the true rig (the plant).
        scenario: gravity target, drop height, disturbance, time span, integrator.
        controller: a name in ``DESCENT_CONTROLLERS`` (``pdtrc``, and the baselines).
        plant: ``reduced`` (paper eq. 7) or ``full`` (the two-DOF rig).
        nominal: the controllers' model; the true ``params`` if None.
        log_period: sampling period of the logged signals (s).
        meshcat: a pydrake ``Meshcat`` to pose the rig in while simulating (live view,
            ``sgo_drake.visualization``), or None.

    Raises TypeError (:class:`~sgo_drake.params.ParameterTypeError`, also a ValueError) for
    a wrong params object, ValueError for a bad choice or a ``sensors.sample_period`` past
    the sampled observer's stability bound (``pdtrc``;
    :func:`~sgo_drake.systems.pdt_observer.max_sample_period`).
    """
    check_builder_args("build_descent", params, scenario, nominal)
    check_choice("controller", controller, sorted(DESCENT_CONTROLLERS))
    check_not_resting(scenario, "descent")
    nominal = params if nominal is None else nominal
    a_r = scenario.a_r
    op = operating_point(params, a_r)  # raises early if no PAM operating point exists
    period = params.sensors.sample_period
    builder = DiagramBuilder()
    systems: dict = {}
    ph = add_plant(builder, params, plant)

    drum_d, load_d = add_disturbances(builder, scenario, scenario.t_final)
    builder.Connect(drum_d, ph.inputs["drum_disturbance"])
    builder.Connect(load_d, ph.inputs["load_disturbance"])
    if plant == "full":
        pressure = builder.AddNamedSystem("pressure_u0", ConstantVectorSource([op.u0]))
        builder.Connect(pressure.get_output_port(), ph.inputs["pressure_command"])

    ref = builder.AddNamedSystem("reference", DescentReference(nominal.rig, a_r))
    reference = {name: ref.GetOutputPort(name)
                 for name in ("omega_ref", "omega_ref_dot", "force_ref")}
    measured = add_sensors(builder, params, ph, period, systems)
    ci = ControllerInputs(builder=builder, params=nominal, a_r=a_r, measured=measured,
                          reference=reference, sample_period=period)
    ports = DESCENT_CONTROLLERS[controller](ci)
    systems.update(ports.systems)
    hold = 0.0 if ports.holds_output else period
    tau = add_torque_path(builder, params, ports.tau_command, hold, systems)
    builder.Connect(tau, ph.inputs["tau"])
    for port in ports.tau_applied_inputs:
        builder.Connect(tau, port)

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

    diagram = builder.Build()
    diagram.set_name(f"descent_{scenario.target}_{controller}_{plant}")
    if scenario.start == "hang":  # released from a static 1 g hang at u0
        initial = hang_at_1g(params, scenario.h, op.u0)
    else:
        initial = descent_equilibrium(params, a_r, scenario.h)
    return ClosedLoop(diagram=diagram, params=params, scenario=scenario, controller=controller,
                      plant=ph, logger=logger, signal_names=signals.names,
                      initial_state=initial, systems=systems)
