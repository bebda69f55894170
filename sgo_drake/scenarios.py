"""The paper's runs by name: scenario name -> parameters, builder and metrics.

A :class:`RunConfig` holds every resolved parameter of one run; it is what ``params.yaml``
stores and what ``--config`` reloads. :func:`resolve_run` applies, in order, the named
scenario's defaults, a YAML file, and ``KEY=VALUE`` overrides; :func:`run` builds,
simulates and measures.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace

from sgo_drake.params import (DisturbanceParams, Scenario, SgoParams, check_choice, dump_yaml,
                              load_yaml)


@dataclass(frozen=True)
class ScenarioSpec:
    """A named run: which phase it exercises and its defaults."""

    phase: str  # "descent", "landing" or "mission"
    target: str
    t_final: float
    description: str
    disturbance: str = "none"
    h: float = 1.0
    overrides: tuple = ()  # KEY=VALUE assignments that make the scenario what it is


SCENARIOS = {
    "descent-moon": ScenarioSpec(
        "descent", "moon", 1.1,
        "lunar descent from rest at h = 1 m (paper Section 4.1, Figs. 3, 4, 6); touchdown "
        "would be at 1.107 s"),
    "descent-mars": ScenarioSpec(
        "descent", "mars", 0.73,
        "Martian descent from rest at h = 1 m (paper Section 4.1, Figs. 3, 5, 7); touchdown "
        "would be at 0.733 s"),
    "landing-moon": ScenarioSpec(
        "landing", "moon", 1.0,
        "lunar landing buffering from touchdown at sqrt(2 a_r h) = 1.807 m/s (paper Section "
        "4.2, Fig. 8); full plant"),
    "landing-mars": ScenarioSpec(
        "landing", "mars", 1.0,
        "Martian landing buffering from touchdown at 2.729 m/s (paper Section 4.2, Fig. 9); "
        "full plant"),
    "mission-moon": ScenarioSpec(
        "mission", "moon", 2.2,
        "lunar drop from rest at h = 1 m: descent, touchdown found by a witness at 1.107 s, "
        "landing; full plant"),
    "mission-mars": ScenarioSpec(
        "mission", "mars", 1.8,
        "Martian drop from rest at h = 1 m: descent, touchdown at 0.733 s, landing; full plant"),
}

#: The physical experiment's non-idealities, assumed for the buffer test (paper Section 5A):
#: a 30 ms valve lag, 5 kHz control, speed noise 1e-4 rad/s, load-cell noise 0.5 N.
EXPERIMENT_NON_IDEALITIES = (
    "pam.pressure_time_constant=0.03", "sensors.sample_period=2.0e-4",
    "sensors.omega_noise_std=1.0e-4", "sensors.force_noise_std=0.5",
    "sensors.acceleration_source=filtered")

SCENARIOS.update({
    "buffer-test-moon": ScenarioSpec(
        "landing", "moon", 1.0,
        "paper Section 5A tray test (Fig. 11a): 45 kg tray, F_s = 367.5 N, impact from "
        "h = 1 m, with assumed experiment non-idealities (30 ms valve lag, 5 kHz control, "
        "sensor noise)", overrides=EXPERIMENT_NON_IDEALITIES),
    "buffer-test-mars": ScenarioSpec(
        "landing", "mars", 1.0,
        "paper Section 5A tray test (Fig. 11b): 45 kg tray, F_s = 273.42 N, impact from "
        "h = 1 m, with the same assumed non-idealities", overrides=EXPERIMENT_NON_IDEALITIES),
    "rejection-moon": ScenarioSpec(
        "landing", "moon", 3.0,
        "paper Section 5B (Fig. 12): constant-force hold of the load resting on the support "
        "at its static sag under a seeded irregular force on the load, 20 N peak",
        disturbance="irregular", h=0.0, overrides=("scenario.start=rest",)),
})

#: Default plant of each phase: the paper's descent runs use eq. 7, landing needs the rig.
DEFAULT_PLANT = {"descent": "reduced", "landing": "full", "mission": "full"}


@dataclass(frozen=True)
class RunConfig:
    """Everything one run needs; ``params.yaml`` is this object."""

    scenario_name: str = "descent-moon"
    controller: str = "pdtrc"
    plant: str = "reduced"
    pam_law: str = "pdt"  # landing PAM law of pdtrc: pdt (eq. 29), force_tracking, constant
    scenario: Scenario = field(default_factory=Scenario)
    params: SgoParams = field(default_factory=SgoParams)

    def __post_init__(self):
        if self.scenario_name not in SCENARIOS:
            raise ValueError(f"scenario = {self.scenario_name!r} is invalid: allowed values "
                             f"are {', '.join(SCENARIOS)}")
        from sgo_drake.diagrams.landing import PAM_LAWS
        from sgo_drake.diagrams.plant import PLANT_VARIANTS

        phase = SCENARIOS[self.scenario_name].phase
        allowed = controllers_for(phase)
        if self.controller not in allowed:
            raise ValueError(f"controller = {self.controller!r} is invalid for {phase} "
                             f"scenarios: allowed values are {', '.join(allowed)}")
        plants = PLANT_VARIANTS if phase == "descent" else ("full",)
        if self.plant not in plants:
            raise ValueError(f"plant = {self.plant!r} is invalid for {phase} scenarios: "
                             f"allowed values are {', '.join(plants)}")
        check_choice("pam_law", self.pam_law, PAM_LAWS)


def controllers_for(phase: str) -> list:
    """Controller names valid for a phase (a mission needs both registries)."""
    from sgo_drake.diagrams.controllers import DESCENT_CONTROLLERS
    from sgo_drake.diagrams.landing import LANDING_CONTROLLERS

    if phase == "descent":
        return sorted(DESCENT_CONTROLLERS)
    if phase == "landing":
        return sorted(LANDING_CONTROLLERS)
    return sorted(set(DESCENT_CONTROLLERS) & set(LANDING_CONTROLLERS))


def default_run(name: str) -> RunConfig:
    """The named scenario's defaults."""
    check_choice("scenario", name, SCENARIOS)
    spec = SCENARIOS[name]
    scenario = Scenario(target=spec.target, t_final=spec.t_final, h=spec.h,
                        disturbance=DisturbanceParams(kind=spec.disturbance))
    config = RunConfig(scenario_name=name, plant=DEFAULT_PLANT[spec.phase], scenario=scenario)
    for assignment in spec.overrides:
        config = apply_override(config, assignment)
    return config


