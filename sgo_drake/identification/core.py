"""Identify the PAM force map and the drum from a measured log (issue 17).

Two linear-in-parameters least-squares fits, each on the equation of the package's own
LeafSystem:

PAM (paper eq. 10, :class:`~sgo_drake.systems.pneumatic_muscle.PneumaticMuscle`)::

    F_p = f_y(x_p, x_p_dot, u)      (samples with F_p > 0 only: the system clamps at 0)
    f_y = (f1 + f2 u) + (b11 + b12 u) x_p_dot + (b21 + b22 u) x_p_dot^2
          + (k11 + k12 u) x_p + (k21 + k22 u) x_p^2

f_y is linear in its coefficients. The regressor column of a coefficient is
``PamParams.force_unclamped`` -- the very function ``pam_force`` and the system's ``force``
port use -- evaluated on the log with that coefficient 1 and every other 0; linearity is
checked (superposition on the log), and the fitted map is checked against the
``PneumaticMuscle`` system's force port (:func:`check_pam_against_system`).

Drum (paper eq. 8, :class:`~sgo_drake.systems.motor_drum.MotorDrum`, ``full``)::

    J_L omega_dot = tau - r F_p - c_r omega - tau_w

integrated over short non-overlapping windows [t_a, t_b] (no differentiation of the noisy
omega; the windows share no sample, so their residuals are independent)::

    J_L (omega(t_b) - omega(t_a)) + c_r int omega dt = int (tau - r F_p - tau_w) dt

with unknowns J_L (the drum-side inertia) and c_r; r, tau_w are taken from the start
parameters. The equation is checked against the ``MotorDrum`` system's ``omega_dot``
port (:func:`check_drum_against_system`). J_L is derived in :class:`RigParams`, so the
identified value is written as the motor rotor inertia J_m that gives it (the other
inertia terms kept).

Statistics: residual variance s^2 = |e|^2 / (N - p), covariance s^2 (A^T A)^-1,
standard errors, 95 % intervals (Student t), correlations, residual RMS. A parameter is
*not determined* when its column is (nearly) a combination of the others (collinearity
below :data:`COLLINEARITY_MIN`) or its standard error exceeds
:data:`RELATIVE_SE_MAX` of its scale; :func:`identify_pam` / :func:`identify_drum` then
raise :class:`IdentificationError` naming it and what to excite, or with
``allow_undetermined=True`` keep it at its start value and report it "not determined".
"""

from __future__ import annotations

import csv
import dataclasses
from dataclasses import dataclass, field

import numpy as np

from sgo_drake.identification.names import DRUM_PARAMETERS, MODELS, PAM_PARAMETERS, UNITS

#: What to excite so a parameter is determined (error messages).
EXCITE_HINT = {"f1": "load the PAM at several pressures and lengths",
               "f2": "vary the pressure u more",
               "k11": "vary the PAM length more", "k12": "vary the pressure u and the PAM "
               "length more", "k21": "vary the PAM length more",
               "k22": "vary the pressure u and the PAM length more",
               "b11": "move the PAM (vary its length rate) more, at several pressures",
               "b12": "move the PAM at several pressures more",
               "J_L": "vary the drum speed more (a torque chirp)",
               "c_r": "run the drum at several speeds"}

COLLINEARITY_MIN = 1e-7
RELATIVE_SE_MAX = 0.01
#: Least samples per free parameter.
SAMPLES_PER_PARAMETER = 20
#: PAM samples with a measured force below this [N] are left out (the clamp at 0).
PAM_FORCE_MIN = 5.0
#: Drum integration window [s].
DRUM_WINDOW = 0.05


class IdentificationError(ValueError):
    """The log cannot be used, or does not determine a parameter; says why."""


# --------------------------------------------------------------------------------------
# Logs


