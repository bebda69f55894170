"""The paper's runs by name: scenario name -> parameters, builder and metrics.

A :class:`RunConfig` holds every resolved parameter of one run; it is what ``params.yaml``
stores and what ``--config`` reloads. :func:`resolve_run` applies, in order, the named
scenario's defaults, a YAML file, and ``KEY=VALUE`` overrides; :func:`run` builds,
simulates and measures.

:class:`RunConfig` and its resolution live in :mod:`sgo_drake.run_config`, ``compare``'s
metric tables and Markdown in :mod:`sgo_drake.comparison`; both are re-exported here.
"""

from __future__ import annotations

import collections
import math
from dataclasses import replace

# the table of named runs lives in the pydrake-free catalog (the CLI's parser reads it)
from sgo_drake.catalog import (DEFAULT_PLANT, EXPERIMENT_NON_IDEALITIES,  # noqa: F401
                               SCENARIOS, ScenarioSpec)
# compare's metric tables and Markdown (re-exported: ``from sgo_drake.scenarios import ...``)
from sgo_drake.comparison import (COMPARE_DISTURBANCE, COMPARISON_METRICS,  # noqa: F401
                                  DESCENT_COMPARISON_METRICS, EMPTY_METRIC_NOTES,
                                  LANDING_COMPARISON_METRICS, WALL_CLOCK_UNITS,
                                  compare_disturbance, comparison_markdown)
from sgo_drake.params import SgoParams, check_choice
# RunConfig and its resolution (re-exported: ``from sgo_drake.scenarios import ...``)
from sgo_drake.run_config import (RunConfig, apply_override, controllers_for,  # noqa: F401
                                  default_run, dump_run_config, full_key, override_sets,
                                  read_yaml_text_as, resolve_run, short_repr)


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
    from sgo_drake.diagrams.wiring import check_full_plant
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
        raise ValueError(f"--at (t_operating) = {short_repr(t_operating, 40)} s is invalid: "
                         f"allowed range is [0, {limit:.4g}] s ({why})")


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


__all__ = ["RunConfig", "SCENARIOS", "ScenarioSpec", "DEFAULT_PLANT", "EXPERIMENT_NON_IDEALITIES",
           "controllers_for", "default_run", "full_key", "override_sets", "apply_override",
           "resolve_run", "read_yaml_text_as", "dump_run_config", "check_budget",
           "landing_pam_law", "build", "run", "linearize", "snapshot_range",
           "check_operating_time", "compare", "compare_disturbance", "comparison_markdown",
           "COMPARISON_METRICS", "DESCENT_COMPARISON_METRICS", "LANDING_COMPARISON_METRICS",
           "EMPTY_METRIC_NOTES", "WALL_CLOCK_UNITS", "COMPARE_DISTURBANCE"]
