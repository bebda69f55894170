"""Operating points and linear models of the descent closed loops (Drake ``Linearize``).

Operating points
    :func:`snapshot` simulates a closed loop to a time ``t`` and returns the context there.
    The descent reference ramps (``omega_ref = -a_r t / R``), so a descent loop has *no*
    equilibrium: it is linearised along its trajectory, as a first-order Taylor model
    ``x_dot = f0 + A dx + B du`` (Drake's ``FirstOrderTaylorApproximation``). The error
    dynamics are time invariant, so ``A, B, C, D`` do not depend on ``t`` once the start
    transients have died out. :func:`trim` solves ``x_dot = 0`` with scipy for systems that
    do have an equilibrium and raises :class:`NoEquilibriumError` where none exists.

Linearisation
    Drake linearises between one exported input port and one exported output port, and a
    built :class:`~sgo_drake.diagrams.loop.ClosedLoop` exports none. So
    :func:`linearize_closed_loop` asks the loop's own builder for the same loop with
    analysis taps (:func:`analysis_loop`, ``ClosedLoop.rebuild(taps=...)``): the chosen
    injection points demultiplexed from one exported input ``u``, the chosen signals
    multiplexed into one exported output ``y``. It copies the state of the given context
    into it by subsystem name and calls ``Linearize`` (at an equilibrium) or
    ``FirstOrderTaylorApproximation``.

    Injection inputs (all additive, SI units):

    ==============  =======================================================================
    ``d``           drum torque disturbance (N m), added to the scenario's; not measured
    ``d_load``      force on the load (N), added to the scenario's
    ``tau_in``      torque added at the plant input (N m), *after* the point where the
                    applied torque is measured (the observer / anti-windup see it)
    ``n_omega``     added to the measured drum speed (rad/s)
    ==============  =======================================================================

    Outputs: the plant signals (``x1``, ``x1_dot``, ``omega``, ``omega_dot``, ``x2``,
    ``x2_dot``, ``F_p``, ``F_g``, ``u`` on the full plant), ``omega_error`` (rad/s),
    ``velocity_error`` (``x2_dot - R omega_ref``, m/s), ``force_error`` (``F_p - F_r``, N),
    ``tau`` (torque applied to the plant, N m), ``tau_command`` (the controller's law, N m),
    and what the controller logs (``d_hat``, ``tau_feedforward``). All are deviations from
    the operating point in the :class:`LinearModel`.

Breaking the loop (``break_signal``)
    ``"tau"``: the wire from the controller side (law, then saturation, then zero-order
    hold if sampled) to the plant's torque input is cut. The exported input ``tau`` is the
    torque applied to the plant, and it *also* feeds every ``tau_applied`` input (the
    PdTDO's applied torque, the FF-PID's anti-windup, the OF-MPC's observer): those
    measurement paths stay closed on the plant side of the cut
    (``applied_torque="plant"``, default; ``"controller"`` feeds them the controller side
    instead). The exported output ``tau_return`` is the controller-side torque. The loop
    transfer is ``L = -d tau_return / d tau`` (negative-feedback convention), so that the
    closed loop is ``1 + L = 0`` and ``S = 1 / (1 + L)`` is the map from ``tau_in`` to the
    applied torque. Everything else (reference, measured acceleration, observer, sensors)
    stays connected. ``"omega"``: every controller-side use of the measured drum speed
    (the controller, the observer, the filtered derivative) takes the exported input
    ``omega``; the plant's ``omega_dot`` output to the observer (``acceleration_source =
    "plant"``) stays connected; ``omega_return`` is the plant's speed.

Smoothing (recorded in :attr:`LinearModel.notes`)
    PdTRC's strict law (eq. 20) is not differentiable at ``w = 0``; it is linearised with
    the boundary-layer law (eq. 22), which equals it for ``|w| >= eta_bl`` and is linear
    with gain ``K_bl`` inside. The literal PdTDO law ``-G e / (|e| + eps_o)`` is
    differentiable at ``e = 0`` with slope ``G / eps_o``. Measurement noise is left out
    (it does not change a linearisation). Saturation is identity inside the limits; an
    active limit is reported.

OF-MPC
    A discrete-time controller (QP each period ``h``): it is linearised through its
    unconstrained first move (``OutputFeedbackMpcController.unconstrained_gain``), with the
    plant linearised by Drake and discretised with a zero-order hold at ``h``
    (:func:`ofmpc_linear_model`). The result is a discrete :class:`LinearModel`
    (``dt = h``); outputs are sampled at ``t_k+`` (just after the update); disturbances are
    treated as held over a period (their ZOH equivalent).

Drake 1.51 pitfalls handled here: ``Linearize`` on discrete or abstract state surfaces as
``SystemExit`` in pydrake, so the context is checked first (:class:`DiscreteStateError`);
``Linearize`` segfaults on an output with no dependence on state or input, so every
exported output vector carries a guard row (the drum speed) that is dropped afterwards,
and :func:`linearize` checks the dependence numerically on diagrams it did not build.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.primitives import RandomSource

from sgo_drake.diagrams.taps import APPLIED_TORQUE_SIDES, Taps, check_applied_torque
from sgo_drake.params import check_choice, SgoParams
from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController

# the parts, each in its own module; re-exported so that one import gives the analysis API
from sgo_drake.analysis.linear_model import (  # noqa: F401
    DiscreteStateError, LinearizationError, LinearModel, NoEquilibriumError,
    NotAnEquilibriumError, close_loop)
from sgo_drake.analysis.operating_points import (  # noqa: F401
    check_linearizable, continuous_state_names, continuous_states_by_path, eval_port,
    linearize, plant_value, snapshot, snapshot_time, trim)
from sgo_drake.analysis.plant_linear import (  # noqa: F401
    SampledDataModel, discretize_zoh, linearize_plant, ofmpc_linear_model,
    ofmpc_sampled_data_model)

__all__ = [
    "APPLIED_TORQUE_SIDES", "BREAK_SIGNALS", "DEFAULT_OPERATING_TIME", "INJECTIONS",
    "DiscreteStateError", "LinearizationError", "LinearModel", "NoEquilibriumError",
    "NotAnEquilibriumError", "SampledDataModel", "analysis_loop", "check_linearizable",
    "close_loop", "closed_loop_signals", "continuous_state_names",
    "continuous_states_by_path", "discretize_zoh", "eval_port", "linearize",
    "linearize_closed_loop", "linearize_plant", "linearize_rebuilt", "loop_transfer_from",
    "loop_transfer_model",
    "noise_free_params", "ofmpc_linear_model", "ofmpc_sampled_data_model", "plant_value",
    "snapshot", "snapshot_time", "trim"]

#: Additive injection points of :func:`analysis_loop` (see the module docstring).
INJECTIONS = ("d", "d_load", "tau_in", "n_omega")

#: Signals at which the loop can be broken.
BREAK_SIGNALS = ("tau", "omega")

#: Default snapshot time of the descent's loop analysis (s): after T_p and T_o, before
#: touchdown.
DEFAULT_OPERATING_TIME = 0.2

# --------------------------------------------------------------------------------------
# The analysis loop: the loop's own builder, with injection and break points.


def noise_free_params(params: SgoParams, notes: list) -> SgoParams:
    s = params.sensors
    if s.omega_noise_std > 0 or s.force_noise_std > 0:
        notes.append("measurement noise left out (it does not change the linearisation)")
        return dataclasses.replace(params, sensors=dataclasses.replace(
            s, omega_noise_std=0.0, force_noise_std=0.0))
    return params


def _smooth_nominal(nominal: SgoParams, notes: list) -> SgoParams:
    if nominal.descent.law == "strict":
        notes.append("PdTRC strict law (eq. 20) is not differentiable at w = 0: linearised "
                     f"with the boundary-layer law (eq. 22, eta_bl = "
                     f"{nominal.descent.eta_bl:g} rad/s), identical for |w| >= eta_bl")
        return dataclasses.replace(nominal, descent=dataclasses.replace(
            nominal.descent, law="boundary_layer"))
    return nominal


def analysis_loop(closed_loop, inputs=(), outputs=(), break_signal: str | None = None,
                  applied_torque: str = "plant", smooth_laws: bool = True):
    """``closed_loop`` (a descent loop) rebuilt by its own builder with analysis taps.

    Args:
        closed_loop: a ``ClosedLoop`` of :func:`~sgo_drake.diagrams.descent.build_descent`.
        inputs: names (``INJECTIONS``, or the break signal) exported, in order, as the
            elements of one vector input ``u``.
        outputs: signal names exported, in order, as the elements of output ``y`` (plus a
            guard element, see the module docstring).
        break_signal: None (closed loop), ``"tau"`` or ``"omega"``.
        applied_torque: ``"plant"`` (default) or ``"controller"``: the side of the torque
            the controllers' ``tau_applied`` inputs measure.
        smooth_laws: replace PdTRC's strict law by its boundary-layer law (for Linearize).

    Measurement noise is left out (an injection named twice is refused by ``Taps``).
    Returns the rebuilt ``ClosedLoop``: ``taps`` names the
    exported ``u`` and ``y`` elements, ``notes`` what was changed for the analysis.
    """
    if closed_loop.phase != "descent":
        raise ValueError(f"analysis_loop takes a descent loop; this one is a "
                         f"{closed_loop.phase!r} loop (sgo_drake.analysis.landing_linear "
                         "analyses the landing and the mission)")
    if break_signal is not None and break_signal not in BREAK_SIGNALS:
        raise ValueError(f"break_signal = {break_signal!r} is invalid: allowed values are "
                         f"None, {', '.join(BREAK_SIGNALS)}")
    check_applied_torque(applied_torque)
    allowed = INJECTIONS + ((break_signal,) if break_signal else ())
    for name in inputs:
        if name not in allowed:
            raise ValueError(f"input {name!r} is invalid: allowed inputs are "
                             f"{', '.join(allowed)}")
    if break_signal == "omega" and "n_omega" in inputs:
        raise ValueError("n_omega has no meaning with the loop broken at omega")
    if break_signal and break_signal not in inputs:
        raise ValueError(f"the loop is broken at {break_signal!r}: export it (inputs=)")
    notes = list(closed_loop.notes)
    true = noise_free_params(closed_loop.params, notes)
    nominal = closed_loop.nominal
    if smooth_laws:
        nominal = _smooth_nominal(nominal, notes)
    loop = closed_loop.rebuild(params=true, nominal=nominal, meshcat=None,
                               taps=Taps(inputs, outputs, break_signal, applied_torque))
    loop.notes = notes
    return loop


def _smoothing_notes(loop, ctx) -> list:
    notes = []
    p = loop.nominal
    if loop.controller == "pdtrc":
        from sgo_drake.systems.pdt_descent_controller import boundary_layer_gain

        w = loop.signal("omega_error", ctx) if loop.taps.break_signal != "omega" else (
            loop.signal("omega_meas", ctx) - loop.signal("omega_ref", ctx))
        eta = p.descent.eta_bl
        if abs(w) < eta:
            notes.append(f"PdTRC inside its boundary layer (|w| = {abs(w):.3g} < eta_bl = "
                         f"{eta:g} rad/s): eq. (22) is linear there, gain K_bl = "
                         f"{boundary_layer_gain(p.rig, p.descent):.6g} N m s/rad")
        else:
            notes.append(f"PdTRC outside its boundary layer (|w| = {abs(w):.3g} >= eta_bl = "
                         f"{eta:g} rad/s): Taylor model of the nonlinear branch of eq. (22)")
    obs = loop.systems.get("observer")
    if obs is not None and hasattr(obs, "d_ap"):
        sub = obs.GetMyContextFromRoot(ctx)
        e = float(obs.d_hat_value(sub) - obs.d_ap(sub))
        notes.append(f"PdTDO error e = {e:.3g} N m at the operating point; law "
                     f"{p.observer.gain_form!r}, differentiable at e = 0 (literal slope G/eps_o)")
    if loop.controller == "ffpid":
        notes.append("FF-PID: linear law; its back-calculation anti-windup path is closed "
                     f"through tau_applied ({loop.taps.applied_torque} side)")
    if loop.params.sensors.saturate_torque:
        lim = loop.params.limits
        tau_c = loop.signal("tau_command", ctx)
        if not lim.tau_min < tau_c < lim.tau_max:
            notes.append(f"WARNING: the torque saturation is active (tau_command = {tau_c:.4g} "
                         f"N m outside ({lim.tau_min:g}, {lim.tau_max:g})): the loop is open "
                         "at this operating point")
        else:
            notes.append(f"torque saturation inactive (tau_command = {tau_c:.4g} N m)")
    return notes


def linearize_rebuilt(src_loop, src_context, tapped, break_value: float | None = None, *,
                      allow_non_equilibrium: bool = False,
                      equilibrium_tolerance: float = 1e-6):
    """The one linearisation driver of every phase: ``tapped`` (``src_loop`` rebuilt with
    taps, :meth:`~sgo_drake.diagrams.loop.ClosedLoop.rebuild`) linearised between its
    ``u`` and ``y`` at the state of ``src_context``, the cut signal (if the taps break the
    loop) held at ``break_value``. Returns (model, the tapped loop's context)."""
    ctx = tapped.create_context()
    src_loop.transfer_state(src_context, tapped, ctx)
    taps = tapped.taps
    u0 = np.zeros(len(taps.inputs))
    if taps.break_signal is not None:
        u0[taps.inputs.index(taps.break_signal)] = break_value
    taps.fix(tapped.diagram, ctx, u0)
    check_linearizable(tapped.diagram, ctx)
    model = linearize(tapped.diagram, ctx, "u" if taps.inputs else None,
                      "y" if taps.outputs else None,
                      allow_non_equilibrium=allow_non_equilibrium,
                      equilibrium_tolerance=equilibrium_tolerance, input_names=taps.inputs,
                      output_names=taps.output_names, guarded=bool(taps.outputs))
    return model, ctx


def linearize_closed_loop(closed_loop, context=None, inputs=("d",), outputs=("force_error",),
                          *, t: float | None = None, break_signal: str | None = None,
                          applied_torque: str = "plant", allow_non_equilibrium: bool = False,
                          equilibrium_tolerance: float = 1e-6) -> LinearModel:
    """Linear model of a descent closed loop between injection points and signals.

    Args:
        closed_loop: a ``ClosedLoop`` of ``build_descent`` (or its :func:`analysis_loop`).
        context: the operating point, a context of ``closed_loop.diagram`` (e.g. from
            :func:`snapshot`); or give ``t`` instead.
        inputs: names in ``INJECTIONS`` (and the break signal if ``break_signal``).
        outputs: signal names (see the module docstring); with ``break_signal`` also
            ``tau_return`` / ``omega_return``.
        t: snapshot time: simulate to ``t`` and linearise there (along the trajectory).
        break_signal: None (closed loop), ``"tau"`` or ``"omega"`` (module docstring).
        applied_torque: ``"plant"`` or ``"controller"`` (module docstring).
        allow_non_equilibrium: accept a context that is not an equilibrium and not a
            snapshot (first-order Taylor model).

    The OF-MPC (controller ``"ofmpc"``) gives a discrete LinearModel from
    :func:`ofmpc_linear_model`. Raises :class:`DiscreteStateError` for other discrete or
    abstract state and :class:`NotAnEquilibriumError` as described.
    """
    if (context is None) == (t is None):
        raise ValueError("linearize_closed_loop needs exactly one of context= or t= "
                         "(the snapshot time)")
    if t is not None:
        context = snapshot(closed_loop, t)
    snap_t = snapshot_time(closed_loop, context)
    controller = closed_loop.controller
    if controller == "ofmpc":
        check_linearizable(closed_loop.diagram, context,
                           ignore=(OutputFeedbackMpcController, RandomSource))
        return ofmpc_linear_model(closed_loop.params, closed_loop.scenario,
                                  closed_loop.plant.variant, nominal=closed_loop.nominal,
                                  inputs=inputs, outputs=outputs, break_signal=break_signal,
                                  applied_torque=applied_torque, closed_loop=closed_loop,
                                  context=context)
    check_linearizable(closed_loop.diagram, context, ignore=(RandomSource,))
    inputs, outputs = list(inputs), list(outputs)
    if break_signal is not None and break_signal not in inputs:
        inputs = inputs + [break_signal]
    loop = analysis_loop(closed_loop, inputs, outputs, break_signal, applied_torque)
    model, ctx = linearize_rebuilt(
        closed_loop, context, loop,
        None if break_signal is None else plant_value(closed_loop, context, break_signal),
        allow_non_equilibrium=allow_non_equilibrium or snap_t is not None,
        equilibrium_tolerance=equilibrium_tolerance)
    model.notes = (model.notes + loop.notes + _smoothing_notes(loop, ctx)
                   + ([f"snapshot of the trajectory at t = {snap_t:g} s"]
                      if snap_t is not None else [])
                   + ([f"loop broken at {break_signal!r}; tau_applied measured on the "
                       f"{applied_torque} side"] if break_signal else []))
    return model


def loop_transfer_model(closed_loop, context=None, break_signal: str = "tau", *,
                        t: float | None = None, applied_torque: str = "plant",
                        allow_non_equilibrium: bool = False) -> LinearModel:
    """The loop transfer ``L`` broken at ``break_signal``, as a SISO LinearModel.

    Input ``break_signal`` (the plant-side value), output ``L``: minus the returned
    signal, so that ``C (sI - A)^-1 B + D = L`` and the loop closes as ``1 + L = 0``.
    """
    check_choice("break_signal", break_signal, BREAK_SIGNALS)
    if closed_loop.controller == "ofmpc" and break_signal != "tau":
        raise LinearizationError("the OF-MPC's discrete model is broken at 'tau' only")
    model = linearize_closed_loop(closed_loop, context, inputs=[break_signal],
                                  outputs=[f"{break_signal}_return"], t=t,
                                  break_signal=break_signal, applied_torque=applied_torque,
                                  allow_non_equilibrium=allow_non_equilibrium)
    return loop_transfer_from(model, break_signal)


def loop_transfer_from(broken: LinearModel, break_signal: str) -> LinearModel:
    """``L = -d(<break_signal>_return)/d(<break_signal>)`` from the SISO model of a loop cut
    at ``break_signal`` (input the cut signal, output its return)."""
    return LinearModel(broken.A, broken.B, -broken.C, -broken.D, broken.state_names,
                       [break_signal], ["L"], broken.dt,
                       broken.notes + [f"L = -d({break_signal}_return)/d({break_signal})"],
                       broken.operating_point)


# --------------------------------------------------------------------------------------
# The command.


def closed_loop_signals(controller: str):
    """(inputs, outputs) of the descent's closed-loop model in ``closed_loop.npz``."""
    outputs = ["omega_error", "velocity_error", "force_error", "tau"]
    if controller in ("pdtrc", "ofmpc"):
        outputs.append("d_hat")
    return ["tau_in", "d", "d_load"], outputs
