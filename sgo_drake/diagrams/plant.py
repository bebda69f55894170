"""The rig as one Drake Diagram block: motor-drum, PAM, load and landing support.

``build_plant_diagram`` builds the block (named ``rig``), its signals exported by name;
``add_plant`` adds it to a caller's ``DiagramBuilder`` as ONE subsystem, the way every
loop builder takes it, and returns a :class:`PlantHandles` whose ``inputs`` and ``outputs``
are the block's exported ports (to connect or log) and whose ``motor_drum``, ``pam``,
``load``, ``support`` are the parts inside (their states, their contexts from the root).

Signals (SI units, up positive):

========================  ===============================================================
inputs                    ``tau`` (N m, reducer output), ``pressure_command`` (bar,
                          ``full`` only), ``drum_disturbance`` (N m), ``load_disturbance``
                          (N)
outputs                   ``x1``, ``x1_dot``, ``omega``, ``omega_dot``, ``x2``, ``x2_dot``,
                          ``F_p`` (PAM force, the load-cell reading), ``F_g`` (support force),
                          and ``u`` (PAM pressure acting) and ``x_p`` (PAM length), ``full``
                          only
========================  ===============================================================

The ``reduced`` plant is the paper's eq. (7): a rigid PAM, ``x2 = x1``, no support.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.params import check_choice, SgoParams
from sgo_drake.systems.checks import expect_instance
from sgo_drake.systems.landing_support import LandingSupport
from sgo_drake.systems.motor_drum import MotorDrum
from sgo_drake.systems.pneumatic_muscle import PneumaticMuscle
from sgo_drake.systems.suspended_load import SuspendedLoad

PLANT_VARIANTS = ("full", "reduced")


@dataclass
class PlantHandles:
    """The plant's systems and its signal ports, by name."""

    variant: str
    motor_drum: object
    pam: object = None
    load: object = None
    support: object = None
    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    rig: object = None  # the block (a Diagram) the parts live in


def add_plant(builder: DiagramBuilder, params: SgoParams, variant: str = "full") -> PlantHandles:
    """Add the rig to ``builder`` as one subsystem (:func:`build_plant_diagram`); its
    inputs are left unconnected for the caller."""
    expect_instance("add_plant", "builder", builder, DiagramBuilder)
    expect_instance("add_plant", "params", params, SgoParams)
    check_choice("plant", variant, PLANT_VARIANTS)
    rig, handles = build_plant_diagram(params, variant)
    builder.AddSystem(rig)
    return handles


def _add_parts(builder: DiagramBuilder, params: SgoParams, variant: str) -> PlantHandles:
    """The rig's parts wired into ``builder``; handles on the parts' own ports."""
    if variant == "reduced":
        drum = builder.AddNamedSystem("motor_drum", MotorDrum(params.rig, "reduced"))
        zero = builder.AddNamedSystem("no_support", ConstantVectorSource([0.0]))
        h = PlantHandles(variant, drum)
        h.inputs = {"tau": drum.GetInputPort("tau"),
                    "drum_disturbance": drum.GetInputPort("drum_disturbance"),
                    "load_disturbance": drum.GetInputPort("load_disturbance")}
        h.outputs = {"x1": drum.GetOutputPort("x1"), "x1_dot": drum.GetOutputPort("x1_dot"),
                     "omega": drum.GetOutputPort("omega"),
                     "omega_dot": drum.GetOutputPort("omega_dot"),
                     "x2": drum.GetOutputPort("x1"), "x2_dot": drum.GetOutputPort("x1_dot"),
                     "F_p": drum.GetOutputPort("cable_force"),
                     "F_g": zero.get_output_port()}
        return h

    drum = builder.AddNamedSystem("motor_drum", MotorDrum(params.rig, "full"))
    pam = builder.AddNamedSystem("pam", PneumaticMuscle(params.pam))
    load = builder.AddNamedSystem("load", SuspendedLoad(params.rig))
    support = builder.AddNamedSystem("support", LandingSupport(params.support))
    connect = builder.Connect
    connect(drum.GetOutputPort("x1"), pam.GetInputPort("x1"))
    connect(drum.GetOutputPort("x1_dot"), pam.GetInputPort("x1_dot"))
    connect(load.GetOutputPort("x2"), pam.GetInputPort("x2"))
    connect(load.GetOutputPort("x2_dot"), pam.GetInputPort("x2_dot"))
    connect(pam.GetOutputPort("force"), drum.GetInputPort("cable_force"))
    connect(pam.GetOutputPort("force"), load.GetInputPort("cable_force"))
    connect(load.GetOutputPort("x2"), support.GetInputPort("x2"))
    connect(load.GetOutputPort("x2_dot"), support.GetInputPort("x2_dot"))
    connect(support.GetOutputPort("force"), load.GetInputPort("support_force"))
    h = PlantHandles(variant, drum, pam, load, support)
    h.inputs = {"tau": drum.GetInputPort("tau"),
                "pressure_command": pam.GetInputPort("pressure_command"),
                "drum_disturbance": drum.GetInputPort("drum_disturbance"),
                "load_disturbance": load.GetInputPort("load_disturbance")}
    h.outputs = {"x1": drum.GetOutputPort("x1"), "x1_dot": drum.GetOutputPort("x1_dot"),
                 "omega": drum.GetOutputPort("omega"),
                 "omega_dot": drum.GetOutputPort("omega_dot"),
                 "x2": load.GetOutputPort("x2"), "x2_dot": load.GetOutputPort("x2_dot"),
                 "F_p": pam.GetOutputPort("force"), "F_g": support.GetOutputPort("force"),
                 "u": pam.GetOutputPort("pressure"), "x_p": pam.GetOutputPort("length")}
    return h