def read_log(path) -> dict:
    """Columns of a CSV log by name (header ``name [unit]`` or ``name``), as float arrays."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        raise IdentificationError(f"cannot read log {path}: {err.strerror or err}") from None
    if not rows:
        raise IdentificationError(f"log {path} is empty")
    names = [h.split("[")[0].strip() for h in rows[0]]
    if len(set(names)) != len(names):
        raise IdentificationError(f"log {path}: repeated column names in {rows[0]}")
    body = [r for r in rows[1:] if r]
    data = {n: [] for n in names}
    for i, r in enumerate(body, start=2):
        if len(r) != len(names):
            raise IdentificationError(f"log {path} line {i}: {len(r)} fields, header has "
                                      f"{len(names)}")
        for n, v in zip(names, r):
            try:
                data[n].append(float(v))
            except ValueError:
                raise IdentificationError(f"log {path} line {i}, column {n}: {v!r} is not a "
                                          "number") from None
    return {n: np.asarray(v, dtype=float) for n, v in data.items()}


def _as_log(log) -> dict:
    if isinstance(log, dict):
        return {k: np.asarray(v, dtype=float) for k, v in log.items()}
    if hasattr(log, "signals"):  # ExcitationLog, SimulationResult
        return {k: np.asarray(v, dtype=float) for k, v in log.signals.items()}
    return read_log(log)


def _need(log: dict, model: str, *alternatives) -> None:
    for alt in alternatives:
        if all(c in log for c in alt):
            return
    want = " or ".join("(" + ", ".join(a) + ")" for a in alternatives)
    missing = [c for c in alternatives[0] if c not in log]
    raise IdentificationError(f"the {model} fit needs column(s) {want}; the log lacks "
                              f"{', '.join(missing)} (columns: {', '.join(log) or 'none'})")


def _check_common(log: dict, columns, model: str, min_samples: int) -> np.ndarray:
    """Checks time and NaNs of ``columns``; returns the time vector."""
    _need(log, model, ("t",))
    t = log["t"]
    for c in ("t",) + tuple(columns):
        bad = ~np.isfinite(log[c])
        if bad.any():
            i = int(np.argmax(bad))
            raise IdentificationError(f"column {c} has {int(bad.sum())} NaN or infinite "
                                      f"value(s), the first at row {i + 1} (t = "
                                      f"{log['t'][i]!r}): drop those rows")
    if t.size < min_samples:
        raise IdentificationError(f"the log is too short for the {model} fit: {t.size} "
                                  f"samples, need at least {min_samples}")
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0))
        raise IdentificationError(f"column t is not strictly increasing: t[{i + 1}] = "
                                  f"{t[i + 1]!r} after t[{i}] = {t[i]!r}")
    return t


# --------------------------------------------------------------------------------------
# Least squares with statistics


@dataclass
class FitResult:
    """One model's fit."""

    model: str
    names: list
    estimates: dict
    std_errors: dict
    ci95: dict
    correlation: np.ndarray
    residual_rms: float
    n_samples: int
    start: dict
    fixed: dict = field(default_factory=dict)
    undetermined: dict = field(default_factory=dict)  # name -> reason
    t: np.ndarray = None
    measured: np.ndarray = None
    predicted: np.ndarray = None
    signal: str = ""
    signal_unit: str = ""

    def to_json(self) -> dict:
        return {"model": self.model, "n_samples": self.n_samples,
                "residual_rms": self.residual_rms, "residual_of": self.signal,
                "parameters": {n: {"estimate": self.estimates[n], "std_error": self.std_errors[n],
                                   "ci95": list(self.ci95[n]), "start": self.start.get(n),
                                   "unit": UNITS.get(n, "")} for n in self.names},
                "correlation": {"names": list(self.names),
                                "matrix": np.asarray(self.correlation).tolist()},
                "fixed": dict(self.fixed),
                "not_determined": {n: {"reason": r, "kept": self.start.get(n)}
                                   for n, r in self.undetermined.items()}}


def _collinearity(A: np.ndarray) -> np.ndarray:
    """For each column, |part not explained by the other columns| / |column| (scaled A)."""
    norms = np.linalg.norm(A, axis=0)
    norms[norms == 0] = 1.0
    As = A / norms
    out = np.empty(A.shape[1])
    for j in range(A.shape[1]):
        others = np.delete(As, j, axis=1)
        if others.shape[1] == 0:
            out[j] = 1.0 if np.any(As[:, j]) else 0.0
            continue
        coef, *_ = np.linalg.lstsq(others, As[:, j], rcond=None)
        out[j] = np.linalg.norm(As[:, j] - others @ coef)
    return out


