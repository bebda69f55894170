"""sgo-drake: suspension-based gravity offloading rigs on Drake.

Implements Yan, Lu, Yang, Li, "Predefined-Time Robust Control for a Suspension-Based
Gravity Offloading System", Aerospace 12(6), 495 (2025), as Drake LeafSystems and Diagrams.

The names a user needs are importable from here::

    from sgo_drake import SgoParams, Scenario, build_descent, simulate, descent_metrics

They load lazily (PEP 562), so ``import sgo_drake`` does not import pydrake or matplotlib;
the first use of a name imports the module that defines it.
"""

from __future__ import annotations

from sgo_drake.lazy import lazy_names

__version__ = "0.2.0"

#: Public name -> module that defines it.
_EXPORTS = {
    # parameters and runs
    "SgoParams": "sgo_drake.params",
    "Scenario": "sgo_drake.params",
    "DisturbanceParams": "sgo_drake.params",
    "RigParams": "sgo_drake.params",
    "PamParams": "sgo_drake.params",
    "SupportParams": "sgo_drake.params",
    "ActuatorLimits": "sgo_drake.params",
    "ObserverParams": "sgo_drake.params",
    "DescentControllerParams": "sgo_drake.params",
    "LandingControllerParams": "sgo_drake.params",
    "SensorParams": "sgo_drake.params",
    "FfPidParams": "sgo_drake.params",
    "OfMpcParams": "sgo_drake.params",
    "LandingOfMpcParams": "sgo_drake.params",
    "LandingFfPidParams": "sgo_drake.params",
    "Specs": "sgo_drake.params",
    "operating_point": "sgo_drake.params",
    "parameter_table": "sgo_drake.params",
    "load_yaml": "sgo_drake.params",
    "dump_yaml": "sgo_drake.params",
    "RunConfig": "sgo_drake.scenarios",
    "SCENARIOS": "sgo_drake.scenarios",
    "resolve_run": "sgo_drake.scenarios",
    "run": "sgo_drake.scenarios",
    "compare": "sgo_drake.scenarios",
    # diagrams
    "ClosedLoop": "sgo_drake.diagrams.loop",
    "build_descent": "sgo_drake.diagrams.descent",
    "build_landing": "sgo_drake.diagrams.landing",
    "build_mission": "sgo_drake.diagrams.mission",
    "build_plant_diagram": "sgo_drake.diagrams.plant",
    "ControllerConfig": "sgo_drake.diagrams.controllers",
    "ControllerInputs": "sgo_drake.diagrams.controllers",
    "ControllerPorts": "sgo_drake.diagrams.controllers",
    "add_controller": "sgo_drake.diagrams.controllers",
    "controller_config": "sgo_drake.diagrams.controllers",
    "DescentPdtrc": "sgo_drake.diagrams.controllers",
    "DescentFfPid": "sgo_drake.diagrams.baseline_controllers",
    "DescentOfMpc": "sgo_drake.diagrams.baseline_controllers",
    "LandingPdtrc": "sgo_drake.diagrams.landing_controllers",
    "LandingFfPid": "sgo_drake.diagrams.landing_controllers",
    "LandingOfMpc": "sgo_drake.diagrams.landing_controllers",
    # simulation and metrics
    "simulate": "sgo_drake.analysis.simulate",
    "SimulationResult": "sgo_drake.analysis.simulate",
    "SimulationError": "sgo_drake.analysis.simulate",
    "CompiledBackendFallback": "sgo_drake.analysis.simulate",
    "compile_loop": "sgo_drake.diagrams.compiled",
    "BACKENDS": "sgo_drake.catalog",
    "descent_metrics": "sgo_drake.analysis.metrics",
    "landing_metrics": "sgo_drake.analysis.landing_metrics",
    "find_touchdown": "sgo_drake.analysis.landing_metrics",
    # linearisation and frequency analysis
    "linearize_closed_loop": "sgo_drake.analysis.linear",
    "snapshot": "sgo_drake.analysis.linear",
    "trim": "sgo_drake.analysis.linear",
    "LinearModel": "sgo_drake.analysis.linear",
    "LinearizationError": "sgo_drake.analysis.linear",
    "margins": "sgo_drake.analysis.frequency",
    "analyse_loop": "sgo_drake.analysis.frequency",
    "bode": "sgo_drake.analysis.frequency",
    "bode_figure": "sgo_drake.analysis.frequency",
    "loop_comparison_figure": "sgo_drake.analysis.frequency",
    "linearize_phase": "sgo_drake.analysis.landing_linear",
    "analyse_phase_loop": "sgo_drake.analysis.landing_linear",
    "landing_rest_point": "sgo_drake.analysis.landing_linear",
    "sine_sweep": "sgo_drake.analysis.sweep",
    # figures and the paper's figure set
    "descent_figure": "sgo_drake.plotting",
    "landing_figure": "sgo_drake.plotting",
    "comparison_figure": "sgo_drake.plotting",
    "reproduce": "sgo_drake.reproduction",
    "draw_diagram": "sgo_drake.drawing",
    # the LeafSystems
    "MotorDrum": "sgo_drake.systems.motor_drum",
    "PneumaticMuscle": "sgo_drake.systems.pneumatic_muscle",
    "SuspendedLoad": "sgo_drake.systems.suspended_load",
    "LandingSupport": "sgo_drake.systems.landing_support",
    "DrumTorqueDisturbance": "sgo_drake.systems.disturbances",
    "IrregularForceDisturbance": "sgo_drake.systems.disturbances",
    "DescentReference": "sgo_drake.systems.descent_reference",
    "PdTDisturbanceObserver": "sgo_drake.systems.pdt_observer",
    "PdTDescentController": "sgo_drake.systems.pdt_descent_controller",
    "FeedforwardPidController": "sgo_drake.systems.ff_pid_controller",
    "OutputFeedbackMpcController": "sgo_drake.systems.of_mpc_controller",
    "ImpedanceMotorController": "sgo_drake.systems.impedance_motor_controller",
    "PdTLandingPamController": "sgo_drake.systems.pdt_landing_pam_controller",
    "ForceTrackingPamController": "sgo_drake.systems.pdt_landing_pam_controller",
    "LandingPidController": "sgo_drake.systems.landing_pid_controller",
    "LandingMpcController": "sgo_drake.systems.landing_mpc_controller",
    "PhaseSupervisor": "sgo_drake.systems.phase_supervisor",
    "FilteredDerivative": "sgo_drake.systems.sensors",
}

__all__ = ["__version__", *_EXPORTS]


#: Public names whose defining module spells them differently.
_RENAMED = {"loop_comparison_figure": "comparison_figure"}


# the first use of a name imports its module (``sgo_drake.lazy``)
__getattr__, __dir__ = lazy_names(__name__, _EXPORTS, _RENAMED)
