"""Switch from the descent laws to the landing laws at touchdown (docs/model.md section 5)."""

import math

import numpy as np
from pydrake.systems.framework import (EventStatus, LeafSystem_, UnrestrictedUpdateEvent,
                                       WitnessFunctionDirection)

from sgo_drake.scalar import carrying, ite, template_system

PHASE_SUPERVISOR_MODES = ("witness", "input", "detect")

#: the modes whose phase is discrete state switched by the touchdown witness
WITNESS_MODES = ("witness", "detect")

#: Phase values on the ``phase`` output (and in the witness-mode state).
DESCENT, LANDING = 0, 1

ROUTED_INPUTS = ("tau_descent", "tau_landing", "pressure_descent", "pressure_landing")


@template_system("PhaseSupervisor_", __name__)
def PhaseSupervisor_(T):
    class Impl(LeafSystem_[T]):
        """Routes the descent or the landing commands to the rig, by phase.

        Phase 0 is the descent (PdTRC torque, PAM held at ``u0``), phase 1 the landing
        buffering phase (impedance torque eq. 26, PAM law eq. 29). The routing::

            tau              = tau_landing       if phase == 1 else tau_descent
            pressure_command = pressure_landing  if phase == 1 else pressure_descent

        ``mode="witness"`` (default): the phase is discrete state ``[phase, t_touchdown]``,
        initially ``[0, nan]``. A witness function on the input ``x2`` (direction
        positive-then-non-positive: ``x2`` crossing 0 downward, paper's touchdown) triggers
        an unrestricted update that sets ``[1, t]``; once landed the witness is withdrawn
        (``DoGetWitnessFunctions`` returns none), so the phase never returns to descent,
        also when the load rebounds above 0. If ``x2 <= 0`` already when the simulator
        initialises (a run that starts at or after touchdown), an initialization event sets
        the landing phase at the start time: a witness can not see a crossing that lies
        before the start. Float only: witnesses, events and discrete state are simulation
        machinery; ``Linearize`` refuses mixed continuous/discrete state anyway, and
        AutoDiffXd/Expression analyses use ``mode="input"`` with the phase fixed.

        The simulation must set the context accuracy, ``context.SetAccuracy(1e-8)`` (or
        similar) with an error-controlled integrator: the witness is isolated in time to
        within about that accuracy (in seconds; 1e-8 gives about 3e-11 s on a free fall).
        ``ApplySimulatorConfig`` does not set it, and without it the simulator raises at the
        first crossing ("accuracy is not set in the context"). With a fixed-step
        integrator (``use_error_control=False``) there is no isolation: the switch happens
        at the end of the step that crossed (up to one step late).
        Drake checks the witness at the ends of each step only: a step that spans two
        crossings (down and up again) sees none, so keep ``max_step_size`` well below the
        time the load spends below 0 (a diagram without continuous state steps straight
        from event to event and ignores ``max_step_size``).

        ``mode="input"`` (stateless; float, AutoDiffXd, Expression): the phase is the input
        ``phase_command`` (``>= 0.5`` means landing), so a diagram with the phase fixed can
        be linearised.

        ``mode="detect"``: the witness mode's touchdown detection alone (input ``x2``,
        output ``phase``, no routing ports). The mission wires it into an ``input``-mode
        supervisor: the hybrid part (state, witness, events) is one small Python system and
        the routing a stateless law, which the compiled backend evaluates in C++ with the
        rest of the loop (``sgo_drake.diagrams.compiled``). The same phase, switched at the
        same instant, as ``witness`` mode.

        Input ports:
            x2 (m): load position, 0 at first contact (``witness``, ``detect``; no
                feedthrough).
            phase_command (-): 0 descent, 1 landing (``input`` only).
            tau_descent, tau_landing (N m): torque commands of the two phases (not in
                ``detect``).
            pressure_descent, pressure_landing (bar): PAM commands of the two phases (not
                in ``detect``).

        Output ports:
            tau (N m): routed torque (feedthrough of tau_descent and tau_landing, and of
                phase_command in ``input`` mode; not in ``detect``).
            pressure_command (bar): routed pressure (feedthrough of the pressure inputs and
                of phase_command in ``input`` mode; not in ``detect``).
            phase (-): 0 or 1 (state only in ``witness`` and ``detect``; feedthrough of
                phase_command in ``input`` mode).
        """

        #: what to do when Linearize meets this system's discrete state
        linearization_hint = ("fix the phase on an input: PhaseSupervisor(mode='input') with "
                              "phase_command fixed, and linearise each phase separately")

        def _construct(self, mode: str = "witness", converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            if mode not in PHASE_SUPERVISOR_MODES:
                raise ValueError(f"PhaseSupervisor mode = {mode!r} is invalid: allowed values "
                                 f"are {', '.join(PHASE_SUPERVISOR_MODES)}")
            if mode in WITNESS_MODES and T is not float:
                raise ValueError(f"PhaseSupervisor mode = {mode!r} supports float only, not "
                                 f"{T.__name__}: use mode = 'input' (phase on an input port) "
                                 "for AutoDiffXd, Expression or Linearize")
            self.mode = mode
            if mode in WITNESS_MODES:
                self.x2_port = self.DeclareVectorInputPort("x2", 1)
                self.phase_state_index = self.DeclareDiscreteState(
                    np.array([float(DESCENT), math.nan]))
                phase_ticket = self.discrete_state_ticket(self.phase_state_index)
                self._touchdown_witness = self.MakeWitnessFunction(
                    "touchdown (x2 crosses 0 downward)",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    self._witness_value, UnrestrictedUpdateEvent(self._on_touchdown))
                self.DeclareInitializationUnrestrictedUpdateEvent(self._on_initialize)
            else:
                self.phase_command_port = self.DeclareVectorInputPort("phase_command", 1)
                phase_ticket = self.input_port_ticket(self.phase_command_port.get_index())
            if mode == "detect":
                self.phase_port = self.DeclareVectorOutputPort("phase", 1, self._calc_phase,
                                                               {phase_ticket})
                return
            self.tau_descent_port = self.DeclareVectorInputPort("tau_descent", 1)
            self.tau_landing_port = self.DeclareVectorInputPort("tau_landing", 1)
            self.pressure_descent_port = self.DeclareVectorInputPort("pressure_descent", 1)
            self.pressure_landing_port = self.DeclareVectorInputPort("pressure_landing", 1)

            def tickets(*ports):
                return {phase_ticket} | {self.input_port_ticket(p.get_index()) for p in ports}

            self.tau_port = self.DeclareVectorOutputPort(
                "tau", 1, self._calc_tau, tickets(self.tau_descent_port, self.tau_landing_port))
            self.pressure_command_port = self.DeclareVectorOutputPort(
                "pressure_command", 1, self._calc_pressure_command,
                tickets(self.pressure_descent_port, self.pressure_landing_port))
            self.phase_port = self.DeclareVectorOutputPort("phase", 1, self._calc_phase,
                                                           {phase_ticket})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.mode, converter=converter)

        def fresh_copy(self):
            """An equal, unconnected supervisor for another diagram (Drake's ``Clone``
            converts through AutoDiffXd, which the witness modes refuse)."""
            copy = Impl(self.mode)
            copy.set_name(self.get_name())
            return copy

        # -- phase --------------------------------------------------------------------

        def _landing_condition(self, context):
            """True (or a Formula) in the landing phase."""
            if self.mode in WITNESS_MODES:
                return self._phase_value(context) >= 0.5
            return self.phase_command_port.Eval(context)[0] >= 0.5

        def _phase_value(self, context):
            return context.get_discrete_state(self.phase_state_index).GetAtIndex(0)

        def _carrying_phase_command(self, context, value):
            """``value``; in ``input`` mode carrying ``phase_command``'s derivatives
            (:func:`~sgo_drake.scalar.carrying`), so that every output has some even when
            the routed inputs are constants."""
            if self.mode in WITNESS_MODES:
                return value
            return carrying(value, self.phase_command_port.Eval(context)[0])

        def phase(self, context):
            """0 (descent) or 1 (landing) in this system's context (any scalar in ``input``)."""
            return self._carrying_phase_command(
                context, ite(self._landing_condition(context), float(LANDING), float(DESCENT)))

        def touchdown_time(self, context):
            """Time of the switch [s], or None before it (``witness`` mode only)."""
            self._require_witness("touchdown_time")
            if self._phase_value(context) < 0.5:
                return None
            return float(context.get_discrete_state(self.phase_state_index).GetAtIndex(1))

        def set_phase(self, context, phase: int, touchdown_time: float = math.nan):
            """Write the phase (0 or 1) and touchdown time into a mutable context (``witness``).

            E.g. to start a landing-only run in phase 1 whatever ``x2``.
            """
            self._require_witness("set_phase")
            if phase not in (DESCENT, LANDING) or isinstance(phase, bool):
                raise ValueError(f"PhaseSupervisor phase = {phase!r} is invalid: allowed values "
                                 "are 0, 1")
            value = math.nan if phase == DESCENT else float(touchdown_time)
            context.SetDiscreteState(self.phase_state_index, np.array([float(phase), value]))

        def _require_witness(self, what):
            if self.mode not in WITNESS_MODES:
                raise ValueError(f"PhaseSupervisor.{what} needs mode = 'witness' or 'detect', not "
                                 f"{self.mode!r} (the phase is the phase_command input)")

        # -- witness and events (modes "witness", "detect") ---------------------------

        def _witness_value(self, context):
            return self.x2_port.Eval(context)[0]

        def DoGetWitnessFunctions(self, context):
            if self.mode in WITNESS_MODES and self._phase_value(context) < 0.5:
                return [self._touchdown_witness]
            return []

        def _set_landed(self, context, state):
            state.get_mutable_discrete_state(self.phase_state_index).SetFromVector(
                np.array([float(LANDING), context.get_time()]))

        def _on_touchdown(self, context, event, state):
            del event
            if self._phase_value(context) >= 0.5:
                return EventStatus.DidNothing()
            self._set_landed(context, state)
            return EventStatus.Succeeded()

        def _on_initialize(self, context, state):
            if self._phase_value(context) >= 0.5 or self.x2_port.Eval(context)[0] > 0:
                return EventStatus.DidNothing()
            self._set_landed(context, state)
            return EventStatus.Succeeded()

        # -- outputs ------------------------------------------------------------------

        def _route(self, context, descent_port, landing_port):
            return self._carrying_phase_command(
                context, ite(self._landing_condition(context), landing_port.Eval(context)[0],
                             descent_port.Eval(context)[0]))

        def _calc_tau(self, context, output):
            output.SetAtIndex(0, self._route(context, self.tau_descent_port,
                                             self.tau_landing_port))

        def _calc_pressure_command(self, context, output):
            output.SetAtIndex(0, self._route(context, self.pressure_descent_port,
                                             self.pressure_landing_port))

        def _calc_phase(self, context, output):
            output.SetAtIndex(0, self.phase(context))

    return Impl


PhaseSupervisor = PhaseSupervisor_[None]
