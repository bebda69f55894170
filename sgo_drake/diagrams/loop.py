"""ClosedLoop: a built closed-loop diagram and what running and analysing it needs.

Every builder (:func:`~sgo_drake.diagrams.descent.build_descent`,
:func:`~sgo_drake.diagrams.landing.build_landing`,
:func:`~sgo_drake.diagrams.mission.build_mission`) returns one. It records the builder and
the arguments it was called with, so analysis asks for the *same* loop with analysis taps
(:meth:`ClosedLoop.rebuild`) instead of wiring a second copy, and the controllers' model
(``nominal``) the laws were built from.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.systems.framework import Diagram

from sgo_drake.diagrams.plant import PlantHandles, PlantState, set_plant_state
from sgo_drake.diagrams.signals import SIGNAL_UNITS
from sgo_drake.params import Scenario, SgoParams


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
    #: the controllers' model (the builder's ``nominal``, or ``params`` if it had none)
    nominal: SgoParams = None
    #: ``fn(root_context)`` that fix the diagram's exported inputs (taps ``u`` at 0, a
    #: fixed phase); run by ``initialize`` unless the diagram is fed from outside
    input_values: list = field(default_factory=list)
    #: the builder that made this loop and its arguments (:meth:`rebuild`)
    builder: Callable = None
    build_args: dict = field(default_factory=dict)
    #: what an analysis changed from the requested build (noise left out, laws smoothed)
    notes: list = field(default_factory=list)
    #: the controllers' PAM operating point of the gravity target (``F_s``, ``u0``, ...:
    #: :func:`~sgo_drake.params.operating_point` of ``nominal``)
    operating_point: object = None
    #: the builder's analysis tap points: point -> the name of its injection
    tap_points: dict = field(default_factory=dict)
    #: the controller configs the loop runs, by phase (``registry.ControllerConfig``; a
    #: mission has both); ``controller`` is their name
    controllers: dict = field(default_factory=dict)
    #: contexts made by ``analysis.snapshot`` of this loop -> their time (weak keys: a
    #: context forgotten by its user is forgotten here)
    snapshot_times: weakref.WeakKeyDictionary = field(
        default_factory=weakref.WeakKeyDictionary, repr=False, compare=False)

    @property
    def units(self) -> dict:
        return {name: SIGNAL_UNITS.get(name, "-") for name in self.signal_names}

    def initialize(self, root_context, fix_inputs: bool = True) -> None:
        """Set the plant's initial state and the filters' states in ``root_context``; with
        ``fix_inputs`` also fix the exported inputs (False when this diagram is a
        subsystem whose inputs an outer diagram feeds: a fixed value would win over the
        connection)."""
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
        if fix_inputs:
            for fn in self.input_values:
                fn(root_context)

    def create_context(self):
        """A default context of the diagram with the initial state set."""
        ctx = self.diagram.CreateDefaultContext()
        self.initialize(ctx)
        return ctx

    def rebuild(self, **changes) -> "ClosedLoop":
        """The same builder called again with this loop's arguments and ``changes`` (e.g.
        ``taps=``, ``params=``): one wiring for simulation and analysis."""
        if self.builder is None:
            raise ValueError("this ClosedLoop records no builder (it was not made by "
                             "build_descent, build_landing or build_mission)")
        return self.builder(**{**self.build_args, **changes})

    def signal(self, name: str, root_context) -> float:
        """The value of tapped signal ``name`` (a probe of ``taps``) at ``root_context``."""
        if self.taps is None or name not in self.taps.ports:
            offered = "" if self.taps is None else ": probes are " + ", ".join(
                sorted(self.taps.ports))
            raise ValueError(f"signal {name!r} is not a probe of this loop{offered}")
        port = self.taps.ports[name]
        sub = port.get_system().GetMyContextFromRoot(root_context)
        return float(port.Eval(sub)[0])

    def transfer_state(self, root_context, other: "ClosedLoop", other_context) -> None:
        """Copy the continuous state and time of ``root_context`` (this loop's) into
        ``other_context`` of ``other``, a rebuild of this loop (same builder; taps add no
        state), subsystem by subsystem name."""
        src = {path: sub for path, _, sub in leaf_contexts(self.diagram, root_context)}
        for path, _, sub in leaf_contexts(other.diagram, other_context):
            k = sub.num_continuous_states()
            if k == 0:
                continue
            if path not in src or src[path].num_continuous_states() != k:
                raise ValueError(
                    f"cannot transfer the state: this loop has no subsystem {path!r} with "
                    f"{k} continuous state(s); transfer between rebuilds of one loop only")
            sub.SetContinuousState(src[path].get_continuous_state_vector().CopyToVector())
        other_context.SetTime(root_context.get_time())


def leaf_contexts(system, context, prefix=""):
    """(path name, leaf system, its context) of every leaf system, depth first."""
    if isinstance(system, Diagram):
        for sub in system.GetSystems():
            sub_ctx = system.GetSubsystemContext(sub, context)
            name = f"{prefix}{sub.get_name()}"
            if isinstance(sub, Diagram):
                yield from leaf_contexts(sub, sub_ctx, name + "/")
            else:
                yield name, sub, sub_ctx
    else:
        yield prefix or system.get_name(), system, context