def _least_squares(A, y, names, scale, allow_undetermined):
    """Fit y = A theta over ``names``; drop undetermined columns (or raise)."""
    from scipy import stats

    free = list(names)
    undetermined = {}
    while True:
        if not free:
            break
        cols = [names.index(n) for n in free]
        Af = A[:, cols]
        col = _collinearity(Af)
        worst = int(np.argmin(col))
        if col[worst] < COLLINEARITY_MIN:
            bad = free[worst]
            reason = (f"the log does not excite {bad}: {EXCITE_HINT.get(bad, 'excite it')} "
                      f"(its regressor is a combination of the others, collinearity "
                      f"{col[worst]:.1e})")
        else:
            norms = np.linalg.norm(Af, axis=0)
            As = Af / norms
            theta_s, *_ = np.linalg.lstsq(As, y, rcond=None)
            theta = theta_s / norms
            e = y - Af @ theta
            dof = max(len(y) - len(free), 1)
            s2 = float(e @ e) / dof
            cov = s2 * np.linalg.inv(As.T @ As) / np.outer(norms, norms)
            se = np.sqrt(np.diag(cov))
            rel = se / np.array([scale[n] for n in free])
            worst = int(np.argmax(rel))
            if rel[worst] <= RELATIVE_SE_MAX:
                tq = float(stats.t.ppf(0.975, dof))
                corr = cov / np.outer(se, se)
                return free, theta, se, tq, corr, e, undetermined
            bad = free[worst]
            reason = (f"the log does not excite {bad}: {EXCITE_HINT.get(bad, 'excite it')} "
                      f"(standard error {se[worst]:.3g} is {100 * rel[worst]:.0f} % of its "
                      "scale)")
        if not allow_undetermined:
            raise IdentificationError(reason + f", or fix it with --fix {bad}=VALUE")
        undetermined[bad] = reason
        free.remove(bad)
    raise IdentificationError("the log determines none of " + ", ".join(names) + ": " +
                              "; ".join(undetermined.values()))


def _fit(model, A, y, names, start, fixed, allow_undetermined, n_samples):
    """Fit with fixed and undetermined parameters held at their values."""
    y = y.copy()
    for n, v in fixed.items():
        y -= A[:, names.index(n)] * v
    free = [n for n in names if n not in fixed]
    if not free:
        raise IdentificationError(f"every {model} parameter is fixed: nothing to identify")
    Afree = A[:, [names.index(n) for n in free]]
    scale = {n: max(abs(start[n]), 1e-12) for n in free}
    est_names, theta, se, tq, corr, e, undetermined = _least_squares(
        Afree, y, free, scale, allow_undetermined)
    # an undetermined parameter is held at its start value: subtract its part, refit
    if undetermined:
        y2 = y.copy()
        for n in undetermined:
            y2 -= A[:, names.index(n)] * start[n]
        A2 = A[:, [names.index(n) for n in est_names]]
        est_names, theta, se, tq, corr, e, _ = _least_squares(
            A2, y2, est_names, {n: scale[n] for n in est_names}, False)
    estimates = {n: float(v) for n, v in zip(est_names, theta)}
    result = FitResult(
        model=model, names=est_names, estimates=estimates,
        std_errors={n: float(s) for n, s in zip(est_names, se)},
        ci95={n: (float(v - tq * s), float(v + tq * s)) for n, v, s in zip(est_names, theta, se)},
        correlation=corr, residual_rms=float(np.sqrt(np.mean(e**2))), n_samples=n_samples,
        start=dict(start), fixed=dict(fixed), undetermined=undetermined)
    return result


def _check_fix(fix, allowed, model):
    for n in fix:
        if n not in allowed:
            raise IdentificationError(f"--fix {n}: not a {model} parameter (allowed: "
                                      f"{', '.join(allowed)})")


# --------------------------------------------------------------------------------------
# PAM


def pam_columns(log: dict, x_p0: float) -> tuple:
    """(x_p, x_p_dot, u, F_p) from a log: x_p or x1, x2; x_p_dot or x1_dot, x2_dot."""
    _need(log, "PAM", ("x_p",), ("x1", "x2"))
    _need(log, "PAM", ("x_p_dot",), ("x1_dot", "x2_dot"))
    _need(log, "PAM", ("u",))
    _need(log, "PAM", ("F_p",))
    x_p = log["x_p"] if "x_p" in log else x_p0 + log["x1"] - log["x2"]
    x_p_dot = log["x_p_dot"] if "x_p_dot" in log else log["x1_dot"] - log["x2_dot"]
    return x_p, x_p_dot, log["u"], log["F_p"]


