"""Operating points and linear models of the landing phase, and of a mission per phase.

Operating point
    The landing loop has an equilibrium: the rest at the static sag
    (:func:`~sgo_drake.diagrams.landing.landing_rest_state`: ``x2 = x1 = x2_star =
    -M a_r / k_l``, velocities 0, PAM at ``x_p0`` and ``u0`` carrying ``F_s``, the support
    ``M a_r``). :func:`landing_rest_point` finds it with :func:`~sgo_drake.analysis.linear.trim`
    (all continuous states free, derivatives zero to ``1e-8``) from that guess, so the
    controllers' own states (observer estimate, integrators) are solved for too, and
    reports how far the trimmed rig lies from the analytic rest.

Diagrams
    The loops are the builders' own diagrams built with analysis taps
    (:mod:`sgo_drake.diagrams.taps`): ``build_landing(start="rest", taps=...)``, or
    ``build_mission(fixed_phase=..., taps=...)``, the mission with its
    ``PhaseSupervisor`` in input mode and the phase fixed on ``phase_command`` (the
    witness-mode supervisor holds discrete state, which ``Linearize`` refuses).

    Injections (:data:`LANDING_INJECTIONS`, additive, SI units): ``d`` drum torque (N m),
    ``d_load`` force on the load (N), ``n_force`` added to the measured load-cell force
    (N), ``tau_in`` torque at the rig after the saturation (N m; the ``tau_applied``
    inputs see it), ``u_in`` pressure at the rig (bar; the ``pressure_applied`` inputs see
    it). Outputs: the rig's signals, ``force_error`` (``F_p - F_s``, N), ``slack``
    (``x1 - x2``, m), ``tau``, ``tau_command``, ``u_command`` and the controller's logged
    signals (``d_hat``, ``s2``, ...).

Breaking the loop (:data:`LANDING_BREAK_SIGNALS`)
    ``"pressure"``: the wire from the PAM law to the rig's pressure input is cut; the
    exported input ``pressure`` is the pressure at the rig (and at every
    ``pressure_applied`` input: the FF-PID's anti-windup), ``pressure_return`` the law's
    command. ``"tau"``: likewise for the motor torque (the observer's ``tau_applied``
    stays on the rig side). ``"force"``: every controller-side use of the measured force
    (impedance law, observer, PID) takes the exported input; ``force_return`` is the rig's
    ``F_p``. ``L = -d <signal>_return / d <signal>``; the other loop stays closed.

Smoothing (recorded in :attr:`LinearModel.notes`)
    The PdT PAM law (eq. 29) has ``|s2|^(1 - eta_L/2)``, whose slope is infinite at the
    rest (``s2 = 0``); it is linearised with its boundary-layer version
    (``LandingControllerParams.boundary_layer``; :data:`DEFAULT_PAM_BOUNDARY_LAYER` where
    that is 0), linear inside ``|s2| < phi`` with slope ``k = c_L (alpha phi^(-eta_L/2) +
    beta phi^(eta_L/2))``. On the nominal model the load then obeys ``s2_dot = -k s2``:
    closed-loop poles ``-gamma`` and ``-k``, beside the impedance pair (roots of
    ``s^2 + k_v s + k_p``) and the observer pole ``-G / eps_o``.

The landing OF-MPC is a discrete-time controller with no continuous counterpart here:
asking for it raises :class:`~sgo_drake.analysis.linear.DiscreteStateError`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sgo_drake.analysis.frequency import (LoopAnalysis, default_frequencies,
                                          loop_analysis)
from sgo_drake.analysis.linear import (DiscreteStateError, LinearizationError, LinearModel,
                                       NoEquilibriumError, noise_free_params,
                                       check_linearizable, continuous_states_by_path,
                                       eval_port, linearize_plant, linearize_rebuilt,
                                       loop_transfer_from, snapshot, trim)
from sgo_drake.diagrams.controllers import LANDING_CONTROLLERS
from sgo_drake.diagrams.landing import LANDING_TAP_POINTS, build_landing, landing_rest_state
from sgo_drake.diagrams.landing_controllers import PAM_LAWS
from sgo_drake.diagrams.mission import FIXED_PHASES, build_mission
from sgo_drake.diagrams.plant import set_plant_state
from sgo_drake.diagrams.taps import Taps
from sgo_drake.params import SgoParams, check_choice
from sgo_drake.systems.pdt_landing_pam_controller import boundary_layer_slope

#: Injection inputs of the landing and mission analysis loops.
LANDING_INJECTIONS = tuple(LANDING_TAP_POINTS.values())

#: Signals the landing loop can be broken at.
LANDING_BREAK_SIGNALS = ("pressure", "tau", "force")

#: Diagrams :func:`build_landing_analysis_loop` builds.
LANDING_DIAGRAMS = ("landing", "mission")

#: Boundary layer phi (m/s) of the PdT PAM law where the parameters give 0 (the paper's
#: law, not differentiable at s2 = 0): 1 cm/s, small against the touchdown speeds
#: (0.5 to 1.4 m/s); the sliding pole k then is 38.1 1/s with the default gains.
DEFAULT_PAM_BOUNDARY_LAYER = 0.01

#: Closed-loop signals of the landing phase in :func:`analyse_phase_loop`.
LANDING_CLOSED_INPUTS = ("tau_in", "u_in", "d", "d_load")
LANDING_CLOSED_OUTPUTS = ("force_error", "x2", "x2_dot", "slack", "tau", "u_command")


def smooth_landing_nominal(nominal: SgoParams, controller: str, pam_law: str,
                           boundary_layer: float | None, notes: list) -> SgoParams:
    """``nominal`` with the PdT PAM law's boundary layer set for linearisation."""
    if controller != "pdtrc" or pam_law != "pdt":
        return nominal
    phi = nominal.landing.boundary_layer if boundary_layer is None else float(boundary_layer)
    if phi == 0 and boundary_layer is None:
        phi = DEFAULT_PAM_BOUNDARY_LAYER
    if not phi > 0:
        raise ValueError(f"boundary_layer = {boundary_layer!r} is invalid: allowed range is "
                         "(0, inf) m/s (the PdT PAM law has an infinite slope at s2 = 0)")
    k = boundary_layer_slope(nominal.landing, phi)
    notes.append(f"PdT PAM law (eq. 29): |s2|^(1 - eta_L/2) has an infinite slope at s2 = 0; "
                 f"linearised with its boundary layer phi = {phi:g} m/s (slope k = {k:.6g} "
                 "1/s: sliding pole -k)" + ("" if phi == nominal.landing.boundary_layer else
                                            "; the simulated law has phi = "
                                            f"{nominal.landing.boundary_layer:g} m/s"))
    return dataclasses.replace(nominal, landing=dataclasses.replace(nominal.landing,
                                                                    boundary_layer=phi))