def _nested_yaml(dotted_key: str, value_text: str) -> str:
    parts = dotted_key.split(".")
    lines = [" " * (2 * i) + f"{p}:" for i, p in enumerate(parts)]
    lines[-1] += f" {value_text}"
    return "\n".join(lines) + "\n"


def _full_key(key: str) -> str:
    """Allow ``rig.m_l`` for ``params.rig.m_l`` and ``t_final`` for ``scenario.t_final``."""
    import dataclasses

    head = key.split(".")[0]
    if head in {f.name for f in dataclasses.fields(RunConfig)}:
        return key
    if head in {f.name for f in dataclasses.fields(SgoParams)}:
        return "params." + key
    if head in {f.name for f in dataclasses.fields(Scenario)}:
        return "scenario." + key
    return key


def apply_override(config: RunConfig, assignment: str) -> RunConfig:
    """``config`` with one ``KEY=VALUE`` applied (the value is read as YAML)."""
    key, sep, value = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(f"--set {assignment!r} is invalid: expected KEY=VALUE, "
                         "e.g. rig.m_l=50 or scenario.t_final=0.5")
    value = value.strip()
    if re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+", value):
        value = repr(float(value))  # YAML 1.1 reads 1e-4 (no dot) as a string
    return load_yaml(RunConfig, data=_nested_yaml(_full_key(key), value or "''"),
                     defaults=config)


def resolve_run(name: str, *, controller: str | None = None, plant: str | None = None,
                disturbance: str | None = None, t_final: float | None = None,
                config_file=None, overrides=(), pam_law: str | None = None) -> RunConfig:
    """Defaults of scenario ``name``, then ``config_file``, then options and overrides."""
    config = default_run(name)
    if config_file is not None:
        config = load_yaml(RunConfig, filename=config_file, defaults=config)
        if config.scenario_name != name:
            config = replace(config, scenario_name=name)
    if controller is not None:
        config = replace(config, controller=controller)
    if plant is not None:
        config = replace(config, plant=plant)
    if pam_law is not None:
        config = replace(config, pam_law=pam_law)
    scenario = config.scenario
    if disturbance is not None:
        scenario = replace(scenario, disturbance=replace(scenario.disturbance, kind=disturbance))
    if t_final is not None:
        scenario = replace(scenario, t_final=t_final)
    config = replace(config, scenario=scenario)
    for assignment in overrides:
        config = apply_override(config, assignment)
    return config