def pam_regressors(pam, x_p, x_p_dot, u) -> np.ndarray:
    """Columns d f_y / d theta_j for PAM_PARAMETERS, from ``PamParams.force_unclamped``.

    Each column is the map with that coefficient 1 and every coefficient (b21, b22 too) 0:
    the system's own law, evaluated on the log.
    """
    zero = dataclasses.replace(pam, **{n: 0.0 for n in PAM_PARAMETERS + ("b21", "b22")})
    cols = [np.asarray(dataclasses.replace(zero, **{n: 1.0}).force_unclamped(x_p, x_p_dot, u))
            - zero.force_unclamped(x_p, x_p_dot, u) for n in PAM_PARAMETERS]
    A = np.column_stack(cols)
    # linearity (superposition) check: f_y(theta) - f_y(theta with the 8 zeroed) = A theta
    offset = dataclasses.replace(pam, **{n: 0.0 for n in PAM_PARAMETERS}).force_unclamped(
        x_p, x_p_dot, u)
    theta = np.array([getattr(pam, n) for n in PAM_PARAMETERS])
    full = pam.force_unclamped(x_p, x_p_dot, u)
    err = np.max(np.abs(full - offset - A @ theta))
    if err > 1e-6 * max(1.0, np.max(np.abs(full))):
        raise IdentificationError(f"the PAM force map is not linear in {PAM_PARAMETERS} "
                                  f"(superposition error {err:.3g} N)")
    return A, offset


def identify_pam(log, start=None, fix=None, allow_undetermined=False) -> FitResult:
    """Least-squares fit of the PAM map coefficients from a log (see the module docstring)."""
    from sgo_drake.params import PamParams

    start = PamParams() if start is None else start
    fix = dict(fix or {})
    _check_fix(fix, PAM_PARAMETERS, "PAM")
    log = _as_log(log)
    x_p, x_p_dot, u, F = pam_columns(log, start.x_p0)
    need = max(50, SAMPLES_PER_PARAMETER * len(PAM_PARAMETERS))
    cols = [c for c in ("x_p", "x1", "x2", "x_p_dot", "x1_dot", "x2_dot", "u", "F_p") if c in log]
    t = _check_common(log, cols, "PAM", need)
    keep = F > PAM_FORCE_MIN
    if keep.sum() < need:
        raise IdentificationError(f"the log is too short for the PAM fit: {int(keep.sum())} "
                                  f"samples with F_p > {PAM_FORCE_MIN:g} N, need {need}")
    x_p, x_p_dot, u, F, t = x_p[keep], x_p_dot[keep], u[keep], F[keep], t[keep]
    A, offset = pam_regressors(start, x_p, x_p_dot, u)
    start_vals = {n: getattr(start, n) for n in PAM_PARAMETERS}
    fit = _fit("pam", A, F - offset, list(PAM_PARAMETERS), start_vals, fix,
               allow_undetermined, int(keep.sum()))
    fit.t, fit.measured = t, F
    fit.predicted = pam_model_force(apply_pam(start, fit), x_p, x_p_dot, u)
    fit.signal, fit.signal_unit = "F_p", "N"
    fit.residual_rms = float(np.sqrt(np.mean((fit.measured - fit.predicted) ** 2)))
    return fit


def apply_pam(pam, fit: FitResult):
    """``pam`` with the estimated and fixed values of ``fit``."""
    values = dict(fit.fixed)
    values.update(fit.estimates)
    return dataclasses.replace(pam, **values)


def pam_model_force(pam, x_p, x_p_dot, u) -> np.ndarray:
    """F_p of the ``PneumaticMuscle`` system's law (``pam_force``), vectorised."""
    from sgo_drake.systems.pneumatic_muscle import pam_force

    # x1 - x2 = x_p - x_p0 gives the length x_p; the rate enters as x1_dot
    return np.array([pam_force(pam, xp - pam.x_p0, xd, 0.0, 0.0, uu)
                     for xp, xd, uu in zip(x_p, x_p_dot, u)], dtype=float)


