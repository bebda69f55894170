"""The controller registries: name -> ``add(inputs) -> ports``, one per phase, one mechanism.

A builder looks a controller up by name (``DESCENT_CONTROLLERS[name](inputs)``), so a new
controller slots in without touching the builders, the results or the CLI. The descent
controllers' interface (:class:`ControllerInputs`, :class:`ControllerPorts`) lives here, so
that the modules that register controllers (``controllers.py``: the PdTRC;
``baseline_controllers.py``: FF-PID and OF-MPC) import this module and not each other.
The landing interface is ``landing.py``'s, beside the landing controllers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sgo_drake.params import SgoParams


class ControllerRegistry(dict):
    """Controllers of one phase by name; :meth:`register` is the decorator that adds one."""

    def __init__(self, phase: str):
        super().__init__()
        self.phase = phase

    def register(self, name: str):
        """Decorator: make ``add(inputs) -> ports`` selectable as ``name``."""

        def decorator(fn):
            if name in self:
                raise ValueError(f"{self.phase} controller {name!r} is already registered")
            self[name] = fn
            return fn

        return decorator


@dataclass
class ControllerInputs:
    """What a descent controller may connect to.

    ``measured`` holds the sensor ports (noisy where noise is on): ``omega``,
    ``omega_dot``, ``F_p``, ``x1``, ``x1_dot``, ``x2``, ``x2_dot``. ``reference`` holds
    ``omega_ref``, ``omega_ref_dot``, ``force_ref``. ``params`` is the controller's nominal
    model (the paper's barred values).
    """

    builder: object
    params: SgoParams
    a_r: float
    measured: dict
    reference: dict
    sample_period: float = 0.0


@dataclass
class ControllerPorts:
    """What a descent controller gives back to the builder."""

    tau_command: object  # output port, N m, before saturation
    tau_applied_inputs: list = field(default_factory=list)  # inputs fed the applied torque
    logged: dict = field(default_factory=dict)  # extra signals to log, name -> port
    systems: dict = field(default_factory=dict)  # its systems, by role
    holds_output: bool = False  # a discrete controller: the builder adds no zero-order hold


#: The descent controllers (``controllers.py``, ``baseline_controllers.py`` register).
DESCENT_CONTROLLERS = ControllerRegistry("descent")

#: The landing controllers (``landing.py`` registers).
LANDING_CONTROLLERS = ControllerRegistry("landing")