def build_plant_diagram(params: SgoParams, variant: str = "full"):
    """The rig as one Diagram block named ``rig``, every signal exported by name. Returns
    (diagram, handles): ``handles.inputs`` / ``outputs`` are the diagram's ports,
    ``handles.motor_drum`` ... the parts inside it."""
    expect_instance("build_plant_diagram", "params", params, SgoParams)
    check_choice("plant", variant, PLANT_VARIANTS)
    builder = DiagramBuilder()
    parts = _add_parts(builder, params, variant)
    for name, port in parts.inputs.items():
        builder.ExportInput(port, name)
    for name, port in parts.outputs.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("rig")
    h = PlantHandles(variant, parts.motor_drum, parts.pam, parts.load, parts.support,
                     rig=diagram)
    h.inputs = {name: diagram.GetInputPort(name) for name in parts.inputs}
    h.outputs = {name: diagram.GetOutputPort(name) for name in parts.outputs}
    return diagram, h


# --------------------------------------------------------------------------------------
# Initial states.


@dataclass(frozen=True)
class PlantState:
    """A rig state and the inputs that go with it."""

    x1: float
    omega: float
    x2: float
    x2_dot: float
    u: float  # PAM pressure (bar)
    tau: float  # reducer torque that holds or drives this state (N m)


def descent_equilibrium(params: SgoParams, a_r: float, h: float) -> PlantState:
    """Start of the descent (R-4): at rest at height h, PAM at x_p0 and u0 holding F_s.

    With F_p = F_s = M (g - a_r) the load accelerates at -a_r from the first instant; the
    torque returned gives the drum the same acceleration (omega_dot = -a_r / R).
    """
    from sgo_drake.params import operating_point

    expect_instance("descent_equilibrium", "params", params, SgoParams)
    op = operating_point(params, a_r)
    rig = params.rig
    tau = rig.r * op.F_s - rig.J_L * a_r / rig.R + rig.drum_weight_torque
    return PlantState(x1=h, omega=0.0, x2=h, x2_dot=0.0, u=op.u0, tau=tau)


def hang_length(params: SgoParams, u: float) -> float:
    """PAM length x_p at which f_y(x_p, 0, u) = M g (the load's full weight)."""
    expect_instance("hang_length", "params", params, SgoParams)
    pam, rig = params.pam, params.rig
    a = pam.k21 + pam.k22 * u
    b = pam.k11 + pam.k12 * u
    c = pam.f1 + pam.f2 * u - rig.M * rig.g
    if abs(a) < 1e-12:
        roots = [-c / b]
    else:
        disc = b * b - 4 * a * c
        if disc < 0:
            raise ValueError(f"no PAM length holds the weight {rig.M * rig.g:.4g} N at u = {u} bar")
        roots = [(-b + s * math.sqrt(disc)) / (2 * a) for s in (1.0, -1.0)]
    # the physical root: positive slope (stable spring), nearest x_p0
    stable = [x for x in roots if (b + 2 * a * x) > 0 and x > 0]
    if not stable:
        raise ValueError(f"no stable PAM length holds the weight at u = {u} bar")
    return min(stable, key=lambda x: abs(x - pam.x_p0))


def hang_at_1g(params: SgoParams, h: float, u: float) -> PlantState:
    """Static 1 g hang at pressure u: the PAM stretched to carry M g, torque r M g."""
    expect_instance("hang_at_1g", "params", params, SgoParams)
    rig = params.rig
    x_p = hang_length(params, u)
    x2 = h
    return PlantState(x1=x2 + (x_p - params.pam.x_p0), omega=0.0, x2=x2, x2_dot=0.0, u=u,
                      tau=rig.r * rig.M * rig.g + rig.drum_weight_torque)


def set_plant_state(handles: PlantHandles, root_context, state: PlantState) -> None:
    """Write ``state`` into the plant's subsystems inside ``root_context``."""
    expect_instance("set_plant_state", "handles", handles, PlantHandles)
    expect_instance("set_plant_state", "state", state, PlantState)
    drum_ctx = handles.motor_drum.GetMyMutableContextFromRoot(root_context)
    drum_ctx.SetContinuousState(np.array([state.x1, state.omega]))
    if handles.variant == "full":
        load_ctx = handles.load.GetMyMutableContextFromRoot(root_context)
        load_ctx.SetContinuousState(np.array([state.x2, state.x2_dot]))
        pam_ctx = handles.pam.GetMyMutableContextFromRoot(root_context)
        if pam_ctx.num_continuous_states() > 0:
            pam_ctx.SetContinuousState(np.array([state.u]))