def check_pam_against_system(pam, x_p, x_p_dot, u, n: int = 20) -> float:
    """Largest |force port of a PneumaticMuscle(pam) - pam_model_force| on n samples [N]."""
    from sgo_drake.systems.pneumatic_muscle import PneumaticMuscle

    sys_ = PneumaticMuscle(pam)
    ctx = sys_.CreateDefaultContext()
    idx = np.linspace(0, len(x_p) - 1, min(n, len(x_p))).astype(int)
    worst = 0.0
    model = pam_model_force(pam, x_p[idx], x_p_dot[idx], u[idx])
    for k, i in enumerate(idx):
        sys_.GetInputPort("x1").FixValue(ctx, [x_p[i] - pam.x_p0])
        sys_.GetInputPort("x2").FixValue(ctx, [0.0])
        sys_.GetInputPort("x1_dot").FixValue(ctx, [x_p_dot[i]])
        sys_.GetInputPort("x2_dot").FixValue(ctx, [0.0])
        sys_.GetInputPort("pressure_command").FixValue(ctx, [u[i]])
        worst = max(worst, abs(sys_.GetOutputPort("force").Eval(ctx)[0] - model[k]))
    return worst


# --------------------------------------------------------------------------------------
# Drum


def _windows(t: np.ndarray, width: float) -> list:
    """Non-overlapping index windows [a, b] about ``width`` s long, sharing no sample."""
    out, a = [], 0
    dt = float(np.median(np.diff(t)))
    m = max(2, 2 * int(round(width / dt / 2)))  # even: Simpson's rule on odd samples
    while a + m < t.size:
        out.append((a, a + m))
        a += m + 1
    return out


def drum_equation(log: dict, rig, width: float = DRUM_WINDOW):
    """(A, y, windows, left_out) of the windowed drum equation, columns (J_L, c_r)
    (Simpson's rule); ``left_out`` counts the windows dropped for a jump or a slack PAM."""
    from scipy.integrate import simpson

    t, w, tau, F = log["t"], log["omega"], log["tau"], log["F_p"]
    # windows where the PAM went slack hold a kink of F_p (the clamp at 0) that the
    # quadrature does not resolve: leave them out
    # quadrature does not resolve; nor those with a jump of F_p (a pressure step without
    # valve lag): a sample whose second difference is an outlier (> 10 robust sigmas)
    # and as large as the steps beside it (a smooth curve's is far smaller)
    d2 = np.abs(np.diff(F, 2))
    sigma = 1.4826 * np.median(np.abs(d2 - np.median(d2))) + 1e-12
    kink = np.zeros(F.size, bool)
    steps = np.abs(np.diff(F))
    kink[1:-1] = (d2 > np.median(d2) + 10 * sigma) & (d2 > 0.25 * (steps[:-1] + steps[1:]))
    kink |= F <= PAM_FORCE_MIN
    every = _windows(t, width)
    wins = [(a, b) for a, b in every if not kink[max(a - 1, 0):b + 2].any()]
    net = tau - rig.r * F - rig.drum_weight_torque
    A = np.empty((len(wins), 2))
    y = np.empty(len(wins))
    for k, (a, b) in enumerate(wins):
        s = slice(a, b + 1)
        A[k, 0] = w[b] - w[a]
        A[k, 1] = simpson(w[s], x=t[s])
        y[k] = simpson(net[s], x=t[s])
    return A, y, wins, len(every) - len(wins)


def identify_drum(log, start=None, fix=None, allow_undetermined=False,
                  width: float = DRUM_WINDOW) -> FitResult:
    """Fit J_L and c_r of the full drum equation (eq. 8) from t, omega, tau, F_p."""
    from sgo_drake.params import RigParams

    start = RigParams() if start is None else start
    fix = dict(fix or {})
    _check_fix(fix, DRUM_PARAMETERS, "drum")
    log = _as_log(log)
    for c in ("omega", "tau", "F_p"):
        _need(log, "drum", (c,))
    _check_common(log, ("omega", "tau", "F_p"), "drum", 3)
    A, y, wins, left_out = drum_equation(log, start, width)
    need = SAMPLES_PER_PARAMETER * len(DRUM_PARAMETERS)
    if len(wins) < need:
        raise IdentificationError(f"the log is too short for the drum fit: {len(wins)} "
                                  f"windows of {width:g} s, need {need} ("
                                  f"{left_out} left out: a jump of F_p or a "
                                  "slack PAM in them)")
    start_vals = {"J_L": start.J_L, "c_r": start.c_r}
    fit = _fit("drum", A, y, list(DRUM_PARAMETERS), start_vals, fix, allow_undetermined,
               len(wins))
    vals = dict(start_vals)
    vals.update(fit.fixed)
    vals.update(fit.estimates)
    fit.t = np.array([log["t"][b] for _, b in wins])
    fit.measured = y
    fit.predicted = A @ np.array([vals["J_L"], vals["c_r"]])
    fit.signal, fit.signal_unit = "window integral of tau - r F_p", "N m s"
    fit.residual_rms = float(np.sqrt(np.mean((fit.measured - fit.predicted) ** 2)))
    return fit


