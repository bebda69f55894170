"""The paper's runs by name: scenario name -> parameters, builder and metrics.

A :class:`RunConfig` holds every resolved parameter of one run; it is what ``params.yaml``
stores and what ``--config`` reloads. :func:`resolve_run` applies, in order, the named
scenario's defaults, a YAML file, and ``KEY=VALUE`` overrides; :func:`run` builds,
simulates and measures.
"""

from __future__ import annotations

import collections
import math
import re
from dataclasses import dataclass, field, replace

# the table of named runs lives in the pydrake-free catalog (the CLI's parser reads it)
from sgo_drake.catalog import (DEFAULT_PLANT, EXPERIMENT_NON_IDEALITIES,  # noqa: F401
                               SCENARIOS, ScenarioSpec)
from sgo_drake.params import (DisturbanceParams, ParameterTypeError, Scenario, SgoParams,
                              YamlInputError, check_choice, dump_yaml, load_yaml, parse_yaml,
                              read_yaml_text)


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


def full_key(key: str) -> str:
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


_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


def _parse_override(assignment: str) -> tuple:
    """(full dotted key, YAML text of the nested assignment) of one ``KEY=VALUE``.

    Raises ValueError naming ``--set`` for a missing ``=``, a KEY that is not a dotted name,
    a value with a control character (a newline would add keys of its own), or
    ``scenario_name`` (the SCENARIO argument, never a parameter).
    """
    if not isinstance(assignment, str):
        raise ParameterTypeError(f"--set {assignment!r} is invalid: expected a KEY=VALUE "
                                 f"str, got {type(assignment).__name__}")
    shown = _short(assignment)
    key, sep, value = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(f"--set {shown} is invalid: expected KEY=VALUE, "
                         "e.g. rig.m_l=50 or scenario.t_final=0.5")
    if not _KEY.fullmatch(key):
        raise ValueError(f"--set {shown} is invalid: KEY must be a dotted name of a "
                         "parameter, e.g. rig.m_l, descent.k or scenario.t_final")
    if any(ord(c) < 32 or ord(c) == 127 for c in value):
        raise ValueError(f"--set {shown} is invalid: VALUE must be one line of YAML (it "
                         "holds a newline or another control character)")
    full = full_key(key)
    if full.split(".")[0] == "scenario_name":
        raise ValueError(f"--set {shown} is invalid: scenario_name cannot be set; it is the "
                         "SCENARIO argument")
    value = value.strip()
    if re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+", value):
        value = repr(float(value))  # YAML 1.1 reads 1e-4 (no dot) as a string
    return full, _nested_yaml(full, value or "''")


def _short(text, limit: int = 120) -> str:
    shown = repr(text)
    return shown if len(shown) <= limit else shown[:limit - 4] + "...'"


def override_sets(assignment: str, dotted_key: str) -> bool:
    """Whether the ``KEY=VALUE`` ``assignment`` sets the parameter at the full dotted
    key ``dotted_key`` (e.g. ``"scenario.disturbance.kind"``), in any spelling: directly,
    or inside a mapping value (``scenario.disturbance={kind: d1}``)."""
    _, text = _parse_override(assignment)
    source = f"--set {_short(assignment)}"
    try:
        node = parse_yaml(text, source)
    except YamlInputError as err:
        raise _override_yaml_error(source, err) from None
    for part in dotted_key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def apply_override(config: RunConfig, assignment: str) -> RunConfig:
    """``config`` with one ``KEY=VALUE`` applied (the value is read as YAML).

    Raises ValueError naming ``--set`` and the field for a bad key or value (see
    :func:`_parse_override`; the YAML value has the limits of :func:`load_yaml`).
    """
    _, text = _parse_override(assignment)
    source = f"--set {_short(assignment)}"
    try:
        return load_yaml(RunConfig, data=text, defaults=config, source=source)
    except YamlInputError as err:
        raise _override_yaml_error(source, err) from None