def _refuse_ofmpc(controller: str) -> None:
    if controller == "ofmpc":
        raise DiscreteStateError(
            "cannot linearise the landing OF-MPC: it is a discrete-time controller (one QP "
            "per period) with no continuous counterpart; linearise 'pdtrc' or 'ffpid', or "
            "analyse LandingMpcController on its own as a discrete system")


def landing_analysis_loop(loop, inputs=(), outputs=(), break_signal: str | None = None,
                          boundary_layer: float | None = None):
    """``loop`` (a landing loop, or a mission with its phase fixed) rebuilt by its own
    builder with analysis taps: measurement noise left out, the PdT PAM law given a
    boundary layer (:func:`smooth_landing_nominal`). Its ``taps`` name the exported ``u``
    and ``y`` elements, its ``notes`` what was changed for the analysis."""
    if loop.phase not in LANDING_DIAGRAMS:
        raise ValueError(f"landing_analysis_loop takes a landing or mission loop; this one "
                         f"is a {loop.phase!r} loop (sgo_drake.analysis.linear.analysis_loop "
                         "analyses the descent)")
    if break_signal is not None:
        check_choice("break_signal", break_signal, LANDING_BREAK_SIGNALS)
    _refuse_ofmpc(loop.controller)
    args = loop.build_args
    fixed_phase = args.get("fixed_phase")
    if loop.phase == "mission" and fixed_phase is None:
        raise DiscreteStateError("cannot linearise a mission whose PhaseSupervisor detects "
                                 "touchdown (discrete state): build it with fixed_phase="
                                 "'descent' or 'landing'")
    notes = list(loop.notes)
    true = noise_free_params(loop.params, notes)
    nominal = true if args["nominal"] is None else args["nominal"]
    pam_law = getattr(loop.controllers["landing"], "pam_law", "pdt")
    nominal = smooth_landing_nominal(nominal, loop.controller, pam_law, boundary_layer, notes)
    if loop.phase == "mission":
        notes.append(f"mission diagram with the PhaseSupervisor in input mode, phase fixed "
                     f"at {fixed_phase!r} ({FIXED_PHASES[fixed_phase]})")
    tapped = loop.rebuild(params=true, nominal=nominal, meshcat=None,
                          taps=Taps(inputs, outputs, break_signal))
    tapped.notes = notes
    return tapped


