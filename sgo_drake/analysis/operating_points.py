"""Operating points of a diagram and Drake's ``Linearize`` at one.

Contexts and the continuous-state names of a diagram, the checks made before Drake's
``Linearize`` (discrete or abstract state aborts it in pydrake), :func:`snapshot` (a
closed loop simulated to ``t``), :func:`trim` (an equilibrium by scipy) and
:func:`linearize` (Drake ``Linearize`` at an equilibrium, ``FirstOrderTaylorApproximation``
elsewhere, with the output-dependence check that keeps Drake 1.51 from crashing). The
descent analysis built on them is :mod:`sgo_drake.analysis.linear`.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import (Diagram, InputPortIndex, InputPortSelection,
                                       OutputPortIndex, OutputPortSelection)
from pydrake.systems.primitives import (FirstOrderTaylorApproximation, Linearize, RandomSource,
                                        ZeroOrderHold_)

from sgo_drake.analysis.linear_model import (DiscreteStateError, LinearizationError,
                                             LinearModel, NoEquilibriumError,
                                             NotAnEquilibriumError)
from sgo_drake.analysis.simulate import copy_simulator_config
from sgo_drake.diagrams.loop import leaf_contexts
from sgo_drake.systems.pdt_observer import SAMPLED_LINEARIZATION_HINT


# --------------------------------------------------------------------------------------
# Contexts, state names and checks.


def eval_port(diagram, port, root_context) -> float:
    """The scalar value of an internal output ``port`` of ``diagram`` in ``root_context``."""
    return float(port.Eval(port.get_system().GetMyContextFromRoot(root_context))[0])


def continuous_states_by_path(diagram, root_context) -> dict:
    """Subsystem path -> its continuous state vector, for every leaf that has one (the
    ``state`` argument of :func:`linearize_plant`)."""
    return {path: sub.get_continuous_state_vector().CopyToVector()
            for path, _, sub in leaf_contexts(diagram, root_context)
            if sub.num_continuous_states()}


def continuous_state_names(system) -> list:
    """Names ``"<subsystem>.<state>"`` of the continuous state vector of ``system``; the
    state names are the ones each system declares (its ``state_names``), ``x[j]`` else.

    The order is Drake's (a diagram stacks all q, then all v, then all z); it is found by
    writing markers into each subsystem's state, not assumed.
    """
    ctx = system.CreateDefaultContext()
    n = ctx.num_continuous_states()
    if n == 0:
        return []
    names = {}
    marker = 1.0
    leaves = [(path, leaf, sub) for path, leaf, sub in leaf_contexts(system, ctx)
              if sub.num_continuous_states()]
    shown = _short_paths([path for path, _, _ in leaves])
    for path, leaf, sub in leaves:
        k = sub.num_continuous_states()
        local = getattr(leaf, "state_names", None) or ()  # declared by the system
        values = []
        for j in range(k):
            label = local[j] if j < len(local) else f"x[{j}]"
            names[marker] = f"{shown[path]}.{label}" if isinstance(system, Diagram) else label
            values.append(marker)
            marker += 1.0
        sub.SetContinuousState(np.array(values))
    vec = ctx.get_continuous_state_vector().CopyToVector()
    return [names.get(float(v), f"x[{i}]") for i, v in enumerate(vec)]


def _short_paths(paths: list) -> dict:
    """Each subsystem path shortened to its shortest unique tail (``rig/motor_drum`` ->
    ``motor_drum`` while no other leaf is called that): a block adds no word to the state
    names of its parts."""
    out = {}
    for path in paths:
        parts = path.split("/")
        for n in range(1, len(parts) + 1):
            tail = "/".join(parts[-n:])
            if sum(p == tail or p.endswith("/" + tail) for p in paths) == 1:
                out[path] = tail
                break
        else:
            out[path] = path
    return out


def _instantiations(template) -> tuple:
    """Every scalar-type class of a pydrake template (float, AutoDiffXd, Expression)."""
    return tuple(template[params] for params in template.param_list)



#: Hints for the state of Drake's own systems (ours declare ``linearization_hint``).
_DRAKE_HINTS = (
    (_instantiations(ZeroOrderHold_), SAMPLED_LINEARIZATION_HINT),
    ((RandomSource,), "measurement noise: set params.sensors.*_noise_std = 0 (noise does "
                      "not change a linearisation)"),
)


def _hint(leaf):
    """What to do about the discrete or abstract state ``leaf`` holds, or None."""
    hint = getattr(leaf, "linearization_hint", None)
    if hint is not None:
        return hint
    for classes, text in _DRAKE_HINTS:
        if isinstance(leaf, classes):
            return text
    return None


def _state_holders(system, context, ignore=()):
    holders = []
    for path, leaf, sub in leaf_contexts(system, context):
        nd, na = sub.num_discrete_state_groups(), sub.num_abstract_states()
        if (nd or na) and not isinstance(leaf, tuple(ignore)):
            holders.append((path, leaf, nd, na))
    return holders


def check_linearizable(system, context, ignore=()) -> None:
    """Raise :class:`DiscreteStateError` if ``context`` holds discrete or abstract state.

    Drake's ``Linearize`` refuses such a system, and pydrake reports that as
    ``SystemExit`` (which ``except Exception`` does not catch); this check comes first.
    ``ignore``: classes whose state is known to be irrelevant to the caller.
    """
    if context.num_discrete_state_groups() == 0 and context.num_abstract_states() == 0:
        return
    holders = _state_holders(system, context, ignore)
    if not holders:
        return
    parts = [f"{path} ({leaf.GetSystemType()}: {nd} discrete group(s), {na} abstract)"
             for path, leaf, nd, na in holders]
    hints = []
    for _, leaf, _, _ in holders:
        hint = _hint(leaf)
        if hint and hint not in hints:
            hints.append(hint)
    generic = ("Drake linearises continuous-time systems only: fix the phase on an input "
               "(PhaseSupervisor(mode='input')) or linearise the sampled controller's "
               "continuous counterpart (params.sensors.sample_period = 0)")
    raise DiscreteStateError(
        "cannot linearise: the diagram holds discrete or abstract state in "
        + "; ".join(parts) + ". " + generic + "." + ("" if not hints else
                                                    " Here: " + "; ".join(hints) + "."))


def _derivatives(system, context) -> np.ndarray:
    if context.num_continuous_states() == 0:
        return np.zeros(0)
    return system.EvalTimeDerivatives(context).CopyToVector()


def _not_equilibrium_message(names, xdot, tol, has_reference):
    order = np.argsort(-np.abs(xdot))[:3]
    worst = ", ".join(f"d({names[i]})/dt = {xdot[i]:.4g}" for i in order if abs(xdot[i]) > tol)
    ramp = (" The descent reference ramps (omega_ref = -a_r t / R), so a descent loop has "
            "no equilibrium." if has_reference else "")
    return (f"the context is not an equilibrium ({worst}; tolerance {tol:g}) and no "
            f"snapshot time was given.{ramp} Linearise along the trajectory: pass t= "
            "(or a context from snapshot(closed_loop, t)), or allow_non_equilibrium=True for "
            "a first-order Taylor model x_dot = f0 + A dx + B du about this context "
            "(FirstOrderTaylorApproximation).")


def _has_reference(system) -> bool:
    from sgo_drake.systems.descent_reference import DescentReference_

    references = _instantiations(DescentReference_)
    if not isinstance(system, Diagram):
        return isinstance(system, references)
    ctx = system.CreateDefaultContext()
    return any(isinstance(leaf, references) for _, leaf, _ in leaf_contexts(system, ctx))


# --------------------------------------------------------------------------------------
# Operating points.

def snapshot(closed_loop, t: float, config=None):
    """The context of ``closed_loop`` after simulating from its initial state to ``t``.

    The descent is linearised along its trajectory at this context. ``config`` (a
    ``SimulatorConfig``) defaults to the scenario's. The context is a clone owned by the
    caller; the loop records it (``closed_loop.snapshot_times``), so that
    :func:`linearize_closed_loop` recognises it as a snapshot (no equilibrium needed).
    """
    if not (isinstance(t, (int, float)) and math.isfinite(t) and t >= 0):
        raise ValueError(f"snapshot t = {t!r} is invalid: allowed range is [0, inf) s")
    if closed_loop.taps is not None and closed_loop.taps.break_signal:
        raise ValueError("snapshot needs a closed loop; this loop is broken at "
                         f"{closed_loop.taps.break_signal!r}")
    context = closed_loop.create_context()
    if t > 0:
        cfg = copy_simulator_config(closed_loop.scenario.simulator_config
                                    if config is None else config)
        simulator = Simulator(closed_loop.diagram, context)
        ApplySimulatorConfig(cfg, simulator)
        context.SetAccuracy(cfg.accuracy)
        simulator.Initialize()
        simulator.AdvanceTo(float(t))
        context = simulator.get_context().Clone()
    closed_loop.snapshot_times[context] = float(t)
    return context


def snapshot_time(closed_loop, context):
    """The time ``t`` if ``context`` came from :func:`snapshot` of ``closed_loop``, else
    None."""
    try:
        return closed_loop.snapshot_times.get(context)
    except TypeError:  # not weak-referenceable: not a snapshot
        return None


def _resolve_states(names, keys, what="state"):
    if keys is None:
        return list(range(len(names)))
    out = []
    for k in keys:
        if isinstance(k, (int, np.integer)):
            out.append(int(k))
            continue
        matches = [i for i, n in enumerate(names) if n == k or n.split(".")[-1] == k]
        if len(matches) != 1:
            raise ValueError(f"trim: {what} {k!r} is {'ambiguous' if matches else 'unknown'}; "
                             f"states are {', '.join(names)}")
        out.append(matches[0])
    return out


def trim(diagram, context, free_states=None, free_inputs=(), residual_states=None,
         tol: float = 1e-8):
    """An equilibrium near ``context``: continuous derivatives zero, solved with scipy.

    Args:
        diagram: the system (any Drake system with continuous state).
        context: its context, the starting guess; exported inputs must be fixed.
        free_states: states the solver may move (names as in
            :func:`continuous_state_names`, a suffix like ``"omega"``, or indices);
            all by default, the others keep their values.
        free_inputs: names of exported vector input ports the solver may move.
        residual_states: derivatives that must vanish (default all).
        tol: largest allowed ``|x_dot|`` at the solution.

    Returns a new context at the equilibrium. Raises :class:`NoEquilibriumError` (a
    ValueError) when the smallest reachable derivatives exceed ``tol``, and
    :class:`DiscreteStateError` for discrete or abstract state.
    """
    check_linearizable(diagram, context)
    names = continuous_state_names(diagram)
    ctx = context.Clone()
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    free = _resolve_states(names, free_states)
    resid = _resolve_states(names, residual_states)
    ports = [diagram.GetInputPort(n) for n in free_inputs]
    u_start = [np.array(p.Eval(ctx), float) for p in ports]
    sizes = [p.size() for p in ports]
    z0 = np.concatenate([x0[free]] + u_start) if (free or ports) else np.zeros(0)
    if z0.size == 0:
        raise ValueError("trim: nothing is free (give free_states or free_inputs)")

    def apply(z):
        x = x0.copy()
        x[free] = z[:len(free)]
        ctx.SetContinuousState(x)
        k = len(free)
        for p, m in zip(ports, sizes):
            p.FixValue(ctx, z[k:k + m])
            k += m

    def residual(z):
        apply(z)
        return _derivatives(diagram, ctx)[resid]

    scale = np.maximum(1.0, np.abs(z0))
    sol = scipy.optimize.least_squares(residual, z0, x_scale=scale, xtol=1e-15, ftol=1e-15,
                                       gtol=1e-15, max_nfev=200 * (z0.size + 1))
    res = residual(sol.x)
    worst = float(np.max(np.abs(res))) if res.size else 0.0
    if not worst <= tol:
        i = int(np.argmax(np.abs(res)))
        hint = (" The descent reference ramps (omega_ref = -a_r t / R): a descent loop has "
                "no equilibrium; linearise it along its trajectory with snapshot(closed_loop, "
                "t) or linearize_closed_loop(..., t=...)." if _has_reference(diagram) else "")
        raise NoEquilibriumError(
            f"trim: no equilibrium exists with free states "
            f"[{', '.join(names[j] for j in free)}] and free inputs [{', '.join(free_inputs)}]"
            f": the smallest derivatives reached leave d({names[resid[i]]})/dt = "
            f"{res[i]:.4g} (tolerance {tol:g}).{hint}")
    apply(sol.x)
    return ctx


# --------------------------------------------------------------------------------------
# Linearisation at an operating point.


def _output_depends(system, context, output_port, input_port) -> bool:
    """True if some element of the output moves when a state or input element moves."""
    ctx = context.Clone()
    y0 = np.array(output_port.Eval(ctx), float)
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    for i in range(x0.size):
        x = x0.copy()
        x[i] += 1e-6 * (1.0 + abs(x0[i]))
        ctx.SetContinuousState(x)
        if np.any(np.array(output_port.Eval(ctx), float) != y0):
            return True
    ctx.SetContinuousState(x0)
    if input_port is not None:
        u0 = np.array(input_port.Eval(ctx), float)
        for i in range(u0.size):
            u = u0.copy()
            u[i] += 1e-6 * (1.0 + abs(u0[i]))
            input_port.FixValue(ctx, u)
            if np.any(np.array(output_port.Eval(ctx), float) != y0):
                return True
    return False


def linearize(system, context, input_port=None, output_port=None, *,
              allow_non_equilibrium: bool = False, equilibrium_tolerance: float = 1e-6,
              input_names=None, output_names=None, check_output=True,
              guarded: bool = False) -> LinearModel:
    """Linearise ``system`` at ``context`` between one exported input and output port.

    ``input_port`` / ``output_port``: a port index or name of ``system`` (None: none).
    At an equilibrium (``|x_dot| <= equilibrium_tolerance``) Drake's ``Linearize`` is used;
    elsewhere :class:`NotAnEquilibriumError` is raised unless ``allow_non_equilibrium``
    (then ``FirstOrderTaylorApproximation``, with ``f0`` in ``operating_point["xdot0"]``).
    Raises :class:`DiscreteStateError` first if the context holds discrete or abstract
    state, and :class:`LinearizationError` for an output with no dependence on state or
    input (Drake 1.51 would segfault).

    The one place the segfault is worked around: ``guarded`` says the output's last
    element is the guard :func:`~sgo_drake.diagrams.taps.export_signals` appends (a signal
    that surely depends on the state, so Drake's ``Linearize`` has something to
    differentiate); the dependence check is then skipped and the guard dropped from the
    model. ``tests/analysis/test_linearize_guard.py`` shows the crash on the installed
    Drake; when it stops crashing the guard can go.
    """
    check_linearizable(system, context)
    iport = None if input_port is None else (
        system.GetInputPort(input_port) if isinstance(input_port, str)
        else system.get_input_port(int(input_port)))
    oport = None if output_port is None else (
        system.GetOutputPort(output_port) if isinstance(output_port, str)
        else system.get_output_port(int(output_port)))
    if iport is not None and not iport.HasValue(context):
        raise LinearizationError(f"input port {iport.get_name()!r} has no value in the "
                                 "context: fix it at the operating value")
    if check_output and not guarded and oport is not None and \
            not _output_depends(system, context, oport, iport):
        raise LinearizationError(
            f"output port {oport.get_name()!r} does not depend on the state or the input at "
            "this operating point (a constant source?): Drake 1.51's Linearize would crash "
            "on it; choose outputs that depend on state or input")
    xdot = _derivatives(system, context)
    names = continuous_state_names(system)
    equilibrium = bool(np.all(np.abs(xdot) <= equilibrium_tolerance))
    if not equilibrium and not allow_non_equilibrium:
        raise NotAnEquilibriumError(_not_equilibrium_message(
            names, xdot, equilibrium_tolerance, _has_reference(system)))
    in_sel = InputPortSelection.kNoInput if iport is None else InputPortIndex(iport.get_index())
    out_sel = OutputPortSelection.kNoOutput if oport is None else \
        OutputPortIndex(oport.get_index())
    if equilibrium:
        lin = Linearize(system, context, in_sel, out_sel,
                        equilibrium_check_tolerance=max(equilibrium_tolerance, 1e-300))
    else:
        lin = FirstOrderTaylorApproximation(system, context, in_sel, out_sel)
    n = len(names)
    m = 0 if iport is None else iport.size()
    p = 0 if oport is None else oport.size()
    A = np.asarray(lin.A()).reshape(n, n)
    B = np.asarray(lin.B()).reshape(n, m)
    C = np.asarray(lin.C()).reshape(p, n)
    D = np.asarray(lin.D()).reshape(p, m)
    u0 = np.array(iport.Eval(context), float) if iport is not None else np.zeros(0)
    y0 = np.array(oport.Eval(context), float) if oport is not None else np.zeros(0)
    input_names = list(input_names) if input_names is not None else [f"u[{i}]" for i in range(m)]
    output_names = list(output_names) if output_names is not None else \
        [f"y[{i}]" for i in range(p)]
    notes = [("equilibrium: Drake Linearize" if equilibrium else
              "not an equilibrium: first-order Taylor model (FirstOrderTaylorApproximation), "
              f"max |x_dot| = {np.max(np.abs(xdot)):.4g} at the operating point")]
    op = {"t": float(context.get_time()),
          "x0": context.get_continuous_state_vector().CopyToVector() if n else np.zeros(0),
          "u0": u0, "y0": y0, "xdot0": xdot}
    model = LinearModel(A, B, C, D, names, input_names, output_names, 0.0, notes, op)
    return model.select(outputs=list(range(p - 1))) if guarded and p else model


def plant_value(closed_loop, context, signal):
    """The closed-loop value of the break signal at ``context`` (applied torque or speed)."""
    drum = closed_loop.plant.motor_drum
    sub = drum.GetMyContextFromRoot(context)
    if signal == "tau":
        return float(drum.GetInputPort("tau").Eval(sub)[0])
    return float(drum.GetOutputPort("omega").Eval(sub)[0])