def _override_yaml_error(source: str, err: YamlInputError) -> YamlInputError:
    """``err`` about the nested YAML of a ``--set``, said of its value: the lines and
    columns of the nested text are not the user's."""
    reason = re.sub(r" at line \d+, column \d+", "", err.reason)
    if reason.split(" ", 1)[0] in ("is", "has", "cannot"):
        reason = "the value " + reason
    return YamlInputError(source, reason, f"{source} is invalid: {reason}")


def _scenario_for(phase: str, target) -> str | None:
    """The scenario of ``phase`` whose target is ``target`` and that has no overrides."""
    for name, spec in SCENARIOS.items():
        if spec.phase == phase and spec.target == target and not spec.overrides:
            return name
    return None


def _check_file_identity(name: str, raw, config_file, command: str) -> None:
    """Refuse a parameter file written for another scenario than ``name``."""
    if not isinstance(raw, dict):
        return  # load_yaml says what is wrong with it
    shown = str(config_file)
    if "scenario_name" in raw:
        other = raw["scenario_name"]
        if other == name:
            return
        if isinstance(other, str) and other in SCENARIOS:
            raise ValueError(
                f"--config {shown} was written for scenario {other!r}, not {name!r}: run "
                f"`sgo-drake {command} {other} --config {shown}`, or remove scenario_name "
                f"from the file to apply its parameters to {name}")
        raise ValueError(
            f"--config {shown} has scenario_name = {_short(other, 60)}, which is not a "
            f"scenario (allowed values are {', '.join(SCENARIOS)}): remove scenario_name "
            f"from the file to apply its parameters to {name}")
    scenario = raw.get("scenario")
    target = scenario.get("target") if isinstance(scenario, dict) else None
    spec = SCENARIOS[name]
    if target is not None and target != spec.target:
        other = _scenario_for(spec.phase, target)
        hint = (f"run `sgo-drake {command} {other} --config {shown}`, or "
                if other is not None else "")
        raise ValueError(
            f"--config {shown} sets scenario.target = {_short(target, 40)}, but {name!r} "
            f"is a {spec.target} scenario (and the file has no scenario_name that says it "
            f"was written for {name}): {hint}remove scenario.target from the file to run "
            f"{name} with its parameters")


#: The options of :func:`resolve_run` and the parameter each of them sets.
_OPTION_FIELDS = (("controller", "--controller", lambda c: c.controller),
                  ("plant", "--plant", lambda c: c.plant),
                  ("pam_law", "--pam-law", lambda c: c.pam_law),
                  ("disturbance", "--disturbance", lambda c: c.scenario.disturbance.kind),
                  ("t_final", "--t-final", lambda c: c.scenario.t_final))


def resolve_run(name: str, *, controller: str | None = None, plant: str | None = None,
                disturbance: str | None = None, t_final: float | None = None,
                config_file=None, overrides=(), pam_law: str | None = None,
                command: str = "simulate") -> RunConfig:
    """Defaults of scenario ``name``, then ``config_file``, then options and overrides.

    ``config_file`` must belong to ``name``: a file whose ``scenario_name`` is another
    scenario is refused (ValueError naming the file and the command to run instead,
    ``sgo-drake <command> ...``); a file without ``scenario_name`` is applied to ``name``,
    unless it sets a ``scenario.target`` other than ``name``'s. An override that sets a
    parameter given by an option to another value (``controller=ofmpc`` with
    ``controller="pdtrc"``) is refused; ``scenario_name`` cannot be overridden.
    """
    check_choice("scenario", name, SCENARIOS)
    if isinstance(overrides, str):
        raise ParameterTypeError(f"overrides = {_short(overrides)} is invalid: expected a "
                                 "list of KEY=VALUE str, got a str")
    config = default_run(name)
    if config_file is not None:
        source = f"--config {config_file}"
        text = read_yaml_text_as(config_file, source)
        _check_file_identity(name, parse_yaml(text, source), config_file, command)
        config = load_yaml(RunConfig, data=text, defaults=config, source=source)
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
    options = {"controller": controller, "plant": plant, "pam_law": pam_law,
               "disturbance": disturbance, "t_final": t_final}
    for assignment in overrides:
        config = apply_override(config, assignment)
        for key, flag, get in _OPTION_FIELDS:
            if options[key] is not None and get(config) != options[key]:
                raise ValueError(
                    f"--set {_short(assignment)} conflicts with {flag} {options[key]}: it "
                    f"sets {key} to {get(config)!r}; give one of them")
    return config