def build_landing_analysis_loop(params: SgoParams, scenario, controller: str = "pdtrc",
                                pam_law: str = "pdt", *, inputs=(), outputs=(),
                                break_signal: str | None = None,
                                nominal: SgoParams | None = None,
                                boundary_layer: float | None = None,
                                diagram: str = "landing", fixed_phase: str = "landing"):
    """The landing loop at its rest start (or the mission with ``fixed_phase``), built by
    its builder and rebuilt with analysis taps (:func:`landing_analysis_loop`)."""
    check_choice("diagram", diagram, LANDING_DIAGRAMS)
    check_choice("controller", controller, sorted(LANDING_CONTROLLERS))
    check_choice("pam_law", pam_law, PAM_LAWS)
    if break_signal is not None:
        check_choice("break_signal", break_signal, LANDING_BREAK_SIGNALS)
    _refuse_ofmpc(controller)  # before anything is built
    if diagram == "landing":
        loop = build_landing(params, scenario, controller, "full", nominal=nominal,
                             pam_law=pam_law, start="rest")
    else:
        check_choice("fixed_phase", fixed_phase, tuple(FIXED_PHASES))
        loop = build_mission(params, scenario, controller, "full", nominal=nominal,
                             pam_law=pam_law, fixed_phase=fixed_phase)
    return landing_analysis_loop(loop, inputs, outputs, break_signal, boundary_layer)


def _signal(loop, context, name: str) -> float:
    return eval_port(loop.diagram, loop.taps.ports[name], context)


@dataclasses.dataclass
class RestPoint:
    """A trimmed landing rest: the closed loop's context and what it says."""

    loop: object  # the tapped ClosedLoop the context belongs to (closed, unbroken)
    context: object
    x2: float  # m, trimmed
    x2_star: float  # m, the analytic static sag
    values: dict  # signal name -> value at the rest (tau, u_command, F_p, ...)
    max_derivative: float
    notes: list


