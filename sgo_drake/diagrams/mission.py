"""The full drop mission: descent from rest at h, touchdown, landing buffering.

``build_mission`` wires the whole rig (full plant) with both phases' controllers running
side by side and a :class:`~sgo_drake.systems.phase_supervisor.PhaseSupervisor` (input
mode) routing their commands by the phase of a touchdown detector (a PhaseSupervisor in
detect mode)::

    DescentReference --> descent controller --> tau_descent --+
                         (PAM held at u0)   --> u0         --+--> PhaseSupervisor --> tau -->
    landing controller ----------------------> tau_landing  --+    [Saturation] --> plant
                       ----------------------> u_landing    --+--> pressure_command --> plant
    plant x2 --> touchdown_detector (witness: x2 crossing 0 downward) --> phase_command

Both controllers see the same measurements and the same applied torque from t = 0, so the
landing controller's states (observer, integrators, MPC estimate) are warm at touchdown.
With ``controller="pdtrc"`` and ``share_observer=True`` (default) one PdT observer in its
load-cell form (docs/model.md section 3.2: valid in both phases) feeds ``d_hat`` to the
descent PdTRC and to the impedance law; ``share_observer=False`` keeps the descent
registry's own descent-form observer for the descent and adds a load-cell one for the
landing.

The witness needs ``context.SetAccuracy`` with an error-controlled integrator;
:func:`sgo_drake.analysis.simulate.simulate` sets it from the scenario's simulator config.
With the default config (RK3, accuracy 1e-6, max step 1e-3 s) the switch is isolated to
within about 1e-8 s of the x2 = 0 crossing (measured 3e-9 s Moon, 7e-9 s Mars); no other
config is needed. A fixed-step integrator (``use_error_control=False``) switches at the
end of the step that crossed, up to ``max_step_size`` late.

A discrete landing law (the OF-MPC, or any law with ``sensors.sample_period > 0``) acts
at its first sample after the switch; until then the held descent-phase value applies.
"""

from __future__ import annotations

from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.diagrams.controllers import (DESCENT_CONTROLLERS, LANDING_CONTROLLERS,
                                            controller_config)
from sgo_drake.diagrams.landing import LANDING_TAP_POINTS
from sgo_drake.diagrams.landing_controllers import PAM_LAWS, add_load_cell_observer
from sgo_drake.diagrams.loop import ClosedLoop
from sgo_drake.diagrams.plant import descent_equilibrium, hang_at_1g
from sgo_drake.diagrams.signals import SignalSet, add_signal_logger, meshcat_view
from sgo_drake.diagrams.taps import Taps
from sgo_drake.diagrams.wiring import (TAPS_TYPES, add_hold, add_landing_probes,
                                       add_pressure_to_rig, add_torque_to_rig,
                                       check_builder_args, check_full_plant,
                                       check_not_resting, log_measured_signals,
                                       log_plant_signals, start_loop)
from sgo_drake.params import Scenario, SgoParams, check_choice
from sgo_drake.systems.phase_supervisor import DESCENT, LANDING, PhaseSupervisor

#: ``build_mission(fixed_phase=...)``: phase name -> the value fixed on ``phase_command``.
FIXED_PHASES = {"descent": DESCENT, "landing": LANDING}