def read_yaml_text_as(filename, source: str) -> str:
    """:func:`~sgo_drake.params.read_yaml_text` with its errors naming ``source``."""
    try:
        return read_yaml_text(filename)
    except YamlInputError as err:
        raise YamlInputError(source, err.reason) from None


def check_budget(config: RunConfig, allow_long: bool = False, budget=None) -> None:
    """Refuse (ValueError) ``config``'s ``t_final`` if its expected wall time exceeds the
    run budget (:class:`~sgo_drake.analysis.watchdog.RunBudget`), unless ``allow_long``;
    cheap, for before anything is built."""
    from sgo_drake.analysis.watchdog import RunBudget

    (RunBudget() if budget is None else budget).check_t_final(config.scenario.t_final,
                                                              allow_long)


def landing_pam_law(config: RunConfig) -> str:
    """The PAM law the landing builders get: ``config.pam_law`` for ``pdtrc``; the
    baselines command the pressure themselves and take only the default."""
    return config.pam_law if config.controller == "pdtrc" else "pdt"


#: Built loops by (params.yaml text, log period): a run repeated in one process (a
#: benchmark, an optimiser revisiting a point) reuses the loop and its compiled copy.
_BUILT = collections.OrderedDict()
_BUILT_SIZE = 8


def build(config: RunConfig, log_period: float = 1e-3, meshcat=None, cache: bool = True,
          nominal: SgoParams | None = None):
    """The closed loop of ``config`` (``meshcat``: a live rig view, see the builders).

    ``nominal``: the controllers' model (the paper's barred values) when it differs from
    the rig's true ``config.params`` (a robustness study); None: the controllers know the
    rig exactly.

    With ``cache`` (and no ``meshcat``) the last few loops built are kept by their
    resolved parameters: building the same run again returns the same ClosedLoop, whose
    compiled copy (``simulate(backend="compiled")``) is then reused too.
    """
    if cache and meshcat is None:
        key = (dump_run_config(config), float(log_period), repr(nominal))
        loop = _BUILT.get(key)
        if loop is None:
            loop = build(config, log_period, cache=False, nominal=nominal)
            _BUILT[key] = loop
            while len(_BUILT) > _BUILT_SIZE:
                _BUILT.popitem(last=False)
        else:
            _BUILT.move_to_end(key)
        return loop
    spec = SCENARIOS[config.scenario_name]
    if spec.phase == "descent":
        from sgo_drake.diagrams.descent import build_descent

        return build_descent(config.params, config.scenario, config.controller, config.plant,
                             nominal=nominal, log_period=log_period, meshcat=meshcat)
    if spec.phase == "landing":
        from sgo_drake.diagrams.landing import build_landing

        pam_law = landing_pam_law(config)
        return build_landing(config.params, config.scenario, config.controller, config.plant,
                             nominal=nominal, log_period=log_period, pam_law=pam_law,
                             meshcat=meshcat)
    from sgo_drake.diagrams.mission import build_mission

    pam_law = landing_pam_law(config)
    return build_mission(config.params, config.scenario, config.controller, config.plant,
                         nominal=nominal, log_period=log_period, pam_law=pam_law,
                         meshcat=meshcat)


