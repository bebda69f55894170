"""Disturbances: drum torques d1, d2 (paper Section 4.1), irregular load force (Section 5B)."""

import math

import numpy as np
import pytest
from helpers import SCALAR_TYPES, as_scalar_type, port_names, to_float
from pydrake.autodiffutils import AutoDiffXd

from sgo_drake.systems.disturbances import (DrumTorqueDisturbance, IrregularForceDisturbance,
                                            drum_disturbance, drum_disturbance_rate, max_rate)

PI = math.pi


def d_closed_form(kind, t):
    if kind == "none":
        return 0.0 * t
    if kind == "d1":
        return np.sin(10 * PI * t)
    return np.sin(2 * PI * t) + 0.5 * np.sin(10 * PI * t) + 0.3 * np.sin(20 * PI * t)


def d_rate_closed_form(kind, t):
    if kind == "none":
        return 0.0 * t
    if kind == "d1":
        return 10 * PI * np.cos(10 * PI * t)
    return (2 * PI * np.cos(2 * PI * t) + 5 * PI * np.cos(10 * PI * t)
            + 6 * PI * np.cos(20 * PI * t))


def eval_at(system, T, t, port):
    sys_T = as_scalar_type(system, T)
    context = sys_T.CreateDefaultContext()
    context.SetTime(t)
    return to_float(sys_T.GetOutputPort(port).Eval(context))[0]


# -- drum torque ------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["none", "d1", "d2"])
def test_drum_ports(kind):
    d = DrumTorqueDisturbance(kind)
    assert port_names(d) == ([], ["disturbance", "disturbance_rate"])
    assert d.GetOutputPort("disturbance").size() == 1
    assert d.GetOutputPort("disturbance_rate").size() == 1
    assert d.num_continuous_states() == 0 and d.num_discrete_state_groups() == 0


