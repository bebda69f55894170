"""Identification of the rig from its logs (issue 17): round trips, refusals, CLI."""

import dataclasses
import functools
import json

import numpy as np
import pytest

from sgo_drake.identification import (DRUM_PARAMETERS, PAM_PARAMETERS, IdentificationError,
                                      excitation_log, identify, identify_drum, identify_pam,
                                      read_log)
from sgo_drake.identification import core
from sgo_drake.params import SgoParams

DEFAULTS = SgoParams()
ROUND_TRIP_SEEDS = (0, 1, 3)
#: a rig whose map leaves k22 undetermined by this excitation (see test_hard_map_*)
HARD_SEED = 2


def moved_params(seed: int) -> SgoParams:
    """Defaults moved 10-30 %: the map's constant part (f1, k11, k21) up by one factor, its
    pressure part (f2, k12, k22) up by another, b11, b12, J_L (through J_m), c_r each."""
    rng = np.random.default_rng(100 + seed)
    g = rng.choice([-1, 1], 6) * rng.uniform(0.1, 0.3, 6)
    g[0] = abs(g[0]) * 0.67  # the constant part moves least (the PAM must still hold 441 N)
    g[1] = abs(g[1])
    pm = DEFAULTS.pam
    pam = dataclasses.replace(
        pm, f1=pm.f1 * (1 + g[0]), k11=pm.k11 * (1 + g[0]), k21=pm.k21 * (1 + g[0]),
        f2=pm.f2 * (1 + g[1]), k12=pm.k12 * (1 + g[1]), k22=pm.k22 * (1 + g[1]),
        b11=pm.b11 * (1 + g[2]), b12=pm.b12 * (1 + g[3]))
    rig = dataclasses.replace(DEFAULTS.rig, J_m=DEFAULTS.rig.J_m * (1 + g[4]),
                              c_r=DEFAULTS.rig.c_r * (1 + g[5]))
    return dataclasses.replace(DEFAULTS, pam=pam, rig=rig)


def true_value(params, name):
    if name == "J_L":
        return params.rig.J_L
    if name == "c_r":
        return params.rig.c_r
    return getattr(params.pam, name)


@functools.lru_cache(maxsize=None)
def case(seed: int):
    """(true params, noisy excitation log, (fits, identified params)) of one seed; cached
    per process, so each xdist worker simulates only the seeds its tests need."""
    truth = moved_params(seed)
    log = excitation_log(truth, seed=seed)
    return truth, log, identify(log, "rig", DEFAULTS)


@pytest.mark.parametrize("seed", ROUND_TRIP_SEEDS)
def test_round_trip_recovers_every_parameter(seed):
    truth, _, ((pam_fit, drum_fit), _) = case(seed)
    assert pam_fit.names == list(PAM_PARAMETERS) and not pam_fit.undetermined
    assert drum_fit.names == list(DRUM_PARAMETERS) and not drum_fit.undetermined
    for fit, tol in ((pam_fit, 0.02), (drum_fit, 0.05)):
        for n in fit.names:
            tv = true_value(truth, n)
            assert abs(tv - fit.start[n]) >= 0.05 * abs(tv)  # really moved from the start
            assert abs(fit.estimates[n] - tv) <= tol * abs(tv), (n, fit.estimates[n], tv)
            lo, hi = fit.ci95[n]
            assert lo <= tv <= hi, (n, lo, tv, hi)


@pytest.mark.parametrize("seed", ROUND_TRIP_SEEDS)
def test_residual_rms_is_the_noise_level(seed):
    for pam_fit in case(seed)[2][0][:1]:
        # F_p noise 0.5 N plus the pressure and length noise through the map
        assert 0.5 <= pam_fit.residual_rms <= 1.2
        assert np.allclose(np.diag(pam_fit.correlation), 1.0)
        assert np.all(np.abs(pam_fit.correlation) <= 1 + 1e-9)