def landing_pam_law(config: RunConfig) -> str:
    """The PAM law the landing builders get: ``config.pam_law`` for ``pdtrc``; the
    baselines command the pressure themselves and take only the default."""
    return config.pam_law if config.controller == "pdtrc" else "pdt"


def build(config: RunConfig, log_period: float = 1e-3):
    """The closed loop of ``config``."""
    spec = SCENARIOS[config.scenario_name]
    if spec.phase == "descent":
        from sgo_drake.diagrams.descent import build_descent

        return build_descent(config.params, config.scenario, config.controller, config.plant,
                             log_period=log_period)
    if spec.phase == "landing":
        from sgo_drake.diagrams.landing import build_landing

        pam_law = landing_pam_law(config)
        return build_landing(config.params, config.scenario, config.controller, config.plant,
                             log_period=log_period, pam_law=pam_law)
    from sgo_drake.diagrams.mission import build_mission

    pam_law = landing_pam_law(config)
    return build_mission(config.params, config.scenario, config.controller, config.plant,
                         log_period=log_period, pam_law=pam_law)


def run(config: RunConfig, log_period: float = 1e-3):
    """Build, simulate and measure ``config``. Returns (result, metrics).

    ``metrics`` are results of the model only; the machine-dependent numbers (wall time,
    real-time factor, QP solves slower than the period) are
    ``analysis.metrics.wall_clock_metrics(result)``.
    """
    from sgo_drake.analysis.landing_metrics import landing_metrics
    from sgo_drake.analysis.metrics import descent_metrics, qp_metrics
    from sgo_drake.analysis.simulate import simulate

    closed_loop = build(config, log_period)
    result = simulate(closed_loop)
    phase = SCENARIOS[config.scenario_name].phase
    if phase == "descent":
        metrics = descent_metrics(result, config.params)
    else:
        metrics = landing_metrics(result, config.params)
        metrics.update(qp_metrics(result))
    return result, metrics


def linearize(config: RunConfig, break_signal: str = "tau", t_operating: float | None = None,
              phase: str | None = None, freq=None):
    """The loop analysis of ``config`` (a ``LoopAnalysis``) and its ``info`` dict.

    - a descent scenario: the descent loop linearised at a snapshot of its trajectory at
      ``t_operating`` (default ``min(0.2 s, t_final / 2)``; the reference ramps);
    - a landing scenario: the landing loop at its rest point at the static sag (trim);
    - a mission scenario: its PhaseSupervisor switches at touchdown (discrete state), so
      ``phase`` is required: ``"landing"`` (the mission diagram with its phase fixed at
      landing, at the rest point) or ``"descent"`` (phase fixed at descent, snapshot at
      ``t_operating``).

    Raises ValueError naming the option for a bad combination, before anything runs.
    """
    from sgo_drake.analysis.frequency import analyse_loop
    from sgo_drake.analysis.landing_linear import LANDING_BREAK_SIGNALS, analyse_phase_loop
    from sgo_drake.analysis.linear import (BREAK_SIGNALS, DEFAULT_OPERATING_TIME,
                                           LinearizationError)
    from sgo_drake.diagrams.landing import check_full_plant
    from sgo_drake.diagrams.mission import FIXED_PHASES

    kind = SCENARIOS[config.scenario_name].phase
    if kind == "mission" and phase is None:
        raise LinearizationError(
            f"scenario {config.scenario_name!r} is a mission: its PhaseSupervisor switches "
            "phase at touchdown (discrete state), which Linearize can not take; linearise one "
            "phase with the phase fixed on an input (PhaseSupervisor(mode='input')): pass "
            "phase 'descent' or 'landing' (--phase)")
    if kind != "mission" and phase is not None and phase != kind:
        raise ValueError(f"phase = {phase!r} is invalid for the {kind} scenario "
                         f"{config.scenario_name!r}: allowed value is {kind!r} (or none)")
    analysed = phase or kind
    if phase is not None:
        check_choice("phase", phase, tuple(FIXED_PHASES))
    check_choice("break_signal", break_signal,
                 BREAK_SIGNALS if kind == "descent" else LANDING_BREAK_SIGNALS)
    if kind != "descent":
        check_full_plant(config.plant, f"{kind} analysis")
    t_op = (min(DEFAULT_OPERATING_TIME, 0.5 * config.scenario.t_final)
            if t_operating is None else float(t_operating))
    info = {"scenario": config.scenario_name, "controller": config.controller,
            "plant": config.plant, "target": config.scenario.target, "phase": analysed}
    if kind == "descent":
        analysis = analyse_loop(config.params, config.scenario, config.controller,
                                config.plant, break_signal=break_signal, t=t_op, freq=freq)
    else:  # the landing loop, or the mission diagram with its phase fixed
        analysis = analyse_phase_loop(
            config.params, config.scenario, config.controller, landing_pam_law(config),
            phase=analysed, diagram=kind, t=t_op if analysed == "descent" else None,
            break_signal=break_signal, freq=freq)
    info["operating_point"] = (
        f"snapshot of the {'mission' if kind == 'mission' else 'descent'} trajectory at "
        f"t = {t_op:g} s" if analysed == "descent" else
        "landing rest at the static sag (trim)")
    return analysis, info


