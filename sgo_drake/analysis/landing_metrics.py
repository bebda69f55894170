"""Figure-level numbers of a landing or mission run (paper Figs. 8-9, docs/model.md section 4.4)."""

from __future__ import annotations

import math

import numpy as np

from sgo_drake.analysis.metrics import max_abs
from sgo_drake.params import SgoParams, operating_point

#: Relative tolerance within which a command counts as sitting at its limit.
LIMIT_TOLERANCE = 1e-9


def find_touchdown(result) -> float:
    """Touchdown time [s] of a logged run: ``x2`` crossing 0 downward.

    A run that starts on or below the support (a landing run, ``x2[0] <= 0``) touched down
    at ``t[0]``. Otherwise the crossing between the last sample above 0 and the next is
    located on the free-fall parabola through the last two samples above it (exact for the
    descent's constant acceleration; the logged ``phase``, where there is one, switches at
    the first sample after it). nan if ``x2`` never crosses.
    """
    t, x2, v = result.t, result["x2"], result["x2_dot"]
    if x2[0] <= 0:
        return float(t[0])
    below = np.nonzero(x2 <= 0)[0]
    if below.size == 0:
        return float("nan")
    k = below[0] - 1  # last sample above the support
    dt_log = t[k + 1] - t[k]
    acc = (v[k] - v[k - 1]) / (t[k] - t[k - 1]) if k >= 1 else 0.0
    # x2[k] + v[k] s + acc s^2 / 2 = 0, the root in (0, dt_log]
    roots = np.roots([0.5 * acc, v[k], x2[k]]) if acc != 0 else np.array([-x2[k] / v[k]])
    roots = np.real(roots[np.isreal(roots)])
    roots = roots[(roots > 0) & (roots <= dt_log * (1 + 1e-9))]
    if roots.size == 0:  # fall back to the straight line between the samples
        s = x2[k] / (x2[k] - x2[k + 1]) * dt_log
    else:
        s = float(np.min(roots))
    return float(t[k] + s)


def _speed_at(result, t0: float) -> float:
    """|x2_dot| at t0, extrapolated from the last two samples at or before t0."""
    t, v = result.t, result["x2_dot"]
    k = int(np.searchsorted(t, t0 + 1e-12) - 1)
    if k <= 0:
        return float(abs(v[0]))
    acc = (v[k] - v[k - 1]) / (t[k] - t[k - 1])
    return float(abs(v[k] + acc * (t0 - t[k])))


#: Two logged times closer than this [s] are the same instant (the touchdown sample).
INSTANT_TOLERANCE = 1e-12


def touchdown_masks(t: np.ndarray, touchdown_time: float):
    """(before, at, after): boolean masks of the samples before, at and after touchdown.

    ``at`` is the sample logged at the touchdown instant itself (within
    :data:`INSTANT_TOLERANCE`; the first sample of a landing run, none in a mission run,
    where touchdown falls between log samples); ``after`` the samples strictly later, the
    ones every "after touchdown" metric counts. The plots use the same masks.
    """
    t = np.asarray(t)
    after = t > touchdown_time + INSTANT_TOLERANCE
    before = t < touchdown_time - INSTANT_TOLERANCE
    return before, ~(before | after), after


def _time_where(t: np.ndarray, mask: np.ndarray) -> float:
    dt = np.diff(t, append=t[-1])
    return float(np.sum(dt[mask]))