def landing_rest_point(params: SgoParams, scenario, controller: str = "pdtrc",
                       pam_law: str = "pdt", *, nominal: SgoParams | None = None,
                       boundary_layer: float | None = None, diagram: str = "landing",
                       tol: float = 1e-8) -> RestPoint:
    """The landing loop's equilibrium at the static sag, by :func:`trim`.

    Raises :class:`~sgo_drake.analysis.linear.NoEquilibriumError` where no equilibrium
    exists (e.g. a mission whose idle descent controller integrates its ramping error).
    """
    loop = build_landing_analysis_loop(params, scenario, controller, pam_law, nominal=nominal,
                                       boundary_layer=boundary_layer, diagram=diagram)
    ctx = loop.create_context()
    guess = landing_rest_state(loop.params, scenario.a_r)
    set_plant_state(loop.plant, ctx, guess)
    try:
        ctx = trim(loop.diagram, ctx, tol=tol)
    except NoEquilibriumError as err:
        if diagram == "mission":
            raise NoEquilibriumError(
                f"the mission diagram with its phase fixed at 'landing' has no equilibrium "
                f"for controller {controller!r}: its idle descent law keeps integrating the "
                f"ramping descent error after touchdown ({err}). Linearise the landing loop "
                "alone (diagram='landing')") from None
        raise
    xdot = loop.diagram.EvalTimeDerivatives(ctx).CopyToVector()
    x2 = float(loop.plant.load.GetMyContextFromRoot(ctx).get_continuous_state_vector()[0])
    values = {name: _signal(loop, ctx, name) for name in
              ("F_p", "force_error", "slack", "tau", "u_command", "x1", "x2")}
    found = (f"landing rest point by trim: x2 = {1e3 * x2:.6g} mm (static sag -M a_r / k_l = "
             f"{1e3 * guess.x2:.6g} mm), F_p = {values['F_p']:.6g} N, u = "
             f"{values['u_command']:.6g} bar, tau = {values['tau']:.6g} N m; max |x_dot| = "
             f"{np.max(np.abs(xdot)):.3g}")
    notes = [*loop.notes, found]
    if not x2 < 0:
        notes.append("WARNING: the load rests at the support's contact point x2 = 0, where the "
                     "one-sided support force is not differentiable: the model takes the "
                     "branch AutoDiff picks (out of contact)")
    return RestPoint(loop=loop, context=ctx, x2=x2, x2_star=guess.x2, values=values,
                     max_derivative=float(np.max(np.abs(xdot))), notes=notes)


_BREAK_VALUE = {"pressure": "u_command", "tau": "tau", "force": "F_p"}


def _linearize_at(rest_or_snapshot, params, scenario, controller, pam_law, inputs, outputs,
                  break_signal, nominal, boundary_layer, diagram, fixed_phase, allow,
                  extra_notes) -> LinearModel:
    src_loop, src_ctx, values = rest_or_snapshot
    inputs, outputs = list(inputs), list(outputs)
    if break_signal is not None and break_signal not in inputs:
        inputs.append(break_signal)
    loop = build_landing_analysis_loop(
        params, scenario, controller, pam_law, inputs=inputs, outputs=outputs,
        break_signal=break_signal, nominal=nominal, boundary_layer=boundary_layer,
        diagram=diagram, fixed_phase=fixed_phase)
    model, _ = linearize_rebuilt(
        src_loop, src_ctx, loop,
        None if break_signal is None else values[_BREAK_VALUE[break_signal]],
        allow_non_equilibrium=allow)
    model.notes = model.notes + extra_notes + (
        [f"loop broken at {break_signal!r}"] if break_signal else [])
    return model


def _operating_point(params, scenario, controller, pam_law, nominal, boundary_layer,
                     diagram, phase, t):
    """(loop, context, signal values, notes, is-equilibrium) of a phase's operating point."""
    if phase == "landing":
        rest = landing_rest_point(params, scenario, controller, pam_law, nominal=nominal,
                                  boundary_layer=boundary_layer, diagram=diagram)
        return rest.loop, rest.context, rest.values, rest.notes, True
    if diagram != "mission":
        raise ValueError("phase = 'descent' is analysed on the mission diagram only "
                         "(diagram='mission'); the descent loop alone is "
                         "sgo_drake.analysis.frequency.analyse_loop")
    if t is None:
        raise LinearizationError(
            "the mission's descent phase is not an equilibrium (the descent reference ramps, "
            "omega_ref = -a_r t / R): give the snapshot time t= to linearise along the "
            "trajectory")
    loop = build_landing_analysis_loop(params, scenario, controller, pam_law, nominal=nominal,
                                       boundary_layer=boundary_layer, diagram="mission",
                                       fixed_phase="descent")
    check_linearizable(loop.diagram, loop.create_context())
    ctx = snapshot(loop, t)
    values = {name: _signal(loop, ctx, name) for name in ("F_p", "tau", "u_command")}
    return loop, ctx, values, list(loop.notes) + [f"snapshot of the trajectory at t = {t:g} s"], \
        False


