"""Controllers as typed configs: one kind per frozen dataclass, one registry, one dispatch.

A controller kind is a frozen dataclass subclassing :class:`ControllerConfig` with its
phase and name as class keywords; its fields are its options and its ``add(inputs)``
wires it. Declaring the class registers it::

    @dataclass(frozen=True)
    class PdGravity(ControllerConfig, phase="descent", name="pd_gravity"):
        omega_n: float = 400.0

        def add(self, ci: ControllerInputs) -> ControllerPorts:
            ...

A builder resolves its ``controller`` argument (a name, or a config) with
:func:`controller_config` and wires it with :func:`add_controller`, the one function every
loop calls, which checks what the controller gives back. The interface lives here, so
the modules that declare kinds (``controllers.py``: the PdTRC; ``baseline_controllers.py``:
FF-PID and OF-MPC; ``landing.py``: the landing kinds) import this module and not each other.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

from sgo_drake.params import OperatingPoint, SgoParams, check_choice

#: The phases a controller kind is declared for.
CONTROLLER_PHASES = ("descent", "landing")

#: The signals a builder feeds back to a controller's inputs (``ControllerPorts.feeds``):
#: the torque applied to the rig, the pressure commanded to it, the phase (0 or 1).
FEEDS = ("tau_applied", "pressure_applied", "phase")


@dataclass
class ControllerInputs:
    """What a controller may connect to, in either phase.

    ``measured`` holds the sensor ports (noisy where noise is on): ``omega``,
    ``omega_dot``, ``F_p``, ``x1``, ``x1_dot``, ``x2``, ``x2_dot``. ``reference`` holds the
    descent reference ``omega_ref``, ``omega_ref_dot``, ``force_ref`` (empty in a landing
    run). ``params`` is the controllers' nominal model (the paper's barred values) and
    ``operating_point`` its PAM operating point at the gravity target (``F_s``, ``u0``,
    ``K_a``, ``K_b``, ``K_c``). ``observer`` is an already-built load-cell PdT observer to
    reuse (a mission shares one between the phases), or None. ``initial_state`` is the rig
    state the run starts from when the controller's states start with it (a landing-only
    run), or None.
    """

    builder: object
    params: SgoParams
    a_r: float
    measured: dict
    operating_point: OperatingPoint
    reference: dict = field(default_factory=dict)
    sample_period: float = 0.0
    observer: object = None
    initial_state: object = None


@dataclass
class ControllerPorts:
    """What a controller gives back to the builder.

    ``feeds`` names, for each signal of :data:`FEEDS` the controller reads back, its input
    ports; the builder connects them (``tau_applied``: the torque at the rig,
    ``pressure_applied``: the pressure commanded to it, ``phase``: 0 before touchdown, 1
    after). ``holds_output``: a discrete controller, so the builder adds no zero-order hold.
    """

    tau_command: object  # output port, N m, before saturation
    pressure_command: object = None  # output port, bar, within [u_min, u_max]; landing only
    feeds: dict = field(default_factory=dict)  # FEEDS name -> [input ports]
    logged: dict = field(default_factory=dict)  # extra signals to log, name -> port
    systems: dict = field(default_factory=dict)  # its systems, by role
    holds_output: bool = False

    def fed(self, signal: str) -> list:
        """The input ports fed ``signal`` (one of :data:`FEEDS`)."""
        return list(self.feeds.get(signal, ()))


class ControllerRegistry(dict):
    """Controller kinds of one phase: name -> config class (filled by declaring a kind)."""

    def __init__(self, phase: str):
        super().__init__()
        self.phase = phase


#: Registered controller kinds by phase.
CONTROLLERS = {phase: ControllerRegistry(phase) for phase in CONTROLLER_PHASES}

#: The descent kinds (``controllers.py``, ``baseline_controllers.py`` declare them).
DESCENT_CONTROLLERS = CONTROLLERS["descent"]

#: The landing kinds (``landing.py`` declares them).
LANDING_CONTROLLERS = CONTROLLERS["landing"]


@dataclass(frozen=True)
class ControllerConfig:
    """Base of the controller kinds; see the module docstring.

    Class attributes a kind may set: ``shares_observer`` (True: it accepts a shared
    load-cell observer in ``ControllerInputs.observer``; the mission then builds one for
    both phases).
    """

    phase: ClassVar[str] = ""
    name: ClassVar[str] = ""
    shares_observer: ClassVar[bool] = False

    def __init_subclass__(cls, phase: str | None = None, name: str | None = None, **kwargs):
        super().__init_subclass__(**kwargs)
        if name is None:  # a base for other kinds, not selectable itself
            return
        check_choice("phase", phase, CONTROLLER_PHASES)
        registry = CONTROLLERS[phase]
        if name in registry:
            raise ValueError(f"{phase} controller {name!r} is already registered")
        cls.phase, cls.name = phase, name
        registry[name] = cls

    def add(self, inputs: ControllerInputs) -> ControllerPorts:
        """Add this controller's systems to ``inputs.builder``, connected to the inputs."""
        raise NotImplementedError(f"{type(self).__name__} does not define add(inputs)")


def controller_config(phase: str, controller, **options) -> ControllerConfig:
    """The config a builder runs: ``controller`` is a kind's name (built with ``options``
    for the fields that kind has) or a config of ``phase``.

    An option the kind has no field for must be at its default (None means default); it
    is refused otherwise, naming the option, the value and the kinds that take it.
    """
    registry = CONTROLLERS[phase]
    if isinstance(controller, ControllerConfig):
        if controller.phase != phase:
            raise ValueError(f"controller = {controller!r} is a {controller.phase or 'base'} "
                             f"controller; a {phase} one is needed")
        given = {k: v for k, v in options.items() if v is not None}
        if given:
            raise ValueError(f"{', '.join(given)} = {', '.join(map(repr, given.values()))} "
                             f"given beside the config {controller!r}: set it in the config")
        return controller
    check_choice("controller", controller, sorted(registry))
    kind = registry[controller]
    names = {f.name for f in dataclasses.fields(kind)}
    for key, value in options.items():
        if key not in names and value is not None:
            takers = sorted(n for n, k in registry.items()
                            if key in {f.name for f in dataclasses.fields(k)})
            raise ValueError(f"{key} = {value!r} is invalid for controller {controller!r}: "
                             f"{key} is an option of {', '.join(takers) or 'no controller'} "
                             f"only (leave it at its default)")
    return kind(**{k: v for k, v in options.items() if k in names and v is not None})


def add_controller(config: ControllerConfig, inputs: ControllerInputs) -> ControllerPorts:
    """Wire ``config`` into ``inputs.builder``: the one place every loop adds a controller.

    Raises ValueError if the ports it gives back miss a command its phase needs or name a
    feed no builder gives.
    """
    ports = config.add(inputs)
    where = f"{config.phase} controller {config.name!r}"
    if not isinstance(ports, ControllerPorts):
        raise TypeError(f"{where}: add() returned {type(ports).__name__}, not ControllerPorts")
    if ports.tau_command is None:
        raise ValueError(f"{where}: add() gave no tau_command")
    if (ports.pressure_command is None) == (config.phase == "landing"):
        need = "needs" if config.phase == "landing" else "takes no"
        raise ValueError(f"{where}: a {config.phase} controller {need} pressure_command")
    unknown = sorted(set(ports.feeds) - set(FEEDS))
    if unknown:
        raise ValueError(f"{where}: feeds {', '.join(unknown)} are invalid: allowed values "
                         f"are {', '.join(FEEDS)}")
    return ports
