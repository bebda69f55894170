"""Figure-level numbers of a run, computed from a SimulationResult."""

from __future__ import annotations

import numpy as np

from sgo_drake.params import SgoParams

#: Force tolerance of ``settling_time_force`` unless given (N): the paper's "< 1 N" (Fig. 6).
FORCE_SETTLING_TOLERANCE = 1.0


def max_abs(values: np.ndarray) -> float:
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


#: Suffixes of the QP signals: the descent (or landing-run) MPC, and a mission's landing MPC.
QP_SIGNAL_SUFFIXES = ("", "_landing")


def qp_metrics(result) -> dict:
    """QP failures of an MPC run (``qp_failures``, and ``qp_failures_landing`` for a
    mission's landing MPC; cumulative signals); empty for other controllers. The
    wall-clock QP numbers are in :func:`wall_clock_metrics`."""
    return {f"qp_failures{sfx}": int(result[f"qp_failures{sfx}"][-1])
            for sfx in QP_SIGNAL_SUFFIXES if f"qp_failures{sfx}" in result}


#: Keys of :func:`wall_clock_metrics`: measured by the machine's clock, so they change from
#: machine to machine and run to run. They are not results of the model; files keep them
#: in a separate ``wall_clock`` block, tables in a separate section.
WALL_CLOCK_KEYS = ("wall_time_s", "realtime_factor", "compile_time_s") + tuple(
    f"{key}{sfx}" for sfx in QP_SIGNAL_SUFFIXES
    for key in ("qp_slow_solves", "qp_solve_time_median_s", "qp_solve_time_max_s"))


def wall_clock_metrics(result) -> dict:
    """Machine-dependent numbers of a run: ``wall_time_s``, ``realtime_factor``,
    ``compile_time_s`` (compiled backend, when this run compiled its loop) and, for an
    MPC run, ``qp_slow_solves`` (QP solves slower than the control period by wall clock)
    and ``qp_solve_time_median_s``, ``qp_solve_time_max_s`` (sampled at the log period;
    with the suffix ``_landing`` for a mission's landing MPC).
    """
    m = {"wall_time_s": float(result.info["wall_time_s"]),
         "realtime_factor": float(result.info["realtime_factor"])}
    if "compile_time_s" in result.info:  # the compiled backend's one-off cost
        m["compile_time_s"] = float(result.info["compile_time_s"])
    for sfx in QP_SIGNAL_SUFFIXES:
        if f"qp_slow_solves{sfx}" not in result:
            continue
        times = result[f"qp_solve_time{sfx}"]
        times = times[times > 0]
        m[f"qp_slow_solves{sfx}"] = int(result[f"qp_slow_solves{sfx}"][-1])
        m[f"qp_solve_time_median_s{sfx}"] = float(np.median(times)) if times.size else \
            float("nan")
        m[f"qp_solve_time_max_s{sfx}"] = float(np.max(times)) if times.size else float("nan")
    return m


def descent_metrics(result, params: SgoParams,
                    force_tolerance: float = FORCE_SETTLING_TOLERANCE) -> dict:
    """Metrics of a descent run (paper Figs. 3-7).

    Keys: ``observer_error_max_after_To`` (N m), ``force_error_max`` (N),
    ``force_error_max_after_Tp`` (N), ``velocity_error_max_after_Tp`` (m/s),
    ``omega_error_max_after_Tp`` (rad/s), ``settling_time_force`` (s, tolerance
    ``force_tolerance``), ``torque_saturated_s`` (s), ``omega_error_sign_changes_after_Tp``,
    ``tau_total_variation`` (N m), ``qp_failures`` (MPC runs). The machine-dependent
    numbers (wall time, QP solve times) are :func:`wall_clock_metrics`.
    """
    T_o, T_p = params.observer.T_o, params.descent.T_p
    t = result.t
    after_Tp = result.after(T_p)
    m = {}
    if "observer_error" in result:
        m["observer_error_max_after_To"] = max_abs(result["observer_error"][result.after(T_o)])
    m["force_error_max"] = max_abs(result["force_error"])
    m["force_error_max_after_Tp"] = max_abs(result["force_error"][after_Tp])
    m["velocity_error_max_after_Tp"] = max_abs(result["velocity_error"][after_Tp])
    m["omega_error_max_after_Tp"] = max_abs(result["omega_error"][after_Tp])
    m["settling_time_force"] = settling_time(t, result["force_error"], force_tolerance)
    m["settling_time_force_tolerance"] = force_tolerance
    m["torque_saturated_s"] = time_at_limits(result, "tau_command", params.limits.tau_min,
                                             params.limits.tau_max)
    m["omega_error_sign_changes_after_Tp"] = sign_changes(result["omega_error"][after_Tp])
    m["tau_total_variation"] = float(np.sum(np.abs(np.diff(result["tau"]))))
    m.update(qp_metrics(result))
    return m