def test_identified_params_reproduce_the_measured_force():
    """Simulate the excitation again with the identified parameters: F_p within the noise."""
    seed = ROUND_TRIP_SEEDS[0]
    truth, log, (_, identified) = case(seed)
    again = excitation_log(identified, seed=seed, noise=0)
    measured = log.signals["F_p"]
    error = again.clean["F_p"] - measured
    sd = log.info["noise"]["F_p"]
    assert np.sqrt(np.mean(error**2)) < 1.5 * sd
    start = excitation_log(DEFAULTS, seed=seed, noise=0)  # the defaults do not
    assert np.sqrt(np.mean((start.clean["F_p"] - measured) ** 2)) > 20 * sd


def test_the_fit_is_the_systems_law():
    _, log, _ = case(ROUND_TRIP_SEEDS[0])
    s = log.signals
    pam = moved_params(5).pam
    assert core.check_pam_against_system(pam, s["x_p"], s["x_p_dot"], s["u"]) < 1e-9
    assert core.check_drum_against_system(moved_params(5).rig, s) < 1e-9
    A, offset = core.pam_regressors(pam, s["x_p"], s["x_p_dot"], s["u"])
    theta = np.array([getattr(pam, n) for n in PAM_PARAMETERS])
    assert np.allclose(A @ theta + offset, pam.force_unclamped(s["x_p"], s["x_p_dot"], s["u"]))


def test_clean_log_is_fitted_exactly():
    truth = moved_params(0)
    log = excitation_log(truth, seed=0, noise=0, t_final=6.0)
    (pam_fit, drum_fit), _ = identify(log.clean, "rig", DEFAULTS)
    for fit in (pam_fit, drum_fit):
        for n in fit.names:
            assert fit.estimates[n] == pytest.approx(true_value(truth, n), rel=1e-3)


@pytest.fixture(scope="module")
def hard_log():
    return moved_params(HARD_SEED), excitation_log(moved_params(HARD_SEED), seed=HARD_SEED)


def test_hard_map_k22_is_refused_not_guessed(hard_log):
    _, log = hard_log
    with pytest.raises(IdentificationError, match=r"does not excite k22.*--fix k22=VALUE"):
        identify_pam(log, DEFAULTS.pam)
    fit = identify_pam(log, DEFAULTS.pam, allow_undetermined=True)
    assert "k22" in fit.undetermined and "k22" not in fit.estimates
    assert "k22" in fit.to_json()["not_determined"]


def test_hard_map_with_k22_fixed(hard_log):
    truth, log = hard_log
    fit = identify_pam(log, DEFAULTS.pam, fix={"k22": truth.pam.k22})
    assert fit.fixed == {"k22": truth.pam.k22}
    for n in fit.names:
        assert abs(fit.estimates[n] / getattr(truth.pam, n) - 1) < 0.02
        lo, hi = fit.ci95[n]
        assert lo <= getattr(truth.pam, n) <= hi


@pytest.fixture(scope="module")
def dull_logs():
    return {kind: excitation_log(DEFAULTS, kind, seed=7, t_final=3.0)
            for kind in ("rest", "chirp")}


def test_no_motion_is_refused(dull_logs):
    with pytest.raises(IdentificationError, match="does not excite"):
        identify_pam(dull_logs["rest"])
    with pytest.raises(IdentificationError, match="does not excite c_r|does not excite J_L"):
        identify_drum(dull_logs["rest"])


def test_constant_pressure_is_refused_or_reported(dull_logs):
    with pytest.raises(IdentificationError, match="pressure"):
        identify_pam(dull_logs["chirp"])
    fit = identify_pam(dull_logs["chirp"], allow_undetermined=True)
    assert fit.undetermined
    assert set(fit.undetermined) & {"f2", "k12", "k22", "b12", "f1", "k11", "k21", "b11"}
    # the drum does not need the pressure: a chirp alone determines it
    drum = identify_drum(dull_logs["chirp"])
    assert abs(drum.estimates["J_L"] / DEFAULTS.rig.J_L - 1) < 0.05


def _small_log(n=400):
    t = np.arange(n) * 2e-3
    return {"t": t, "x_p": 0.25 + 0.01 * np.sin(7 * t), "x_p_dot": 0.07 * np.cos(7 * t),
            "u": 3 + np.sign(np.sin(11 * t)), "F_p": 400 + 10 * np.sin(5 * t),
            "omega": np.sin(3 * t), "tau": 35 + np.sin(9 * t)}


