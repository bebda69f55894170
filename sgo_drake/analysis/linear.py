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
import math
import weakref
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import (Diagram, DiagramBuilder, InputPortIndex,
                                       InputPortSelection, OutputPortIndex,
                                       OutputPortSelection)
from pydrake.systems.primitives import (ConstantVectorSource, Demultiplexer,
                                        FirstOrderTaylorApproximation, Linearize)

from sgo_drake.analysis.simulate import copy_simulator_config
from sgo_drake.diagrams.plant import add_plant, descent_equilibrium
from sgo_drake.diagrams.taps import APPLIED_TORQUE_SIDES, Taps, add_error_signals, export_signals
from sgo_drake.params import check_choice, SgoParams, operating_point
from sgo_drake.systems.descent_reference import DescentReference

#: Additive injection points of :func:`analysis_loop` (see the module docstring).
INJECTIONS = ("d", "d_load", "tau_in", "n_omega")

#: Signals at which the loop can be broken.
BREAK_SIGNALS = ("tau", "omega")

#: Default snapshot time of the descent's loop analysis (s): after T_p and T_o, before
#: touchdown.
DEFAULT_OPERATING_TIME = 0.2


# --------------------------------------------------------------------------------------
# Errors.


class LinearizationError(ValueError):
    """A closed loop cannot be linearised as asked (the message says what to do)."""


class DiscreteStateError(LinearizationError):
    """The diagram holds discrete or abstract state (Drake's Linearize would abort)."""


class NotAnEquilibriumError(LinearizationError):
    """The context is not an equilibrium and no snapshot time was given."""


class NoEquilibriumError(LinearizationError):
    """:func:`trim` found no state and input with zero derivatives."""


# --------------------------------------------------------------------------------------
# The linear model.