def run(config: RunConfig, log_period: float = 1e-3, *, allow_long: bool = False,
        budget=None, progress=None, meshcat=None, backend: str = "compiled",
        nominal: SgoParams | None = None):
    """Build, simulate and measure ``config``. Returns (result, metrics).

    ``t_final`` is checked against the run budget before anything is built
    (:func:`check_budget`; ``allow_long`` lifts it); ``budget`` (a ``RunBudget``) and
    ``allow_long`` go to :func:`~sgo_drake.analysis.simulate.simulate`, and so does
    ``progress`` (None: a progress line only when stderr is a terminal). ``meshcat``: a
    pydrake ``Meshcat`` that shows the rig live while it runs. ``backend``: ``simulate``'s
    (compiled, the default, or python). ``nominal``: the controllers' model, see
    :func:`build`.

    ``metrics`` are results of the model only; the machine-dependent numbers (wall time,
    real-time factor, QP solves slower than the period) are
    ``analysis.metrics.wall_clock_metrics(result)``.
    """
    from sgo_drake.analysis.landing_metrics import landing_metrics
    from sgo_drake.analysis.metrics import descent_metrics, qp_metrics
    from sgo_drake.analysis.simulate import simulate

    check_budget(config, allow_long, budget)
    closed_loop = build(config, log_period, meshcat=meshcat, nominal=nominal)
    result = simulate(closed_loop, budget=budget, allow_long=allow_long, progress=progress,
                      backend=backend)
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

    Raises ValueError naming the option for a bad combination, before anything runs;
    ``t_operating`` must lie in the descent run (:func:`check_operating_time`).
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
    if t_operating is not None:
        check_operating_time(config, t_operating, analysed)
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


def snapshot_range(config: RunConfig) -> tuple:
    """(largest descent snapshot time [s], why): the run's ``t_final``, or the touchdown
    of the drop from ``h`` at ``a_r`` (``sqrt(2 h / a_r)``) if that comes first."""
    scenario = config.scenario
    t_final = scenario.t_final
    touchdown = math.sqrt(2.0 * scenario.h / scenario.a_r)
    if touchdown < t_final:
        return touchdown, (f"the descent ends at the touchdown of the drop from h = "
                           f"{scenario.h:g} m at a_r, t = {touchdown:.4g} s, before "
                           f"t_final = {t_final:g} s")
    return t_final, f"a snapshot of the run: t_final = {t_final:g} s"


def check_operating_time(config: RunConfig, t_operating, analysed: str = "descent") -> None:
    """Refuse (ValueError naming ``--at``) a descent snapshot time outside the run:
    not a finite number in [0, :func:`snapshot_range`], or given for the landing analysis
    (its operating point is the rest at the static sag, found by trim)."""
    if analysed != "descent":
        raise ValueError(f"--at (t_operating) = {t_operating!r} is invalid for the {analysed} "
                         "analysis: its operating point is the rest at the static sag (trim), "
                         "not a snapshot; leave --at out")
    limit, why = snapshot_range(config)
    ok = (not isinstance(t_operating, bool) and isinstance(t_operating, (int, float))
          and math.isfinite(t_operating) and 0.0 <= t_operating <= limit)
    if not ok:
        raise ValueError(f"--at (t_operating) = {_short(t_operating, 40)} s is invalid: "
                         f"allowed range is [0, {limit:.4g}] s ({why})")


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


def compare(config: RunConfig, controllers=("pdtrc", "ffpid", "ofmpc"), *,
            allow_long: bool = False, budget=None, progress=None,
            backend: str = "compiled"):
    """Run ``config`` once per controller. Returns ({name: result}, {name: metrics}).

    Each run has its own budget (``budget``, ``allow_long``: see :func:`run`) and runs on
    ``backend``.

    The machine-dependent numbers of each run are
    ``analysis.metrics.wall_clock_metrics(results[name])``.
    """
    results, metrics = {}, {}
    for name in controllers:
        results[name], metrics[name] = run(replace(config, controller=name),
                                           allow_long=allow_long, budget=budget,
                                           progress=progress, backend=backend)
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