def landing_metrics(result, params: SgoParams, touchdown_time: float | None = None) -> dict:
    """Metrics of a landing run (from touchdown) or a mission run (through touchdown).

    "After touchdown" means the samples at ``t > touchdown_time`` (strictly: at the
    touchdown instant itself the support has not begun to push). ``touchdown_time``
    defaults to :func:`find_touchdown`. The sample logged at the touchdown instant (the
    first sample of a landing run) is reported on its own, as
    ``force_error_at_touchdown_instant``: with no valve lag, the PdT PAM law (eq. 29,
    direct feedthrough) sees the load at ``x2 = 0`` moving at the touchdown speed, where
    neither the support nor the law's nominal ``Fbar_g`` pushes yet, and commands
    ``u_max`` for that one instant (473 N on the Moon); the next instant the support
    damper carries the load and the law drops to about 3.5 bar.

    Keys: ``touchdown_time`` (s), ``touchdown_speed`` (m/s, ``|x2_dot|`` there),
    ``max_compression`` (m, max ``-x2``), ``landing_force_error_max`` (N, max
    ``|F_p - F_s|`` after touchdown), ``force_error_at_touchdown_instant`` (N,
    ``|F_p - F_s|`` of the sample at the touchdown instant; nan when no sample falls on it,
    as in a mission run), ``landing_force_error_max_after_Td`` (N, after
    touchdown + ``T_d``), ``landing_velocity_max_after_Td`` (m/s, max of ``|x1_dot|``,
    ``|x2_dot|`` after touchdown + ``T_d``), ``pressure_saturated_s`` (s, ``u_command`` at
    ``u_min`` or ``u_max``), ``torque_saturated_s`` (s, ``tau_command`` at or beyond
    ``tau_min`` or ``tau_max``; a QP law commands the limit itself),
    ``peak_support_force`` (N, the largest logged ``F_g``: the damper's jump to
    ``c_l v_td`` at the contact instant falls between samples), ``pam_length_min``,
    ``pam_length_max`` (m, ``x_p``), ``pam_left_valid_range`` (bool: ``x_p`` outside
    ``[valid_length_min, valid_length_max]``), ``stroke_exceeded`` (bool: ``-x2 >
    specs.stroke``), ``settling_time_force`` (s after touchdown: ``|F_p - F_s|`` stays
    below ``specs.eps_F``), ``settling_time_velocity`` (s after touchdown: both speeds stay
    below ``specs.eps_v``), ``meets_specs_after_Td`` (bool: both bounds hold after
    ``T_d``). All but the touchdown keys are over the samples after touchdown. nan where a
    window is empty (``t_final`` shorter than ``T_d``).
    """
    t = result.t
    t_td = find_touchdown(result) if touchdown_time is None else float(touchdown_time)
    if not math.isfinite(t_td):
        raise ValueError("landing_metrics: the run never touches down (x2 stays above 0); "
                         "extend t_final or pass touchdown_time")
    F_s = operating_point(params, _a_r(result, params)).F_s
    lim, pam, specs = params.limits, params.pam, params.specs
    T_d = params.landing.T_d
    _, at, post = touchdown_masks(t, t_td)
    late = t >= t_td + T_d - INSTANT_TOLERANCE
    force_error = result["F_p"] - F_s
    speed = np.maximum(np.abs(result["x1_dot"]), np.abs(result["x2_dot"]))
    if "x_p" in result:
        x_p = result["x_p"]
    else:
        x_p = pam.x_p0 + result["x1"] - result["x2"]
    m = {"touchdown_time": t_td, "touchdown_speed": _speed_at(result, t_td)}
    compression = -result["x2"][post]
    m["max_compression"] = float(max(np.max(compression), 0.0)) if compression.size else \
        float("nan")
    m["landing_force_error_max"] = max_abs(force_error[post])
    m["force_error_at_touchdown_instant"] = max_abs(force_error[at])
    m["landing_force_error_max_after_Td"] = max_abs(force_error[late])
    m["landing_velocity_max_after_Td"] = float(np.max(speed[late])) if np.any(late) else \
        float("nan")
    if "u_command" in result:
        u = result["u_command"]
        tol = LIMIT_TOLERANCE * max(1.0, lim.u_max)
        m["pressure_saturated_s"] = _time_where(
            t, post & ((u <= lim.u_min + tol) | (u >= lim.u_max - tol)))
    else:
        m["pressure_saturated_s"] = float("nan")
    tau = result["tau_command"]
    tol = LIMIT_TOLERANCE * max(1.0, abs(lim.tau_min), abs(lim.tau_max))
    m["torque_saturated_s"] = _time_where(
        t, post & ((tau <= lim.tau_min + tol) | (tau >= lim.tau_max - tol)))
    m["peak_support_force"] = float(np.max(result["F_g"][post])) if np.any(post) else \
        float("nan")
    m["pam_length_min"] = float(np.min(x_p[post])) if np.any(post) else float("nan")
    m["pam_length_max"] = float(np.max(x_p[post])) if np.any(post) else float("nan")
    m["pam_left_valid_range"] = bool(np.any(post) and (
        m["pam_length_min"] < pam.valid_length_min or m["pam_length_max"] > pam.valid_length_max))
    m["stroke_exceeded"] = bool(np.any(post) and m["max_compression"] > specs.stroke)
    m["settling_time_force"] = _settling_after(t[post], force_error[post], specs.eps_F, t_td)
    m["settling_time_velocity"] = _settling_after(t[post], speed[post], specs.eps_v, t_td)
    m["meets_specs_after_Td"] = bool(
        np.any(late) and m["landing_force_error_max_after_Td"] <= specs.eps_F
        and m["landing_velocity_max_after_Td"] <= specs.eps_v)
    return m


def _settling_after(t: np.ndarray, error: np.ndarray, tolerance: float, t0: float) -> float:
    """Time after t0 from which |error| stays below tolerance (nan if it never does)."""
    if t.size == 0:
        return float("nan")
    outside = np.nonzero(np.abs(error) >= tolerance)[0]
    if outside.size == 0:
        return float(t[0] - t0)
    last = outside[-1]
    return float(t[last + 1] - t0) if last + 1 < t.size else float("nan")


def _a_r(result, params: SgoParams) -> float:
    """The run's gravity target a_r [m/s^2] from the result's info (as ``Scenario.a_r``)."""
    from sgo_drake.params import G_EARTH, GRAVITY_TARGETS

    target = result.info.get("target")
    if target not in GRAVITY_TARGETS:
        raise ValueError(f"landing_metrics: the result's info has no known target "
                         f"({target!r}); expected one of {', '.join(GRAVITY_TARGETS)}")
    return GRAVITY_TARGETS[target] * G_EARTH
