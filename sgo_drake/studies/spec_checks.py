"""What every entry of a study spec shares: :class:`SpecError`, the metric names a spec
may list, and the checks and text of spec values.

The spec itself is :mod:`sgo_drake.studies.spec`; its ``vary`` distributions are
:mod:`sgo_drake.studies.spec_vary`, its ``optimize`` block
:mod:`sgo_drake.studies.spec_optimize`.
"""

from __future__ import annotations

import json
import math
import numbers

import numpy as np

#: Metrics each phase's ``run`` produces (``qp_failures*``: OF-MPC runs only).
PHASE_METRICS = {
    "descent": ("observer_error_max_after_To", "force_error_max", "force_error_max_after_Tp",
                "velocity_error_max_after_Tp", "omega_error_max_after_Tp",
                "settling_time_force", "settling_time_force_tolerance",
                "torque_saturated_s", "omega_error_sign_changes_after_Tp",
                "tau_total_variation", "qp_failures"),
    "landing": ("touchdown_time", "touchdown_speed", "max_compression",
                "landing_force_error_max", "force_error_at_touchdown_instant",
                "landing_force_error_max_after_Td", "landing_velocity_max_after_Td",
                "pressure_saturated_s", "torque_saturated_s", "peak_support_force",
                "pam_length_min", "pam_length_max", "pam_left_valid_range",
                "stroke_exceeded", "settling_time_force", "settling_time_velocity",
                "meets_specs_after_Td", "qp_failures", "qp_failures_landing"),
}
PHASE_METRICS["mission"] = PHASE_METRICS["landing"]
QP_METRICS = ("qp_failures", "qp_failures_landing")
#: Metrics that are true/false (not an optimisation objective).
BOOLEAN_METRICS = ("meets_specs_after_Td", "stroke_exceeded", "pam_left_valid_range")


class SpecError(ValueError):
    """A study spec that cannot run; the message names the entry."""


def shown_value(value, limit: int = 60) -> str:
    """``repr(value)`` on one line for a message, cut to ``limit`` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_of(entry: str, value, allowed):
    """``value`` if it is one of ``allowed``, else SpecError naming the entry."""
    if value not in allowed:
        raise SpecError(f"{entry} = {shown_value(value)} is invalid: allowed values are "
                        f"{', '.join(allowed)}")
    return value


def is_real(v) -> bool:
    """Whether ``v`` is a finite real number (not a bool)."""
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) and \
        math.isfinite(float(v))


def is_int(v) -> bool:
    """Whether ``v`` is an integer (not a bool)."""
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def value_text(value) -> str:
    """``value`` as the VALUE of a ``--set KEY=VALUE`` (JSON is one line of YAML)."""
    if isinstance(value, (np.generic,)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
    return json.dumps(value)