@dataclass
class LinearModel:
    """``x' = A x + B u, y = C x + D u`` in deviations from an operating point.

    ``dt = 0``: continuous time (``x' = dx/dt``). ``dt > 0``: discrete time with period
    ``dt`` (``x' = x[k+1]``); frequency responses use ``z = exp(j w dt)``. ``notes`` say
    which smoothing and which operating point were used; ``operating_point`` holds ``t``,
    ``x0``, ``u0``, ``y0`` and ``xdot0`` (the Taylor model's ``f0``, ~0 at an equilibrium).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: list
    input_names: list
    output_names: list
    dt: float = 0.0
    notes: list = field(default_factory=list)
    operating_point: dict = field(default_factory=dict)

    def __post_init__(self):
        self.A = np.atleast_2d(np.asarray(self.A, float)).reshape(len(self.state_names),
                                                                  len(self.state_names))
        n, m, p = len(self.state_names), len(self.input_names), len(self.output_names)
        self.B = np.asarray(self.B, float).reshape(n, m)
        self.C = np.asarray(self.C, float).reshape(p, n)
        self.D = np.asarray(self.D, float).reshape(p, m)
        self.state_names = list(self.state_names)
        self.input_names = list(self.input_names)
        self.output_names = list(self.output_names)

    # -- facts ----------------------------------------------------------------------

    @property
    def is_discrete(self) -> bool:
        return self.dt > 0

    @property
    def nyquist_rad_s(self) -> float:
        """pi / dt for a discrete model, inf for a continuous one."""
        return math.pi / self.dt if self.is_discrete else math.inf

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (1/s, or z for a discrete model)."""
        return np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)

    def s_poles(self) -> np.ndarray:
        """Poles in the s-plane (1/s); ``log(z) / dt`` for a discrete model."""
        p = self.poles()
        if not self.is_discrete:
            return p
        with np.errstate(divide="ignore"):
            return np.log(p.astype(complex)) / self.dt

    def _index(self, names, key, what):
        if isinstance(key, (int, np.integer)):
            return int(key)
        try:
            return names.index(key)
        except ValueError:
            raise KeyError(f"no {what} {key!r}; {what}s are {', '.join(names)}") from None

    def input_index(self, name) -> int:
        return self._index(self.input_names, name, "input")

    def output_index(self, name) -> int:
        return self._index(self.output_names, name, "output")

    # -- frequency response ---------------------------------------------------------

    def evaluate(self, s) -> np.ndarray:
        """``C (s I - A)^-1 B + D`` at complex points ``s`` (z for discrete): (p, m, N)."""
        s = np.atleast_1d(np.asarray(s, complex))
        n = self.A.shape[0]
        if n == 0:
            return np.repeat(self.D[:, :, None].astype(complex), s.size, axis=2)
        M = s[:, None, None] * np.eye(n)[None] - self.A[None]
        X = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (s.size,) + self.B.shape))
        H = np.einsum("pn,knm->pmk", self.C, X) + self.D[:, :, None]
        return H

    def points(self, freq) -> np.ndarray:
        """``j w`` (continuous) or ``exp(j w dt)`` (discrete) for frequencies w (rad/s)."""
        w = np.asarray(freq, float)
        return np.exp(1j * w * self.dt) if self.is_discrete else 1j * w

    def frequency_response(self, freq, input=None, output=None) -> np.ndarray:
        """Response at ``freq`` (rad/s): 1-D if ``input`` and ``output`` are given (names or
        indices; a SISO model needs neither), else (n_outputs, n_inputs, n_freq)."""
        H = self.evaluate(self.points(freq))
        if input is None and output is None and H.shape[:2] != (1, 1):
            return H
        i = 0 if input is None else self.input_index(input)
        o = 0 if output is None else self.output_index(output)
        out = H[o, i]
        return out if np.ndim(freq) else out[0]

    def transfer(self, output=None, input=None):
        """The SISO response ``w -> H(j w)`` (callable on floats or arrays)."""
        o = 0 if output is None else self.output_index(output)
        i = 0 if input is None else self.input_index(input)

        def H(w):
            val = self.evaluate(self.points(np.atleast_1d(w)))[o, i]
            return val if np.ndim(w) else val[0]

        return H

    # -- derived models -------------------------------------------------------------

    def select(self, inputs=None, outputs=None) -> "LinearModel":
        """The model restricted to some inputs and outputs (names or indices)."""
        ii = list(range(len(self.input_names))) if inputs is None else \
            [self.input_index(n) for n in inputs]
        oo = list(range(len(self.output_names))) if outputs is None else \
            [self.output_index(n) for n in outputs]
        op = dict(self.operating_point)
        for key, picked, n in (("u0", ii, len(self.input_names)),
                               ("y0", oo, len(self.output_names))):
            if key in op and np.size(op[key]) == n:  # the operating values follow
                op[key] = np.asarray(op[key])[picked]
        return LinearModel(self.A, self.B[:, ii], self.C[oo], self.D[np.ix_(oo, ii)],
                           self.state_names, [self.input_names[i] for i in ii],
                           [self.output_names[o] for o in oo], self.dt, list(self.notes), op)

    def zeros(self, output=None, input=None) -> np.ndarray:
        """Zeros of one SISO channel (1/s, or z), from ``scipy.signal.ss2zpk``."""
        import scipy.signal

        m = self.select([0 if input is None else input], [0 if output is None else output])
        if m.A.size == 0:
            return np.zeros(0, complex)
        z, _, _ = scipy.signal.ss2zpk(m.A, m.B, m.C, m.D)
        return np.asarray(z, complex)

    # -- files ----------------------------------------------------------------------

    def to_npz(self, path) -> None:
        """Write A, B, C, D, state_names, input_names, output_names, dt, notes, t0, x0,
        u0, y0, xdot0 (readable with ``np.load(path)``, no pickling)."""
        op = self.operating_point
        np.savez(path, A=self.A, B=self.B, C=self.C, D=self.D,
                 state_names=np.array(self.state_names, dtype=str),
                 input_names=np.array(self.input_names, dtype=str),
                 output_names=np.array(self.output_names, dtype=str),
                 dt=np.array(float(self.dt)), notes=np.array(self.notes, dtype=str),
                 t0=np.array(float(op.get("t", math.nan))),
                 x0=np.asarray(op.get("x0", []), float), u0=np.asarray(op.get("u0", []), float),
                 y0=np.asarray(op.get("y0", []), float),
                 xdot0=np.asarray(op.get("xdot0", []), float))

    @classmethod
    def from_npz(cls, path) -> "LinearModel":
        with np.load(path, allow_pickle=False) as f:
            op = {"t": float(f["t0"]), "x0": f["x0"], "u0": f["u0"], "y0": f["y0"],
                  "xdot0": f["xdot0"]} if "t0" in f else {}
            return cls(f["A"], f["B"], f["C"], f["D"], [str(s) for s in f["state_names"]],
                       [str(s) for s in f["input_names"]], [str(s) for s in f["output_names"]],
                       float(f["dt"]) if "dt" in f else 0.0,
                       [str(s) for s in f["notes"]] if "notes" in f else [], op)