def rig_with_J_L(rig, J_L: float, c_r: float | None = None):
    """``rig`` with J_m set so that ``rig.J_L == J_L`` (and c_r if given)."""
    J_m = (J_L - (rig.m_c + rig.m_p) * rig.r * rig.R) / rig.n**2 - rig.J_r
    if J_m < 0:
        raise IdentificationError(f"identified J_L = {J_L:.4g} kg m^2 is below the fixed part "
                                  f"J_r n^2 + (m_c + m_p) r R = "
                                  f"{rig.J_L - rig.J_m * rig.n**2:.4g}: no J_m >= 0 gives it")
    values = {"J_m": J_m}
    if c_r is not None:
        values["c_r"] = c_r
    return dataclasses.replace(rig, **values)


def apply_drum(rig, fit: FitResult):
    vals = {"J_L": rig.J_L, "c_r": rig.c_r}
    vals.update(fit.fixed)
    vals.update(fit.estimates)
    return rig_with_J_L(rig, vals["J_L"], vals["c_r"])


def check_drum_against_system(rig, log: dict, n: int = 20) -> float:
    """Largest |J_L omega_dot port of MotorDrum(rig, full) - (tau - r F_p - c_r w - tau_w)|."""
    from sgo_drake.systems.motor_drum import MotorDrum

    sys_ = MotorDrum(rig, "full")
    ctx = sys_.CreateDefaultContext()
    sys_.GetInputPort("drum_disturbance").FixValue(ctx, [0.0])
    idx = np.linspace(0, len(log["t"]) - 1, min(n, len(log["t"]))).astype(int)
    worst = 0.0
    for i in idx:
        w, tau, F = log["omega"][i], log["tau"][i], log["F_p"][i]
        ctx.SetContinuousState([0.0, w])
        sys_.GetInputPort("tau").FixValue(ctx, [tau])
        sys_.GetInputPort("cable_force").FixValue(ctx, [F])
        port = sys_.GetOutputPort("omega_dot").Eval(ctx)[0] * rig.J_L
        worst = max(worst, abs(port - (tau - rig.r * F - rig.c_r * w - rig.drum_weight_torque)))
    return worst


# --------------------------------------------------------------------------------------
# Both


def identify(log, model: str = "pam", params=None, fix=None, allow_undetermined=False):
    """Fit ``model`` (pam, drum or rig = both); returns (fits, identified SgoParams)."""
    from sgo_drake.params import SgoParams, check_choice

    check_choice("model", model, MODELS)
    params = SgoParams() if params is None else params
    fix = dict(fix or {})
    known = (PAM_PARAMETERS if model == "pam" else DRUM_PARAMETERS if model == "drum"
             else PAM_PARAMETERS + DRUM_PARAMETERS)
    _check_fix(fix, known, model)
    log = _as_log(log)
    fits = []
    new = params
    if model in ("pam", "rig"):
        f = identify_pam(log, params.pam, {k: v for k, v in fix.items() if k in PAM_PARAMETERS},
                         allow_undetermined)
        pam = apply_pam(params.pam, f)
        x_p, x_p_dot, u, _ = pam_columns(log, params.pam.x_p0)
        err = check_pam_against_system(pam, x_p, x_p_dot, u)
        if err > 1e-6:
            raise IdentificationError(f"the fitted map differs from PneumaticMuscle's force "
                                      f"port by {err:.3g} N")
        new = dataclasses.replace(new, pam=pam)
        fits.append(f)
    if model in ("drum", "rig"):
        f = identify_drum(log, params.rig, {k: v for k, v in fix.items()
                                            if k in DRUM_PARAMETERS}, allow_undetermined)
        rig = apply_drum(params.rig, f)
        err = check_drum_against_system(rig, log)
        if err > 1e-9 * max(1.0, float(np.max(np.abs(log["tau"])))):
            raise IdentificationError(f"the drum equation differs from MotorDrum's omega_dot "
                                      f"port by {err:.3g} N m")
        new = dataclasses.replace(new, rig=rig)
        fits.append(f)
    return fits, new