def dump_run_config(config: RunConfig) -> str:
    return dump_yaml(config)


#: Metrics tabled by ``compare`` for each scenario phase (name, unit): the descent metrics
#: (after T_p, T_o) for descent scenarios, the landing metrics (after touchdown, after
#: touchdown + T_d) for landing and mission scenarios. Machine-dependent numbers
#: (``analysis.metrics.WALL_CLOCK_KEYS``) are never among them: ``comparison_markdown``
#: lists them in a separate, labelled section.
DESCENT_COMPARISON_METRICS = (
    ("force_error_max", "N"), ("force_error_max_after_Tp", "N"),
    ("velocity_error_max_after_Tp", "m/s"), ("observer_error_max_after_To", "N m"),
    ("settling_time_force", "s"), ("torque_saturated_s", "s"), ("qp_failures", "-"),
)
LANDING_COMPARISON_METRICS = (
    ("touchdown_time", "s"), ("touchdown_speed", "m/s"),
    ("landing_force_error_max", "N"), ("force_error_at_touchdown_instant", "N"),
    ("landing_force_error_max_after_Td", "N"), ("landing_velocity_max_after_Td", "m/s"),
    ("meets_specs_after_Td", "-"), ("max_compression", "m"), ("stroke_exceeded", "-"),
    ("settling_time_force", "s after touchdown"),
    ("settling_time_velocity", "s after touchdown"), ("peak_support_force", "N"),
    ("pressure_saturated_s", "s"), ("torque_saturated_s", "s"),
    ("pam_left_valid_range", "-"), ("qp_failures", "-"), ("qp_failures_landing", "-"),
)
COMPARISON_METRICS = {"descent": DESCENT_COMPARISON_METRICS,
                      "landing": LANDING_COMPARISON_METRICS,
                      "mission": LANDING_COMPARISON_METRICS}

#: Why a metric of :data:`COMPARISON_METRICS` can have no value (nan) in a run.
EMPTY_METRIC_NOTES = {
    "force_error_at_touchdown_instant": "no sample is logged at the touchdown instant: a "
                                        "mission's touchdown falls between log samples",
    "landing_force_error_max_after_Td": "the run ends before touchdown + T_d",
    "landing_velocity_max_after_Td": "the run ends before touchdown + T_d",
}

#: Units of the wall-clock section of ``comparison_markdown``.
WALL_CLOCK_UNITS = {"wall_time_s": "s", "realtime_factor": "-"}

#: ``compare``'s disturbance when none is given, by phase: the paper compares the
#: controllers in the descent under d2 (Figs. 6-7); other scenarios keep their own.
COMPARE_DISTURBANCE = {"descent": "d2"}


def compare_disturbance(name: str, disturbance: str | None = None) -> str | None:
    """The disturbance ``compare`` runs scenario ``name`` with: ``disturbance`` if given,
    else d2 for a descent scenario (the paper's Figs. 6-7) and None (the scenario's own:
    none, or irregular for ``rejection-moon``) for a landing or mission scenario."""
    if disturbance is not None:
        return disturbance
    check_choice("scenario", name, SCENARIOS)
    return COMPARE_DISTURBANCE.get(SCENARIOS[name].phase)


