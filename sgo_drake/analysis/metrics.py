"""Figure-level numbers of a run, computed from a SimulationResult."""

from __future__ import annotations

import numpy as np

from sgo_drake.params import SgoParams

#: Force tolerance of ``settling_time_force`` unless given (N): the paper's "< 1 N" (Fig. 6).
FORCE_SETTLING_TOLERANCE = 1.0


def _max_abs(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if values.size else float("nan")


def settling_time(t: np.ndarray, error: np.ndarray, tolerance: float) -> float:
    """First time after which |error| stays below ``tolerance`` (nan if it never does)."""
    outside = np.nonzero(np.abs(error) >= tolerance)[0]
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < t.size else float("nan")


def sign_changes(values: np.ndarray) -> int:
    """Number of sign changes (zeros skipped) of a sampled signal."""
    s = np.sign(values)
    s = s[s != 0]
    return int(np.count_nonzero(s[1:] != s[:-1]))


def time_at_limits(result, name: str, lo: float, hi: float) -> float:
    """Time (s) during which the command ``name`` lies outside [lo, hi]."""
    t = result.t
    dt = np.diff(t, append=t[-1])
    command = result[name]
    return float(np.sum(dt[(command < lo) | (command > hi)]))


def qp_metrics(result) -> dict:
    """QP failures, slow solves and solve times of an MPC run (empty for other controllers).

    The counters are cumulative signals; solve times are sampled at the log period.
    """
    if "qp_failures" not in result:
        return {}
    times = result["qp_solve_time"]
    times = times[times > 0]
    return {"qp_failures": int(result["qp_failures"][-1]),
            "qp_slow_solves": int(result["qp_slow_solves"][-1]),
            "qp_solve_time_median_s": float(np.median(times)) if times.size else float("nan"),
            "qp_solve_time_max_s": float(np.max(times)) if times.size else float("nan")}


def descent_metrics(result, params: SgoParams,
                    force_tolerance: float = FORCE_SETTLING_TOLERANCE) -> dict:
    """Metrics of a descent run (paper Figs. 3-7).

    Keys: ``observer_error_max_after_To`` (N m), ``force_error_max`` (N),
    ``force_error_max_after_Tp`` (N), ``velocity_error_max_after_Tp`` (m/s),
    ``omega_error_max_after_Tp`` (rad/s), ``settling_time_force`` (s, tolerance
    ``force_tolerance``), ``torque_saturated_s`` (s), ``omega_error_sign_changes_after_Tp``,
    ``tau_total_variation`` (N m), ``wall_time_s``, ``realtime_factor``.
    """
    T_o, T_p = params.observer.T_o, params.descent.T_p
    t = result.t
    after_Tp = result.after(T_p)
    m = {}
    if "observer_error" in result:
        m["observer_error_max_after_To"] = _max_abs(result["observer_error"][result.after(T_o)])
    m["force_error_max"] = _max_abs(result["force_error"])
    m["force_error_max_after_Tp"] = _max_abs(result["force_error"][after_Tp])
    m["velocity_error_max_after_Tp"] = _max_abs(result["velocity_error"][after_Tp])
    m["omega_error_max_after_Tp"] = _max_abs(result["omega_error"][after_Tp])
    m["settling_time_force"] = settling_time(t, result["force_error"], force_tolerance)
    m["settling_time_force_tolerance"] = force_tolerance
    m["torque_saturated_s"] = time_at_limits(result, "tau_command", params.limits.tau_min,
                                             params.limits.tau_max)
    m["omega_error_sign_changes_after_Tp"] = sign_changes(result["omega_error"][after_Tp])
    m["tau_total_variation"] = float(np.sum(np.abs(np.diff(result["tau"]))))
    m.update(qp_metrics(result))
    m["wall_time_s"] = float(result.info["wall_time_s"])
    m["realtime_factor"] = float(result.info["realtime_factor"])
    return m
