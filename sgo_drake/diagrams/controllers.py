"""Motor-torque controllers for the descent, as pluggable diagram fragments.

A controller is a function ``add(inputs: ControllerInputs) -> ControllerPorts`` registered
under a name with :func:`register_descent_controller`. The builders look the name up in
``DESCENT_CONTROLLERS``, so a new controller slots in without touching the builders, the
results or the CLI. Sampling, torque saturation, measurement noise and the acceleration
signal are applied by the builder, the same for every controller.
"""

from __future__ import annotations

from sgo_drake.diagrams.registry import (  # noqa: F401  (the interface, re-exported)
    DESCENT_CONTROLLERS, ControllerInputs, ControllerPorts)
from sgo_drake.systems.pdt_descent_controller import PdTDescentController
from sgo_drake.systems.pdt_observer import PdTDisturbanceObserver, check_sample_period


#: :meth:`ControllerRegistry.register` of the descent registry.
register_descent_controller = DESCENT_CONTROLLERS.register


def add_observer(builder, params, measured: dict, sample_period: float,
                 form: str = "descent", name: str = "pdt_observer"):
    """The PdT disturbance observer (eq. 15) in ``form`` (``descent``, or ``load_cell``:
    it also reads the measured ``F_p``) wired to the measurements; its ``tau_applied``
    input is left for the builder (the applied torque). The one place an observer is
    wired, for both phases.

    Raises ValueError if ``sample_period`` (``sensors.sample_period``) is past the sampled
    observer's stability bound (:func:`~sgo_drake.systems.pdt_observer.
    check_sample_period`).
    """
    check_sample_period(params.observer, sample_period)
    observer = builder.AddNamedSystem(
        name, PdTDisturbanceObserver(params.rig, params.observer, form=form,
                                     sample_period=sample_period))
    builder.Connect(measured["omega"], observer.GetInputPort("omega"))
    builder.Connect(measured["omega_dot"], observer.GetInputPort("omega_dot"))
    if form == "load_cell":
        builder.Connect(measured["F_p"], observer.GetInputPort("cable_force"))
    return observer


def add_pdt_observer(ci: ControllerInputs, form: str = "descent"):
    """:func:`add_observer` for a descent controller's inputs ``ci``."""
    return add_observer(ci.builder, ci.params, ci.measured, ci.sample_period, form)


def add_pdtrc_with_observer(ci: ControllerInputs, observer) -> ControllerPorts:
    """The PdT robust controller (eq. 22, or eq. 20 if strict) fed by ``observer``'s d_hat."""
    b = ci.builder
    controller = b.AddNamedSystem(
        "pdtrc", PdTDescentController(ci.params.rig, ci.params.descent, ci.params.limits,
                                      saturate=False))
    b.Connect(ci.measured["omega"], controller.GetInputPort("omega"))
    b.Connect(ci.reference["omega_ref"], controller.GetInputPort("omega_ref"))
    b.Connect(ci.reference["omega_ref_dot"], controller.GetInputPort("omega_ref_dot"))
    b.Connect(observer.GetOutputPort("d_hat"), controller.GetInputPort("d_hat"))
    return ControllerPorts(tau_command=controller.GetOutputPort("tau"),
                           systems={"observer": observer, "controller": controller})


@register_descent_controller("pdtrc")
def add_pdtrc(ci: ControllerInputs) -> ControllerPorts:
    """PdT observer (eq. 15) plus PdT robust controller (eq. 22, or eq. 20 if strict)."""
    observer = add_pdt_observer(ci)
    ports = add_pdtrc_with_observer(ci, observer)
    ports.tau_applied_inputs = [observer.GetInputPort("tau_applied")]
    ports.logged = {"d_hat": observer.GetOutputPort("d_hat")}
    return ports


# the baselines register too (they import the registry, not this module: no cycle)
from sgo_drake.diagrams import baseline_controllers  # noqa: E402,F401