def close_loop(open_model: LinearModel, loop_input, loop_output) -> LinearModel:
    """Close ``loop_input = loop_output + r`` around an open model whose ``loop_output``
    has no direct feedthrough of ``loop_input``; the new input ``r`` keeps the name."""
    i, o = open_model.input_index(loop_input), open_model.output_index(loop_output)
    if abs(open_model.D[o, i]) > 0:
        raise ValueError("close_loop: the loop has an algebraic path (D != 0)")
    A = open_model.A + np.outer(open_model.B[:, i], open_model.C[o])
    B = open_model.B.copy()
    C = open_model.C + np.outer(open_model.D[:, i], open_model.C[o])
    D = open_model.D.copy()
    return LinearModel(A, B, C, D, open_model.state_names, open_model.input_names,
                       open_model.output_names, open_model.dt,
                       list(open_model.notes) + [f"loop closed: {loop_input} = {loop_output} + r"])


# --------------------------------------------------------------------------------------
# Contexts, state names and checks.


def eval_port(diagram, port, root_context) -> float:
    """The scalar value of an internal output ``port`` of ``diagram`` in ``root_context``."""
    return float(port.Eval(diagram.GetSubsystemContext(port.get_system(), root_context))[0])


def continuous_states_by_path(diagram, root_context) -> dict:
    """Subsystem path -> its continuous state vector, for every leaf that has one (the
    ``state`` argument of :func:`linearize_plant`)."""
    return {path: sub.get_continuous_state_vector().CopyToVector()
            for path, _, sub in _leaf_contexts(diagram, root_context)
            if sub.num_continuous_states()}


def _leaf_contexts(system, context, prefix=""):
    """(path name, leaf system, its context) of every leaf system, depth first."""
    if isinstance(system, Diagram):
        for sub in system.GetSystems():
            sub_ctx = system.GetSubsystemContext(sub, context)
            name = f"{prefix}{sub.get_name()}"
            if isinstance(sub, Diagram):
                yield from _leaf_contexts(sub, sub_ctx, name + "/")
            else:
                yield name, sub, sub_ctx
    else:
        yield prefix or system.get_name(), system, context


#: Names of the continuous states of this project's systems, by class.
_LOCAL_STATE_NAMES = {
    "MotorDrum": ("x1", "omega"), "SuspendedLoad": ("x2", "x2_dot"),
    "PneumaticMuscle": ("u",), "PdTDisturbanceObserver": ("d_hat",),
    "FeedforwardPidController": ("q", "z"), "FilteredDerivative": ("z",),
}


def _class_key(system) -> str:
    return type(system).__name__.split("_\U0001d4e3")[0].split("_[")[0]


def continuous_state_names(system) -> list:
    """Names ``"<subsystem>.<state>"`` of the continuous state vector of ``system``.

    The order is Drake's (a diagram stacks all q, then all v, then all z); it is found by
    writing markers into each subsystem's state, not assumed.
    """
    ctx = system.CreateDefaultContext()
    n = ctx.num_continuous_states()
    if n == 0:
        return []
    names = {}
    marker = 1.0
    for path, leaf, sub in _leaf_contexts(system, ctx):
        k = sub.num_continuous_states()
        if k == 0:
            continue
        local = getattr(leaf, "state_names", None) or _LOCAL_STATE_NAMES.get(
            _class_key(leaf), ())
        values = []
        for j in range(k):
            label = local[j] if j < len(local) else f"x[{j}]"
            names[marker] = f"{path}.{label}" if isinstance(system, Diagram) else label
            values.append(marker)
            marker += 1.0
        sub.SetContinuousState(np.array(values))
    vec = ctx.get_continuous_state_vector().CopyToVector()
    return [names.get(float(v), f"x[{i}]") for i, v in enumerate(vec)]


_SAMPLED_HINT = ("linearise the sampled controller's continuous counterpart "
                 "(params.sensors.sample_period = 0: continuous observer, no torque hold)")

#: Hints of :func:`check_linearizable`, by class of the system holding the state.
_STATE_HINTS = {
    "PhaseSupervisor": "fix the phase on an input: PhaseSupervisor(mode='input') with "
                       "phase_command fixed, and linearise each phase separately",
    "ZeroOrderHold": _SAMPLED_HINT,
    "PdTDisturbanceObserver": _SAMPLED_HINT,
    "OutputFeedbackMpcController": "the OF-MPC is a discrete-time controller: use "
                                   "ofmpc_linear_model(...) (its unconstrained law, a "
                                   "discrete LinearModel at dt = h); linearize_closed_loop "
                                   "does so for controller 'ofmpc'",
    "RandomSource": "measurement noise: set params.sensors.*_noise_std = 0 (noise does not "
                    "change a linearisation)",
}


def _state_holders(system, context, ignore=()):
    holders = []
    for path, leaf, sub in _leaf_contexts(system, context):
        nd, na = sub.num_discrete_state_groups(), sub.num_abstract_states()
        if (nd or na) and _class_key(leaf) not in ignore:
            holders.append((path, _class_key(leaf), nd, na))
    return holders


