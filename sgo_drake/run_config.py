"""A run's parameters: :class:`RunConfig` and how it is resolved from a scenario's name.

A :class:`RunConfig` holds every resolved parameter of one run; it is what ``params.yaml``
stores and what ``--config`` reloads. :func:`resolve_run` applies, in order, the named
scenario's defaults, a YAML file, and ``KEY=VALUE`` overrides (:func:`apply_override`).
Building, simulating and measuring a run is :mod:`sgo_drake.scenarios`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

from sgo_drake.catalog import DEFAULT_PLANT, SCENARIOS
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
        from sgo_drake.diagrams.landing_controllers import PAM_LAWS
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
    from sgo_drake.diagrams.controllers import DESCENT_CONTROLLERS, LANDING_CONTROLLERS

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
    shown = short_repr(assignment)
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


def short_repr(text, limit: int = 120) -> str:
    """``repr(text)`` for a message, cut to ``limit`` characters."""
    shown = repr(text)
    return shown if len(shown) <= limit else shown[:limit - 4] + "...'"


def override_sets(assignment: str, dotted_key: str) -> bool:
    """Whether the ``KEY=VALUE`` ``assignment`` sets the parameter at the full dotted
    key ``dotted_key`` (e.g. ``"scenario.disturbance.kind"``), in any spelling: directly,
    or inside a mapping value (``scenario.disturbance={kind: d1}``)."""
    _, text = _parse_override(assignment)
    source = f"--set {short_repr(assignment)}"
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
    source = f"--set {short_repr(assignment)}"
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
            f"--config {shown} has scenario_name = {short_repr(other, 60)}, which is not a "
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
            f"--config {shown} sets scenario.target = {short_repr(target, 40)}, but {name!r} "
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
        raise ParameterTypeError(f"overrides = {short_repr(overrides)} is invalid: expected a "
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
                    f"--set {short_repr(assignment)} conflicts with {flag} {options[key]}: it "
                    f"sets {key} to {get(config)!r}; give one of them")
    return config


def read_yaml_text_as(filename, source: str) -> str:
    """:func:`~sgo_drake.params.read_yaml_text` with its errors naming ``source``."""
    try:
        return read_yaml_text(filename)
    except YamlInputError as err:
        raise YamlInputError(source, err.reason) from None


def dump_run_config(config: RunConfig) -> str:
    return dump_yaml(config)