def compare(config: RunConfig, controllers=("pdtrc", "ffpid", "ofmpc")):
    """Run ``config`` once per controller. Returns ({name: result}, {name: metrics}).

    The machine-dependent numbers of each run are
    ``analysis.metrics.wall_clock_metrics(results[name])``.
    """
    results, metrics = {}, {}
    for name in controllers:
        results[name], metrics[name] = run(replace(config, controller=name))
    return results, metrics


def _cell(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return value
    return f"{float(value):.4g}"


def _has_value(value) -> bool:
    """A value a reader can use: not missing and, for a number, finite."""
    if value is None or isinstance(value, (bool, str)):
        return value is not None
    return math.isfinite(float(value))


def comparison_markdown(config: RunConfig, metrics: dict, wall_clock: dict | None = None) -> str:
    """Markdown tables of ``metrics`` (controller -> metrics dict) for ``config``'s phase.

    The result rows are :data:`COMPARISON_METRICS` of the scenario's phase; a row no
    controller has a value for (missing or nan) is left out and named in a note.
    ``wall_clock`` (controller -> ``analysis.metrics.wall_clock_metrics``), if given, is
    a separate section: those numbers depend on the machine, not on the model.
    """
    from sgo_drake.plotting import controller_label

    names = list(metrics)
    phase = SCENARIOS[config.scenario_name].phase
    params = config.params
    labels = [controller_label(n) for n in names]
    if phase == "descent":
        window = (f"descent metrics: after T_p = {params.descent.T_p:g} s (force, velocity), "
                  f"after T_o = {params.observer.T_o:g} s (observer)")
    else:
        window = (f"{phase} metrics: over the samples after touchdown; after T_d = "
                  f"{params.landing.T_d:g} s from touchdown (residuals); objectives "
                  f"|F_p - F_s| <= {params.specs.eps_F:g} N, speeds <= "
                  f"{params.specs.eps_v:g} m/s")
    header = ["| metric | unit | " + " | ".join(labels) + " |",
              "|---|---|" + "---|" * len(names)]
    lines = [f"# {config.scenario_name}: {', '.join(labels)}",
             "",
             f"plant {config.plant}, disturbance {config.scenario.disturbance.kind}, "
             f"{config.scenario.t_final:g} s simulated, integrator "
             f"{config.scenario.simulator_config.integration_scheme}; {window}",
             ""] + header
    empty = []
    for key, unit in COMPARISON_METRICS[phase]:
        values = [metrics[name].get(key) for name in names]
        if not any(_has_value(v) for v in values):
            if any(key in metrics[name] for name in names):
                empty.append(key)
            continue
        lines.append(f"| {key} | {unit} | " + " | ".join(_cell(v) for v in values) + " |")
    if empty:
        lines += ["", "No value for any controller (nan: not measurable in this run): "
                  + ", ".join(f"{k} ({EMPTY_METRIC_NOTES[k]})" if k in EMPTY_METRIC_NOTES
                              else k for k in empty) + "."]
    if phase != "descent" and any(
            _has_value(metrics[n].get("force_error_at_touchdown_instant")) for n in names):
        lines += ["", "force_error_at_touchdown_instant is the sample logged at the "
                  "touchdown instant itself, which landing_force_error_max does not count "
                  "(it counts the samples after touchdown): see "
                  "sgo_drake.analysis.landing_metrics."]
    if wall_clock:
        keys = list(dict.fromkeys(k for n in names for k in wall_clock.get(n, {})))
        lines += ["", "## wall clock (machine-dependent)", "",
                  "Measured by this machine's clock, not results of the model: they change "
                  "from machine to machine and from run to run. qp_slow_solves counts QP "
                  "solves slower than the control period.", ""] + header
        for key in keys:
            unit = WALL_CLOCK_UNITS.get(key, "s" if key.endswith("_s") or "_s_" in key
                                        else "-")
            lines.append(f"| {key} | {unit} | " + " | ".join(
                _cell(wall_clock.get(n, {}).get(key)) for n in names) + " |")
    return "\n".join(lines) + "\n"