@pytest.mark.parametrize("kind", ["none", "d1", "d2"])
@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_drum_output_equals_closed_form(kind, T):
    rng = np.random.default_rng(41)
    scale = 1.7
    d = DrumTorqueDisturbance(kind, scale)
    for t in rng.uniform(0, 3, 5):
        assert eval_at(d, T, t, "disturbance") == pytest.approx(
            scale * d_closed_form(kind, t), rel=1e-12, abs=1e-12)
        assert eval_at(d, T, t, "disturbance_rate") == pytest.approx(
            scale * d_rate_closed_form(kind, t), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("kind", ["d1", "d2"])
def test_drum_rate_is_the_time_derivative(kind):
    rng = np.random.default_rng(42)
    d = DrumTorqueDisturbance(kind, 2.0)
    h = 1e-6
    for t in rng.uniform(0, 2, 6):
        fd = (eval_at(d, float, t + h, "disturbance")
              - eval_at(d, float, t - h, "disturbance")) / (2 * h)
        assert eval_at(d, float, t, "disturbance_rate") == pytest.approx(fd, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("kind", ["d1", "d2"])
def test_drum_autodiff_time_derivative_equals_rate(kind):
    d = DrumTorqueDisturbance(kind).ToScalarType[AutoDiffXd]()
    context = d.CreateDefaultContext()
    for t in [0.0, 0.123, 0.77]:
        context.SetTime(AutoDiffXd(t, [1.0]))
        value = d.GetOutputPort("disturbance").Eval(context)[0]
        assert value.derivatives()[0] == pytest.approx(d_rate_closed_form(kind, t), rel=1e-12,
                                                        abs=1e-12)


def test_pure_functions_are_vectorised_and_match_the_closed_form():
    t = np.linspace(0, 2, 101).reshape(1, 101)
    for kind in ["none", "d1", "d2"]:
        value = drum_disturbance(kind, t, 0.5)
        assert value.shape == t.shape
        np.testing.assert_allclose(value, 0.5 * d_closed_form(kind, t), atol=1e-14)
        np.testing.assert_allclose(drum_disturbance_rate(kind, t, 0.5),
                                   0.5 * d_rate_closed_form(kind, t), atol=1e-12)
    assert drum_disturbance("d1", 0.05) == pytest.approx(1.0, rel=1e-14)  # sin(pi/2)
    np.testing.assert_allclose(drum_disturbance("d2", [0.0, 0.25]),
                               [0.0, 1.0 + 0.5 + 0.0], atol=1e-14)


def test_max_rate_values():
    assert max_rate("d1") == pytest.approx(10 * PI, rel=1e-3)
    assert max_rate("d2") == pytest.approx(13 * PI, rel=1e-3)  # all cosines peak at t = 0
    assert max_rate("d1", scale=2.0) == pytest.approx(20 * PI, rel=1e-3)
    assert max_rate("none") == 0.0
    # and it bounds the rate at random times
    t = np.random.default_rng(43).uniform(0, 5, 1000)
    assert np.max(np.abs(drum_disturbance_rate("d2", t))) <= max_rate("d2") * (1 + 1e-9)
    assert DrumTorqueDisturbance("d1").max_rate() == max_rate("d1")


def test_drum_bad_arguments_name_the_argument():
    with pytest.raises(ValueError, match=r"kind = 'd3'.*'none', 'd1', 'd2'"):
        DrumTorqueDisturbance("d3")
    with pytest.raises(ValueError, match=r"scale = -1\.0"):
        DrumTorqueDisturbance("d1", -1.0)
    with pytest.raises(ValueError, match="scale"):
        DrumTorqueDisturbance("d1", float("nan"))
    with pytest.raises(ValueError, match="kind"):
        drum_disturbance("irregular", 0.0)
    with pytest.raises(ValueError, match="kind"):
        max_rate("D1")


# -- irregular load force ---------------------------------------------------------------


def test_irregular_ports():
    f = IrregularForceDisturbance()
    assert port_names(f) == ([], ["disturbance"])
    assert f.GetOutputPort("disturbance").size() == 1
    assert f.num_continuous_states() == 0


@pytest.mark.parametrize("kwargs", [{}, dict(peak=7.5, duration=3.0, seed=5),
                                    dict(bandwidth_hz=20.0, n_components=3, seed=2),
                                    dict(n_components=1, bandwidth_hz=0.5)])
def test_irregular_peak_on_the_grid_is_exactly_peak(kwargs):
    f = IrregularForceDisturbance(**kwargs)
    grid = f.grid()
    assert grid[0] == 0.0 and grid[-1] == pytest.approx(f.duration, rel=1e-12)
    assert np.max(np.diff(grid)) <= 1.0 / (40 * np.max(f.frequencies)) + 1e-15
    assert np.max(np.abs(f.value(grid))) == pytest.approx(f.peak, rel=1e-6)
    # the continuous peak is barely larger (a 10x finer grid)
    fine = np.linspace(0, f.duration, 10 * (len(grid) - 1) + 1)
    assert np.max(np.abs(f.value(fine))) <= f.peak * (1 + 1e-4)


def test_irregular_default_peak_is_the_papers_20_N():
    f = IrregularForceDisturbance()
    assert np.max(np.abs(f.value(f.grid()))) == pytest.approx(20.0, rel=1e-6)


@pytest.mark.parametrize("bandwidth", [1.0, 5.0])
def test_irregular_spectrum_has_no_content_above_the_bandwidth(bandwidth):
    f = IrregularForceDisturbance(bandwidth_hz=bandwidth, seed=3, duration=100.0)
    assert np.all(f.frequencies > 0.1) and np.all(f.frequencies <= bandwidth)
    fs, duration = 50.0, 100.0
    t = np.arange(0, duration, 1 / fs)
    spectrum = np.abs(np.fft.rfft(f.value(t) * np.hanning(len(t))))**2
    freqs = np.fft.rfftfreq(len(t), 1 / fs)
    above = spectrum[freqs > bandwidth + 0.5].sum()
    assert above < 1e-8 * spectrum.sum()
    # and it is not a trivial signal: most power is spread over the band
    assert spectrum[(freqs > 0.1) & (freqs <= bandwidth + 0.05)].sum() > 0.99 * spectrum.sum()


def test_irregular_is_reproducible_with_its_seed():
    t = np.linspace(0, 10, 2001)
    a, b = IrregularForceDisturbance(seed=7), IrregularForceDisturbance(seed=7)
    np.testing.assert_array_equal(a.value(t), b.value(t))
    c = IrregularForceDisturbance(seed=8)
    assert np.max(np.abs(a.value(t) - c.value(t))) > 1.0


@pytest.mark.parametrize("T", SCALAR_TYPES)
def test_irregular_system_output_equals_value(T):
    f = IrregularForceDisturbance(seed=4)
    for t in np.random.default_rng(44).uniform(0, 10, 4):
        assert eval_at(f, T, t, "disturbance") == pytest.approx(f.value(t), rel=1e-12,
                                                                 abs=1e-12)


def test_irregular_is_smooth_and_rate_is_its_derivative():
    f = IrregularForceDisturbance(seed=6)
    f_ad = f.ToScalarType[AutoDiffXd]()
    context = f_ad.CreateDefaultContext()
    h = 1e-6
    for t in np.random.default_rng(45).uniform(0, 10, 5):
        fd = (f.value(t + h) - f.value(t - h)) / (2 * h)
        assert f.rate(t) == pytest.approx(fd, rel=1e-6, abs=1e-6)
        context.SetTime(AutoDiffXd(t, [1.0]))
        value = f_ad.GetOutputPort("disturbance").Eval(context)[0]
        assert value.derivatives()[0] == pytest.approx(f.rate(t), rel=1e-10)


def test_irregular_zero_peak_is_zero():
    f = IrregularForceDisturbance(peak=0.0)
    assert np.all(f.value(f.grid()) == 0.0)


@pytest.mark.parametrize("name, value", [
    ("peak", -1.0), ("peak", float("nan")), ("bandwidth_hz", 0.1), ("bandwidth_hz", 0.0),
    ("duration", 0.0), ("duration", -2.0), ("n_components", 0), ("n_components", 2.5),
    ("seed", -1), ("seed", 1.5)])
def test_irregular_bad_arguments_name_the_argument(name, value):
    with pytest.raises(ValueError, match=f"{name} = {value!r}.*allowed"):
        IrregularForceDisturbance(**{name: value})