def check_linearizable(system, context, ignore=()) -> None:
    """Raise :class:`DiscreteStateError` if ``context`` holds discrete or abstract state.

    Drake's ``Linearize`` refuses such a system, and pydrake reports that as
    ``SystemExit`` (which ``except Exception`` does not catch); this check comes first.
    ``ignore``: class names whose state is known to be irrelevant to the caller.
    """
    if context.num_discrete_state_groups() == 0 and context.num_abstract_states() == 0:
        return
    holders = _state_holders(system, context, ignore)
    if not holders:
        return
    parts = [f"{path} ({cls}: {nd} discrete group(s), {na} abstract)"
             for path, cls, nd, na in holders]
    hints = []
    for _, cls, _, _ in holders:
        hint = _STATE_HINTS.get(cls)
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
    if not isinstance(system, Diagram):
        return _class_key(system) == "DescentReference"
    ctx = system.CreateDefaultContext()
    return any(_class_key(leaf) == "DescentReference" for _, leaf, _ in
               _leaf_contexts(system, ctx))


# --------------------------------------------------------------------------------------
# Operating points.

_SNAPSHOT_TIMES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def snapshot(closed_loop, t: float, config=None):
    """The context of ``closed_loop`` after simulating from its initial state to ``t``.

    The descent is linearised along its trajectory at this context. ``config`` (a
    ``SimulatorConfig``) defaults to the scenario's. The context is a clone owned by the
    caller; :func:`linearize_closed_loop` recognises it as a snapshot (no equilibrium
    needed).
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
    _SNAPSHOT_TIMES[context] = float(t)
    return context


def snapshot_time(context):
    """The time ``t`` if ``context`` came from :func:`snapshot`, else None."""
    try:
        return _SNAPSHOT_TIMES.get(context)
    except TypeError:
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

    Measurement noise is left out. Returns the rebuilt ``ClosedLoop``: ``taps`` names the
    exported ``u`` and ``y`` elements, ``notes`` what was changed for the analysis.
    """
    if closed_loop.phase != "descent":
        raise ValueError(f"analysis_loop takes a descent loop; this one is a "
                         f"{closed_loop.phase!r} loop (sgo_drake.analysis.landing_linear "
                         "analyses the landing and the mission)")
    if break_signal is not None and break_signal not in BREAK_SIGNALS:
        raise ValueError(f"break_signal = {break_signal!r} is invalid: allowed values are "
                         f"None, {', '.join(BREAK_SIGNALS)}")
    if applied_torque not in APPLIED_TORQUE_SIDES:
        raise ValueError(f"applied_torque = {applied_torque!r} is invalid: allowed values "
                         f"are {', '.join(APPLIED_TORQUE_SIDES)}")
    allowed = INJECTIONS + ((break_signal,) if break_signal else ())
    for name in inputs:
        if name not in allowed:
            raise ValueError(f"input {name!r} is invalid: allowed inputs are "
                             f"{', '.join(allowed)}")
    if len(set(inputs)) != len(inputs):
        raise ValueError(f"inputs {list(inputs)} name an injection twice")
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