def build_mission(params: SgoParams, scenario: Scenario, controller: str = "pdtrc",
                  plant: str = "full", nominal: SgoParams | None = None,
                  log_period: float = 1e-3, pam_law: str = "pdt",
                  share_observer: bool = True, fixed_phase: str | None = None,
                  taps: Taps | None = None,
                  meshcat=None) -> ClosedLoop:
    """The drop mission: descent from rest at ``scenario.h``, touchdown, landing.

    Args:
        params: the true rig (the plant).
        scenario: gravity target, drop height ``h``, disturbance, time span (from the
            release), integrator (its ``accuracy`` isolates the touchdown witness).
        controller: a name registered in both ``DESCENT_CONTROLLERS`` and
            ``LANDING_CONTROLLERS`` (``pdtrc``, ``ofmpc``, ``ffpid``): the descent law
            before touchdown, the landing law of the same name after.
        plant: ``full`` only.
        nominal: the controllers' model; the true ``params`` if None.
        log_period: sampling period of the logged signals (s).
        meshcat: a pydrake ``Meshcat`` to pose the rig in while simulating (live view,
            ``sgo_drake.visualization``), or None.
        pam_law: the landing PAM law of ``pdtrc`` (``pdt``, ``force_tracking``,
            ``constant``).
        share_observer: one load-cell PdT observer for both phases, where both kinds
            accept one (``shares_observer``: ``pdtrc``).
        fixed_phase: None (the supervisor detects touchdown: witness mode), or
            ``"descent"`` / ``"landing"``: the supervisor in input mode, its phase on the
            exported input port ``phase_command``, which ``create_context`` fixes at that
            phase (0 or 1). Such a diagram is stateless in its supervisor, so it can be
            linearised (one phase at a time) and converted to AutoDiffXd.
        taps: analysis taps, at the points of :func:`~sgo_drake.diagrams.landing.build_landing`
            (``d``, ``d_load``, ``force``, ``tau`` after the supervisor and the saturation,
            ``pressure`` after the supervisor); probes as there plus ``omega_ref``,
            ``tau_descent``, ``tau_landing``, ``u_landing``, ``phase``.

    The run starts at the descent equilibrium (``plant.descent_equilibrium``; a 1 g hang
    if ``scenario.start == "hang"`` where the scenario has that field). Returns a
    :class:`ClosedLoop` with phase ``"mission"``; ``systems["supervisor"]`` is the
    routing PhaseSupervisor (input mode), fed by ``systems["touchdown_detector"]`` (detect
    mode: its ``touchdown_time(context)`` reads the switch time) unless ``fixed_phase``.
    Logged, besides the landing run's signals: ``omega_ref``, ``tau_descent``,
    ``tau_landing`` (the two laws' commands before routing), ``u_landing``, ``phase``
    (0 descent, 1 landing); controller extras that both phases log get a ``_landing``
    suffix for the landing one.

    Raises TypeError (:class:`~sgo_drake.params.ParameterTypeError`, also a ValueError) for
    a wrong params object, ValueError for a bad choice or a ``sensors.sample_period`` past
    the sampled observer's stability bound (``pdtrc``).
    """
    build_args = dict(locals())  # first: the arguments as given (ClosedLoop.rebuild)
    check_builder_args("build_mission", params, scenario, nominal, taps, TAPS_TYPES)
    both = sorted(set(DESCENT_CONTROLLERS) & set(LANDING_CONTROLLERS))
    if controller not in both:
        raise ValueError(f"controller = {controller!r} is invalid for the mission: allowed "
                         f"values (registered for both phases) are {', '.join(both)}")
    check_choice("pam_law", pam_law, PAM_LAWS)
    descent_config = controller_config("descent", controller)
    landing_config = controller_config("landing", controller,
                                       pam_law=None if pam_law == "pdt" else pam_law)
    check_choice("share_observer", share_observer, (False, True))
    check_full_plant(plant, "mission")
    if fixed_phase is not None:
        check_choice("fixed_phase", fixed_phase, tuple(FIXED_PHASES))
    check_not_resting(scenario, "mission")
    parts = start_loop(params, scenario, nominal, plant, taps)
    builder, ph, taps, op, period = parts.builder, parts.ph, parts.taps, parts.op, parts.period
    systems, initializers = parts.systems, parts.initializers
    if scenario.start == "hang":
        initial = hang_at_1g(params, scenario.h, op.u0)
    else:
        initial = descent_equilibrium(params, scenario.a_r, scenario.h)
    lim = params.limits
    tau0 = min(max(initial.tau, lim.tau_min), lim.tau_max)

    # -- descent ----------------------------------------------------------------------
    reference = parts.add_descent_reference()
    shared = None
    tau_applied_inputs = []
    if share_observer and descent_config.shares_observer and landing_config.shares_observer:
        shared = add_load_cell_observer(builder, parts.nominal, parts.measured, period)
        tau_applied_inputs.append(shared.GetInputPort("tau_applied"))
    descent = parts.add_controller(descent_config, "descent_", reference=reference,
                                   observer=shared)
    tau_applied_inputs += descent.fed("tau_applied")
    tau_descent = add_hold(builder, descent.tau_command,
                           0.0 if descent.holds_output else period, tau0,
                           "torque_hold_descent", systems, initializers)
    pressure_u0 = builder.AddNamedSystem("pressure_u0", ConstantVectorSource([op.u0]))

    # -- landing ----------------------------------------------------------------------
    landing = parts.add_controller(landing_config, "landing_", observer=shared)
    tau_applied_inputs += landing.fed("tau_applied")
    landing_hold = 0.0 if landing.holds_output else period
    tau_landing = add_hold(builder, landing.tau_command, landing_hold, tau0,
                           "torque_hold_landing", systems, initializers)
    u_landing = add_hold(builder, landing.pressure_command, landing_hold, op.u0,
                         "pressure_hold_landing", systems, initializers)

    # -- the switch -------------------------------------------------------------------
    # touchdown detection (witness, discrete state) apart from the routing (a stateless
    # law): the compiled backend evaluates the routing in C++ with the rest of the loop
    sup = builder.AddNamedSystem("supervisor", PhaseSupervisor(mode="input"))
    if fixed_phase is None:
        detector = builder.AddNamedSystem("touchdown_detector", PhaseSupervisor(mode="detect"))
        builder.Connect(ph.outputs["x2"], detector.GetInputPort("x2"))
        builder.Connect(detector.GetOutputPort("phase"), sup.GetInputPort("phase_command"))
        systems["touchdown_detector"] = detector
    else:
        builder.ExportInput(sup.GetInputPort("phase_command"), "phase_command")
    systems["supervisor"] = sup
    builder.Connect(tau_descent, sup.GetInputPort("tau_descent"))
    builder.Connect(tau_landing, sup.GetInputPort("tau_landing"))
    builder.Connect(pressure_u0.get_output_port(), sup.GetInputPort("pressure_descent"))
    builder.Connect(u_landing, sup.GetInputPort("pressure_landing"))
    tau_command = sup.GetOutputPort("tau")
    tau = add_torque_to_rig(builder, params, ph, tau_command, 0.0, systems, taps,  # saturation
                            tau_applied_inputs)
    pressure = add_pressure_to_rig(builder, ph, sup.GetOutputPort("pressure_command"), taps,
                                   landing.fed("pressure_applied"))
    for port in landing.fed("phase"):  # e.g. the OF-MPC solves its QP after touchdown only
        builder.Connect(sup.GetOutputPort("phase"), port)

    # -- logging ----------------------------------------------------------------------
    signals = SignalSet()
    log_plant_signals(signals, ph)
    signals.add("omega_ref", reference["omega_ref"])
    signals.add("F_ref", reference["force_ref"])
    signals.add("tau", tau)
    signals.add("tau_command", tau_command)
    signals.add("tau_descent", tau_descent)
    signals.add("tau_landing", tau_landing)
    signals.add("u_command", pressure)
    signals.add("u_landing", u_landing)
    signals.add("phase", sup.GetOutputPort("phase"))
    signals.add("d", parts.drum_d)
    signals.add("d_load", parts.load_d)
    log_measured_signals(signals, ph, parts.measured)
    if shared is not None:
        signals.add("d_hat", shared.GetOutputPort("d_hat"))
    for name, port in descent.logged.items():
        signals.add(name, port)
    for name, port in landing.logged.items():
        signals.add(f"{name}_landing" if name in signals.ports else name, port)
    logger = add_signal_logger(builder, signals, log_period,
                               on_signals=meshcat_view(meshcat, params, scenario, "mission"))
    taps.probe_descent_errors(ph.outputs, reference, params.rig.R)
    add_landing_probes(taps, ph, signals, reference["force_ref"])

    def fixed_phase_value(diagram):
        if fixed_phase is None:
            return []
        phase_port = diagram.GetInputPort("phase_command")
        return [lambda root, value=float(FIXED_PHASES[fixed_phase]):
                phase_port.FixValue(root, [value])]

    return parts.closed_loop(
        f"mission_{scenario.target}_{descent_config.name}_{plant}"
        + ("" if fixed_phase is None else f"_{fixed_phase}_fixed"), logger, signals, initial,
        "mission", build_mission, build_args, LANDING_TAP_POINTS,
        {"descent": descent_config, "landing": landing_config}, fixed_phase_value)


def touchdown_time(closed_loop, root_context):
    """The detector's switch time [s] in a mission's ``root_context`` (None before it)."""
    detector = closed_loop.systems["touchdown_detector"]
    return detector.touchdown_time(detector.GetMyContextFromRoot(root_context))