def test_bad_logs_name_the_problem():
    log = _small_log()
    del log["u"]
    with pytest.raises(IdentificationError, match="lacks u"):
        identify_pam(log)
    log = _small_log()
    del log["x_p"]
    with pytest.raises(IdentificationError, match=r"\(x_p\) or \(x1, x2\)"):
        identify_pam(log)
    log = _small_log()
    log["t"][10] = log["t"][9]
    with pytest.raises(IdentificationError, match="t is not strictly increasing"):
        identify_pam(log)
    log = _small_log()
    log["F_p"][20] = np.nan
    with pytest.raises(IdentificationError, match="column F_p has 1 NaN"):
        identify_pam(log)
    with pytest.raises(IdentificationError, match="too short"):
        identify_pam({k: v[:60] for k, v in _small_log().items()})
    with pytest.raises(IdentificationError, match="too short for the drum"):
        identify_drum({k: v[:60] for k, v in _small_log().items()})
    with pytest.raises(IdentificationError, match="not a PAM parameter"):
        identify_pam(_small_log(), fix={"J_L": 1.0})


def test_cli_round_trip(tmp_path, capsys):
    from sgo_drake.cli import main
    from sgo_drake.scenarios import resolve_run

    log_csv = tmp_path / "log.csv"
    assert main(["identify", "--make-log", str(log_csv), "--seed", "4"]) == 0
    header = log_csv.read_text().splitlines()[0]
    assert header.startswith("t [s],x1 [m]") and "F_p [N]" in header
    assert set(read_log(log_csv)) >= {"t", "x_p", "u", "F_p", "omega", "tau"}
    out = tmp_path / "fit"
    assert main(["identify", str(log_csv), "--model", "rig", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "identified.yaml",
                                                      "report.json", "report.md"]
    report = json.loads((out / "report.json").read_text())
    pam = report["fits"][0]["parameters"]
    assert set(pam) == set(PAM_PARAMETERS) and len(pam["k21"]["ci95"]) == 2
    assert "95 % interval" in (out / "report.md").read_text()
    config = resolve_run("descent-moon", config_file=out / "identified.yaml")
    assert config.params.pam.k21 == pytest.approx(pam["k21"]["estimate"])
    assert config.params.rig.J_L == pytest.approx(
        report["fits"][1]["parameters"]["J_L"]["estimate"])
    assert config.params.landing == DEFAULTS.landing  # only the identified fields move
    # an existing folder needs --force; a bad --fix and an unexciting log are one-line errors
    assert main(["identify", str(log_csv), "--out", str(out)]) == 2
    assert main(["identify", str(log_csv), "--out", str(tmp_path / "x"), "--fix", "k21"]) == 2
    rest = tmp_path / "rest.csv"
    assert main(["identify", "--make-log", str(rest), "--kind", "rest", "--t-final", "2"]) == 0
    capsys.readouterr()
    assert main(["identify", str(rest), "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "does not excite" in err and "vary" in err
    assert not (tmp_path / "y").exists()


def test_lengths_from_x1_x2_give_the_same_fit():
    _, log, ((pam_fit, _), _) = case(ROUND_TRIP_SEEDS[0])
    cut = {k: v for k, v in log.signals.items() if k not in ("x_p", "x_p_dot")}
    again = identify_pam(cut, DEFAULTS.pam)
    for n in PAM_PARAMETERS:
        assert again.estimates[n] == pytest.approx(pam_fit.estimates[n], rel=1e-6)


def test_a_landing_runs_signals_csv_identifies_the_map(tmp_path):
    """signals.csv of a closed-loop landing run (no noise) determines the default map."""
    from sgo_drake.scenarios import resolve_run, run

    result, _ = run(resolve_run("landing-moon"))
    result.write_csv(tmp_path / "signals.csv")
    fit = identify_pam(tmp_path / "signals.csv")
    for n in PAM_PARAMETERS:
        assert fit.estimates[n] == pytest.approx(getattr(DEFAULTS.pam, n), rel=1e-6)


def test_excitation_kind_is_checked():
    with pytest.raises(ValueError, match="excitation kind"):
        excitation_log(DEFAULTS, "sine")
