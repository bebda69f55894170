"""Every built-in controller kind: importing this module declares them all.

A kind is a config class (:class:`~sgo_drake.diagrams.registry.ControllerConfig`); the
builders resolve a name to it (:func:`controller_config`) and wire it with
:func:`add_controller`, so a new kind slots in without touching the builders, the results
or the CLI. Sampling, torque saturation, measurement noise and the acceleration signal are
applied by the builder, the same for every controller.

=================  ===========================  =====================================
phase              kinds                        module
=================  ===========================  =====================================
descent            ``pdtrc`` (the paper's)      here (:class:`DescentPdtrc`)
descent            ``ffpid``, ``ofmpc``         ``baseline_controllers.py``
landing            ``pdtrc``, ``ffpid``,        ``landing_controllers.py``
                   ``ofmpc``
=================  ===========================  =====================================

Read the registries (``DESCENT_CONTROLLERS``, ``LANDING_CONTROLLERS``, ``CONTROLLERS``)
from here, not from ``registry.py``, so that the built-in kinds are in them.
"""

from __future__ import annotations

from dataclasses import dataclass

from sgo_drake.diagrams import baseline_controllers, landing_controllers
from sgo_drake.diagrams.registry import (CONTROLLERS, DESCENT_CONTROLLERS, LANDING_CONTROLLERS,
                                         ControllerConfig, ControllerInputs, ControllerPorts,
                                         add_controller, controller_config)
from sgo_drake.diagrams.wiring import add_observer
from sgo_drake.systems.pdt_descent_controller import PdTDescentController

#: The interface (``registry.py``'s), and the modules whose import declares the other kinds.
__all__ = ["CONTROLLERS", "DESCENT_CONTROLLERS", "LANDING_CONTROLLERS", "ControllerConfig",
           "ControllerInputs", "ControllerPorts", "DescentPdtrc", "add_controller",
           "baseline_controllers", "controller_config", "landing_controllers"]


@dataclass(frozen=True)
class DescentPdtrc(ControllerConfig, phase="descent", name="pdtrc"):
    """PdT observer (eq. 15) plus PdT robust controller (eq. 22, or eq. 20 if strict).

    With a shared observer in the inputs (a mission's load-cell one) it adds none and
    feeds nothing back; otherwise its own descent-form observer reads the applied torque.
    """

    shares_observer = True

    def add(self, ci: ControllerInputs) -> ControllerPorts:
        b = ci.builder
        observer = ci.observer
        feeds, logged = {}, {}
        if observer is None:
            observer = add_observer(b, ci.params, ci.measured, ci.sample_period)
            feeds = {"tau_applied": [observer.GetInputPort("tau_applied")]}
            logged = {"d_hat": observer.GetOutputPort("d_hat")}
        controller = b.AddNamedSystem(
            "pdtrc", PdTDescentController(ci.params.rig, ci.params.descent, ci.params.limits,
                                          saturate=False))
        b.Connect(ci.measured["omega"], controller.GetInputPort("omega"))
        b.Connect(ci.reference["omega_ref"], controller.GetInputPort("omega_ref"))
        b.Connect(ci.reference["omega_ref_dot"], controller.GetInputPort("omega_ref_dot"))
        b.Connect(observer.GetOutputPort("d_hat"), controller.GetInputPort("d_hat"))
        return ControllerPorts(tau_command=controller.GetOutputPort("tau"), feeds=feeds,
                               logged=logged,
                               systems={"observer": observer, "controller": controller})