# --------------------------------------------------------------------------------------
# Linearisation.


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
              input_names=None, output_names=None, check_output=True) -> LinearModel:
    """Linearise ``system`` at ``context`` between one exported input and output port.

    ``input_port`` / ``output_port``: a port index or name of ``system`` (None: none).
    At an equilibrium (``|x_dot| <= equilibrium_tolerance``) Drake's ``Linearize`` is used;
    elsewhere :class:`NotAnEquilibriumError` is raised unless ``allow_non_equilibrium``
    (then ``FirstOrderTaylorApproximation``, with ``f0`` in ``operating_point["xdot0"]``).
    Raises :class:`DiscreteStateError` first if the context holds discrete or abstract
    state, and :class:`LinearizationError` for an output with no dependence on state or
    input (Drake 1.51 would segfault).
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
    if check_output and oport is not None and not _output_depends(system, context, oport, iport):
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
    return LinearModel(A, B, C, D, names, input_names, output_names, 0.0, notes, op)


def plant_value(closed_loop, context, signal):
    """The closed-loop value of the break signal at ``context`` (applied torque or speed)."""
    drum = closed_loop.plant.motor_drum
    sub = closed_loop.diagram.GetSubsystemContext(drum, context)
    if signal == "tau":
        return float(drum.GetInputPort("tau").Eval(sub)[0])
    return float(drum.GetOutputPort("omega").Eval(sub)[0])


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
        sub = loop.diagram.GetSubsystemContext(obs, ctx)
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
    snap_t = snapshot_time(context)
    controller = closed_loop.controller
    if controller == "ofmpc":
        check_linearizable(closed_loop.diagram, context,
                           ignore=("OutputFeedbackMpcController", "RandomSource"))
        return ofmpc_linear_model(closed_loop.params, closed_loop.scenario,
                                  closed_loop.plant.variant, nominal=closed_loop.nominal,
                                  inputs=inputs, outputs=outputs, break_signal=break_signal,
                                  applied_torque=applied_torque, closed_loop=closed_loop,
                                  context=context)
    check_linearizable(closed_loop.diagram, context, ignore=("RandomSource",))
    inputs, outputs = list(inputs), list(outputs)
    if break_signal is not None and break_signal not in inputs:
        inputs = inputs + [break_signal]
    loop = analysis_loop(closed_loop, inputs, outputs, break_signal, applied_torque)
    ctx = loop.diagram.CreateDefaultContext()
    closed_loop.transfer_state(context, loop, ctx)
    u0 = np.zeros(len(inputs))
    if break_signal is not None:
        u0[inputs.index(break_signal)] = plant_value(closed_loop, context, break_signal)
    loop.taps.fix(loop.diagram, ctx, u0)
    check_linearizable(loop.diagram, ctx)
    allow = allow_non_equilibrium or snap_t is not None
    model = linearize(loop.diagram, ctx, "u" if inputs else None, "y" if outputs else None,
                      allow_non_equilibrium=allow, equilibrium_tolerance=equilibrium_tolerance,
                      input_names=inputs, output_names=loop.taps.output_names,
                      check_output=False)
    model = model.select(outputs=list(range(len(outputs)))) if outputs else model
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
# The plant alone, and the OF-MPC's discrete-time model.


PLANT_INPUTS = ("tau", "d", "d_load")


def linearize_plant(params: SgoParams, scenario, plant: str = "reduced",
                    outputs=("omega", "omega_error", "velocity_error", "force_error"), *,
                    state=None, tau: float | None = None, t: float = 0.0,
                    pressure: float | None = None) -> LinearModel:
    """The rig alone (torque held), inputs ``tau``, ``d``, ``d_load``, at a plant state.

    ``state``: a :class:`~sgo_drake.diagrams.plant.PlantState` or a dict subsystem path ->
    state vector (default: the descent start ``descent_equilibrium``); ``tau`` the torque
    (default: that state's); ``pressure`` the held PAM pressure on the full plant (bar,
    default ``u0``). Outputs as in :func:`analysis_loop` (errors against the
    descent reference at time ``t``). A first-order Taylor model (the descent is not an
    equilibrium).
    """
    from sgo_drake.diagrams.plant import PlantState, set_plant_state

    builder = DiagramBuilder()
    ph = add_plant(builder, params, plant)
    demux = builder.AddNamedSystem("lin_input_demux", Demultiplexer(3, 1))
    builder.ExportInput(demux.get_input_port(), "u")
    for i, name in enumerate(("tau", "drum_disturbance", "load_disturbance")):
        builder.Connect(demux.get_output_port(i), ph.inputs[name])
    if plant == "full":
        u_held = operating_point(params, scenario.a_r).u0 if pressure is None else pressure
        held = builder.AddNamedSystem("pressure_held", ConstantVectorSource([float(u_held)]))
        builder.Connect(held.get_output_port(), ph.inputs["pressure_command"])
    ref = builder.AddNamedSystem("reference", DescentReference(params.rig, scenario.a_r))
    reference = {n: ref.GetOutputPort(n) for n in ("omega_ref", "omega_ref_dot", "force_ref")}
    ports = dict(ph.outputs)
    ports.update(add_error_signals(builder, ph.outputs, reference, params.rig.R))
    for name in outputs:
        if name not in ports:
            raise ValueError(f"plant output {name!r} is invalid: allowed outputs are "
                             f"{', '.join(sorted(ports))}")
    export_signals(builder, ports, outputs, ph.outputs["omega"], "lin_output_mux")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    ctx.SetTime(t)
    if state is None or isinstance(state, PlantState):
        st = descent_equilibrium(params, scenario.a_r, scenario.h) if state is None else state
        set_plant_state(ph, ctx, st)
        tau = st.tau if tau is None else tau
    else:
        for path, leaf, sub in _leaf_contexts(diagram, ctx):
            if sub.num_continuous_states():
                sub.SetContinuousState(np.asarray(state[path], float))
        if tau is None:
            raise ValueError("linearize_plant: give tau with a state dict")
    diagram.GetInputPort("u").FixValue(ctx, [tau, 0.0, 0.0])
    model = linearize(diagram, ctx, "u", "y", allow_non_equilibrium=True,
                      input_names=list(PLANT_INPUTS), output_names=list(outputs) + ["guard"],
                      check_output=False)
    return model.select(outputs=list(range(len(outputs))))


def discretize_zoh(model: LinearModel, h: float) -> LinearModel:
    """Zero-order-hold discretisation at period ``h`` (exact for held inputs)."""
    n, m = model.B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = model.A * h
    M[:n, n:] = model.B * h
    E = scipy.linalg.expm(M)
    return LinearModel(E[:n, :n], E[:n, n:], model.C, model.D, model.state_names,
                       model.input_names, model.output_names, h,
                       list(model.notes) + [f"zero-order-hold discretisation at h = {h:g} s"],
                       dict(model.operating_point))


OFMPC_OUTPUTS = ("tau", "tau_command", "omega_hat", "d_hat")


def _ofmpc_parts(params, scenario, plant, nominal, inputs, outputs, break_signal,
                 applied_torque, closed_loop, context):
    """(law, continuous plant model, its outputs, notes, t0, allowed inputs) of the OF-MPC."""
    from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController

    if applied_torque not in APPLIED_TORQUE_SIDES:
        raise ValueError(f"applied_torque = {applied_torque!r} is invalid: allowed values "
                         f"are {', '.join(APPLIED_TORQUE_SIDES)}")
    nominal = params if nominal is None else nominal
    mpc = nominal.ofmpc
    if nominal.sensors.omega_noise_std > mpc.omega_noise_std:  # as add_ofmpc
        mpc = dataclasses.replace(mpc, omega_noise_std=nominal.sensors.omega_noise_std)
    law = OutputFeedbackMpcController(nominal.rig, mpc, nominal.limits).unconstrained_gain()
    v_name = "tau" if break_signal == "tau" else "tau_in"
    allowed = (v_name, "d", "d_load")
    for name in inputs:
        if name not in allowed:
            raise ValueError(f"OF-MPC model input {name!r} is invalid: allowed inputs are "
                             f"{', '.join(allowed)}")
    ctrl_out = OFMPC_OUTPUTS + (("tau_return",) if break_signal == "tau" else ())
    plant_out = [o for o in outputs if o not in ctrl_out]
    plant_outputs = ["omega"] + [o for o in plant_out if o != "omega"]
    notes = ["OF-MPC linearised through its unconstrained first move (no active torque "
             "bound)"]
    t0 = 0.0
    state = None
    tau0 = None
    if closed_loop is not None and context is not None:
        t0 = float(context.get_time())
        state = continuous_states_by_path(closed_loop.diagram, context)
        tau0 = plant_value(closed_loop, context, "tau")
        snap = snapshot_time(context)
        if snap is not None:
            notes.append(f"plant linearised at the snapshot of the trajectory at t = {snap:g} s")
    pc = linearize_plant(params, scenario, plant, plant_outputs, state=state, tau=tau0, t=t0)
    return law, pc, plant_outputs, notes, t0, allowed


@dataclass
class SampledDataModel:
    """Exact fundamental-frequency response of the sampled OF-MPC loop to continuous inputs.

    The plant is continuous, the controller acts at ``t_k = k h``. For an input
    ``U e^{j w t}`` the measurement samples are ``omega_k = P_c,omega(jw) U + P_d(z) tau``
    (``P_d``: zero-order-hold discretisation, ``z = e^{j w h}``), the observer reads the
    applied torque ``z^-1 tau + V`` at ``t_k`` (``V``: the ``tau_in`` part, plant side),
    and a continuous output's component at ``w`` is
    ``P_c,y(jw) U + P_c,y,tau(jw) Z(jw) tau`` with ``Z = (1 - e^{-jwh}) / (j w h)``, the
    fundamental of the staircase (aliases at ``w + 2 pi n / h`` are left out: that is what
    a sine fit at ``w`` measures). Same ``frequency_response`` / ``transfer`` interface as
    :class:`LinearModel` for SISO use.
    """

    law: object
    plant: LinearModel  # continuous, inputs (tau, d, d_load), outputs: omega first
    input_names: list
    output_names: list
    applied_torque: str = "plant"
    notes: list = field(default_factory=list)

    @property
    def dt(self) -> float:
        return self.law.period

    is_discrete = False  # its responses are functions of j w (continuous inputs/outputs)

    def _solve(self, w: float):
        law, pc = self.law, self.plant
        h = law.period
        z = np.exp(1j * w * h)
        Pc = pc.evaluate(np.array([1j * w]))[:, :, 0]  # (p, 3)
        if getattr(self, "_pd", None) is None:
            self._pd = discretize_zoh(pc, h)
        Phi, Gam = self._pd.A, self._pd.B
        n = Phi.shape[0]
        Pd = pc.C[0] @ np.linalg.solve(z * np.eye(n) - Phi, Gam[:, 0])
        Zh = (1 - np.exp(-1j * w * h)) / (1j * w * h) if w > 0 else 1.0
        K1, K2, K3 = law.K_state[0]
        Am, Bm, Cm, L = law.A, law.B[:, 0], law.C[0], law.L[:, 0]
        IL = np.eye(2) - np.outer(L, Cm)
        return z, Pc, Pd, Zh, (K1, K2, K3), Am, Bm, L, IL

    def response(self, w: float, input, output) -> complex:
        z, Pc, Pd, Zh, (K1, K2, K3), Am, Bm, L, IL = self._solve(float(w))
        u = np.zeros(3)
        u[("tau_in", "d", "d_load").index(input)] = 1.0
        W = Pc[0] @ u
        V = 1.0 if (input == "tau_in" and self.applied_torque == "plant") else 0.0
        # unknowns q = (omega_hat, d_hat, tau)
        M = np.zeros((3, 3), complex)
        rhs = np.zeros(3, complex)
        M[:2, :2] = np.eye(2) - IL @ Am / z
        M[:2, 2] = -(IL @ Bm) / z - L * Pd
        rhs[:2] = IL @ Bm * V + L * W
        M[2] = [-K1, -K2, 1.0 - K3 / z]
        q = np.linalg.solve(M, rhs)
        tau = q[2]
        if output in self.plant.output_names:
            k = self.plant.output_names.index(output)
            return complex(Pc[k] @ u + Pc[k, 0] * Zh * tau)
        if output == "tau":
            return complex(Zh * tau + (1.0 if input == "tau_in" else 0.0))
        if output == "tau_command":
            return complex(Zh * tau)
        if output == "d_hat":
            return complex(Zh * q[1])
        if output == "omega_hat":
            return complex(Zh * q[0])
        raise KeyError(f"no output {output!r}; outputs are {', '.join(self.output_names)}")

    def frequency_response(self, freq, input=None, output=None) -> np.ndarray:
        input = self.input_names[0] if input is None else input
        output = self.output_names[0] if output is None else output
        w = np.atleast_1d(np.asarray(freq, float))
        out = np.array([self.response(x, input, output) for x in w])
        return out if np.ndim(freq) else out[0]

    def transfer(self, output=None, input=None):
        return lambda w: self.frequency_response(w, input, output)


def ofmpc_sampled_data_model(params: SgoParams, scenario, plant: str = "reduced", *,
                             nominal: SgoParams | None = None,
                             outputs=("omega_error", "velocity_error", "force_error", "tau"),
                             applied_torque: str = "plant", closed_loop=None,
                             context=None) -> SampledDataModel:
    """The OF-MPC closed loop's exact response to continuous sinusoids
    (:class:`SampledDataModel`), inputs ``tau_in``, ``d``, ``d_load``."""
    inputs = ("tau_in", "d", "d_load")
    law, pc, plant_outputs, notes, _, _ = _ofmpc_parts(
        params, scenario, plant, nominal, inputs, outputs, None, applied_torque,
        closed_loop, context)
    return SampledDataModel(law, pc, list(inputs), list(outputs), applied_torque,
                            notes + ["sampled-data fundamental response (continuous inputs "
                                     "and outputs, controller at t_k)"])


def ofmpc_linear_model(params: SgoParams, scenario, plant: str = "reduced", *,
                       nominal: SgoParams | None = None, inputs=("tau_in", "d", "d_load"),
                       outputs=("omega_error", "velocity_error", "force_error", "tau"),
                       break_signal: str | None = None, applied_torque: str = "plant",
                       closed_loop=None, context=None) -> LinearModel:
    """Discrete-time linear model (``dt = h``) of the OF-MPC descent loop.

    The OF-MPC without active bounds is the linear law of
    ``OutputFeedbackMpcController.unconstrained_gain()`` (first move ``K``, estimator
    ``L`` on the model ``A, B, C``), executed at ``t_k = k h``. The plant (linearised by
    Drake at the operating point: the plant states of ``context`` if given, else the
    descent start) is discretised with a zero-order hold at ``h``. State
    ``[plant states, omega_hat, d_hat, tau]`` at ``t_k`` just after the update, where
    ``tau`` is the command held over ``[t_k, t_k+1)``::

        x[k+1]     = Phi x[k] + Gamma (tau_a[k], d[k], d_load[k])
        x_hat[k+1] = (I - L C)(A x_hat[k] + B tau_m[k]) + L omega[k+1]
        tau[k+1]   = K_state (omega_hat[k+1], d_hat[k+1], tau[k])

    with ``tau_a = tau + tau_in`` (closed) or the input ``tau`` (``break_signal="tau"``,
    output ``tau_return = tau``), and ``tau_m`` the measured applied torque
    (``applied_torque`` side). References enter affinely and are left out (deviations).
    Outputs: plant signals at ``t_k+`` and :data:`OFMPC_OUTPUTS`.
    """
    if break_signal not in (None, "tau"):
        raise LinearizationError("the OF-MPC's discrete model is broken at 'tau' only")
    law, pc, plant_outputs, notes, t0, allowed = _ofmpc_parts(
        params, scenario, plant, nominal, inputs, outputs, break_signal, applied_torque,
        closed_loop, context)
    h = law.period
    notes = notes + [f"h = {h:g} s; plant discretised with a zero-order hold; outputs "
                     "sampled at t_k+; inputs held over [t_k, t_k+1) (the observer reads the "
                     "applied torque of that interval at t_k+1)"]
    pd = discretize_zoh(pc, h)
    n = pd.A.shape[0]
    c_w = pd.C[0]
    if np.any(pd.D[0] != 0):
        raise LinearizationError("the measured speed has direct feedthrough: the OF-MPC "
                                 "model assumes it has none")
    K1, K2, K3 = law.K_state[0]
    Am, Bm, Cm, L = law.A, law.B[:, 0], law.C, law.L[:, 0]
    N = n + 3  # [x, omega_hat, d_hat, tau]
    iw, idh, itau = n, n + 1, n + 2
    # plant inputs (tau_a, d, d_load) = Pz Z + Pu U with U = (v, d, d_load)
    Pz = np.zeros((3, N))
    Pu = np.eye(3)
    if break_signal is None:
        Pz[0, itau] = 1.0  # tau_a = tau + tau_in
    # measured applied torque
    Mz = Pz[0].copy() if applied_torque == "plant" else np.eye(N)[itau]
    Mu = Pu[0].copy() if applied_torque == "plant" else np.zeros(3)
    Xz = np.hstack([pd.A, np.zeros((n, 3))]) + pd.B @ Pz
    Xu = pd.B @ Pu
    S = np.zeros((2, N))
    S[:, [iw, idh]] = np.eye(2)
    pred_z = Am @ S + np.outer(Bm, Mz)
    pred_u = np.outer(Bm, Mu)
    IL = np.eye(2) - np.outer(L, Cm[0])
    xh_z = IL @ pred_z + np.outer(L, c_w @ Xz)
    xh_u = IL @ pred_u + np.outer(L, c_w @ Xu)
    tau_z = K1 * xh_z[0] + K2 * xh_z[1] + K3 * np.eye(N)[itau]
    tau_u = K1 * xh_u[0] + K2 * xh_u[1]
    Ad = np.vstack([Xz, xh_z, tau_z])
    Bd = np.vstack([Xu, xh_u, tau_u])

    rows_C, rows_D = [], []
    for name in outputs:
        if name in plant_outputs:
            k = plant_outputs.index(name)
            rows_C.append(np.concatenate([pd.C[k], np.zeros(3)]) + pd.D[k] @ Pz)
            rows_D.append(pd.D[k] @ Pu)
        elif name == "tau":
            rows_C.append(Pz[0])
            rows_D.append(Pu[0])
        elif name in ("tau_command", "tau_return"):
            rows_C.append(np.eye(N)[itau])
            rows_D.append(np.zeros(3))
        elif name == "omega_hat":
            rows_C.append(np.eye(N)[iw])
            rows_D.append(np.zeros(3))
        elif name == "d_hat":
            rows_C.append(np.eye(N)[idh])
            rows_D.append(np.zeros(3))
        else:
            raise ValueError(f"OF-MPC model output {name!r} is invalid")
    cols = [allowed.index(n_) for n_ in inputs]
    C = np.array(rows_C).reshape(len(outputs), N)
    D = np.array(rows_D).reshape(len(outputs), 3)[:, cols]
    names = pd.state_names + ["ofmpc.omega_hat", "ofmpc.d_hat", "ofmpc.tau"]
    if break_signal:
        notes.append(f"loop broken at 'tau'; tau_applied measured on the {applied_torque} side")
    op = {"t": t0, "x0": np.zeros(0), "u0": np.zeros(len(inputs)), "y0": np.zeros(len(outputs)),
          "xdot0": np.zeros(0)}
    return LinearModel(Ad, Bd[:, cols], C, D, names, list(inputs), list(outputs), h, notes, op)


# --------------------------------------------------------------------------------------
# The command.


def closed_loop_signals(controller: str):
    """(inputs, outputs) of the descent's closed-loop model in ``closed_loop.npz``."""
    outputs = ["omega_error", "velocity_error", "force_error", "tau"]
    if controller in ("pdtrc", "ofmpc"):
        outputs.append("d_hat")
    return ["tau_in", "d", "d_load"], outputs
