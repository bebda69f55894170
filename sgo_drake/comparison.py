"""``compare``'s tables: the metrics compared per scenario phase and their Markdown.

:func:`~sgo_drake.scenarios.compare` runs one configuration per controller;
:func:`comparison_markdown` tables their metrics (:data:`COMPARISON_METRICS` of the
scenario's phase), with the machine-dependent wall-clock numbers in a separate section.
"""

from __future__ import annotations

import math

from sgo_drake.catalog import SCENARIOS
from sgo_drake.params import check_choice
from sgo_drake.run_config import RunConfig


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