def linearize_phase(params: SgoParams, scenario, controller: str = "pdtrc",
                    pam_law: str = "pdt", inputs=("d_load",), outputs=("force_error",), *,
                    phase: str = "landing", diagram: str = "landing", t: float | None = None,
                    break_signal: str | None = None, nominal: SgoParams | None = None,
                    boundary_layer: float | None = None) -> LinearModel:
    """Linear model of one phase with the phase fixed.

    ``phase="landing"``: at the landing rest point (:func:`landing_rest_point`, an
    equilibrium: Drake ``Linearize``), on the landing loop (``diagram="landing"``) or the
    mission diagram with its phase fixed at landing (``diagram="mission"``).
    ``phase="descent"`` (``diagram="mission"`` only): the descent has no equilibrium (the
    reference ramps), so ``t`` (s) is required: the mission with its phase fixed at descent
    is simulated from its start to ``t`` and linearised there (first-order Taylor model).
    """
    check_choice("phase", phase, tuple(FIXED_PHASES))
    loop, ctx, values, notes, equilibrium = _operating_point(
        params, scenario, controller, pam_law, nominal, boundary_layer, diagram, phase, t)
    return _linearize_at((loop, ctx, values), params, scenario, controller, pam_law, inputs,
                         outputs, break_signal, nominal, boundary_layer, diagram, phase,
                         not equilibrium, notes)


#: Closed-loop signals of :func:`analyse_phase_loop`, by phase: (inputs, outputs, the
#: disturbance of the d_to_* responses, the velocity output).
PHASE_SIGNALS = {
    "landing": (LANDING_CLOSED_INPUTS, LANDING_CLOSED_OUTPUTS, "d_load", "x2_dot"),
    "descent": (("tau_in", "d", "d_load"),
                ("omega_error", "velocity_error", "force_error", "tau"), "d", "velocity_error"),
}


def analyse_phase_loop(params: SgoParams, scenario, controller: str = "pdtrc",
                       pam_law: str = "pdt", *, phase: str = "landing",
                       diagram: str = "landing", t: float | None = None,
                       break_signal: str = "pressure", freq=None,
                       nominal: SgoParams | None = None,
                       boundary_layer: float | None = None) -> LoopAnalysis:
    """Loop analysis of one phase (a :class:`LoopAnalysis`), operating point as in
    :func:`linearize_phase`.

    Closed-loop model: inputs and outputs of :data:`PHASE_SIGNALS`. The landing's
    ``d_to_force_error`` and ``d_to_velocity_error`` are the responses to the force on the
    load ``d_load`` (N per N, (m/s) per N; the velocity is ``x2_dot``, 0 at rest); the
    mission's descent uses the drum torque ``d`` and ``velocity_error``.
    ``plant_d_to_force_error`` is the same on the rig with torque and pressure held at
    their operating values; the rejection bandwidth is the -3 dB crossing from below of
    ``|closed / plant|``.
    """
    check_choice("phase", phase, tuple(FIXED_PHASES))
    check_choice("break_signal", break_signal, LANDING_BREAK_SIGNALS)
    inputs, outputs, dist, velocity = PHASE_SIGNALS[phase]
    loop, ctx, values, notes, equilibrium = _operating_point(
        params, scenario, controller, pam_law, nominal, boundary_layer, diagram, phase, t)
    point = (loop, ctx, values)
    common = (params, scenario, controller, pam_law)
    tail = (nominal, boundary_layer, diagram, phase, not equilibrium, notes)
    closed = _linearize_at(point, *common, inputs, outputs, None, *tail)
    broken = _linearize_at(point, *common, [break_signal], [f"{break_signal}_return"],
                           break_signal, *tail)
    loop_model = loop_transfer_from(broken, break_signal)
    state = continuous_states_by_path(loop.diagram, ctx)
    plant = linearize_plant(loop.params, scenario, "full", ["force_error", velocity],
                            state=state, tau=values["tau"], pressure=values["u_command"],
                            t=ctx.get_time())
    freq = default_frequencies() if freq is None else np.asarray(freq, float)
    return loop_analysis(controller, "full", break_signal, freq, loop_model, closed, plant,
                         disturbance=dist, velocity_output=velocity,
                         operating_time=ctx.get_time())
