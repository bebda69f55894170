"""Margins against closed-form loops, and the loop analysis of the descent controllers."""

import math

import numpy as np
import pytest
import scipy.signal

from sgo_drake.analysis.frequency import (analyse_loop, bode, bode_figure,
                                          comparison_figure, crossing_from_below, margins,
                                          pole_zero_figure, save_figure)
from sgo_drake.analysis.linear import LinearModel
from sgo_drake.params import Scenario, SgoParams

FREQ = np.geomspace(1e-3, 1e3, 60)  # a coarse grid: the crossovers are root-found


def state_space(num, den):
    A, B, C, D = scipy.signal.tf2ss(num, den)
    n = A.shape[0]
    return LinearModel(A, B, C, D, [f"x{i}" for i in range(n)], ["u"], ["y"])


@pytest.mark.parametrize("K", [0.5, 2.0, 4.0])
def test_margins_of_K_over_s_s1_s2_match_closed_form(K):
    """L = K / (s (s+1)(s+2)): Im L = 0 at w^2 = 2 where |L| = K/6, so GM = 20 log10(6/K);
    |L| = 1 where u (u+1)(u+4) = K^2, u = w^2; PM = 90 - atan w - atan(w/2)."""
    u = [r.real for r in np.roots([1, 5, 4, -K * K]) if abs(r.imag) < 1e-12 and r.real > 0][0]
    w_gc = math.sqrt(u)
    expected = {"gain_margin_db": 20 * math.log10(6 / K), "phase_crossover_rad_s": math.sqrt(2),
                "gain_crossover_rad_s": w_gc,
                "phase_margin_deg": 90 - math.degrees(math.atan(w_gc) + math.atan(w_gc / 2))}
    callable_L = lambda w: K / ((1j * w) * (1j * w + 1) * (1j * w + 2))  # noqa: E731
    for L in (callable_L, state_space([K], [1, 3, 2, 0])):
        m = margins(FREQ, L)
        for key, value in expected.items():
            assert m[key] == pytest.approx(value, rel=1e-6), key


@pytest.mark.parametrize("k,a", [(1.0, 1.0), (10.0, 0.5), (815.0, 3.0)])
def test_margins_of_k_over_s_s_plus_a_match_closed_form(k, a):
    """L = k / (s (s+a)): |L| = 1 at w^2 = (-a^2 + sqrt(a^4 + 4 k^2)) / 2, PM = atan(a/w),
    no phase crossover; |S|^2 = 1/2 at w^2 = (-(a^2+2k) + sqrt((a^2+2k)^2 + 4k^2)) / 2;
    max |S|^2 = f(u*) at u* = (k + sqrt(k^2 + 2 a^2 k)) / 2, f(u) = u(u+a^2)/((k-u)^2 + a^2 u)."""
    w_gc = math.sqrt((-a * a + math.sqrt(a ** 4 + 4 * k * k)) / 2)
    w_bw = math.sqrt((-(a * a + 2 * k) + math.sqrt((a * a + 2 * k) ** 2 + 4 * k * k)) / 2)
    u = (k + math.sqrt(k * k + 2 * a * a * k)) / 2
    ms = math.sqrt(u * (u + a * a) / ((k - u) ** 2 + a * a * u))
    m = margins(np.geomspace(1e-3, 1e4, 80), lambda w: k / ((1j * w) * (1j * w + a)))
    assert m["gain_crossover_rad_s"] == pytest.approx(w_gc, rel=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(math.degrees(math.atan(a / w_gc)), rel=1e-6)
    assert math.isinf(m["gain_margin_db"]) and math.isnan(m["phase_crossover_rad_s"])
    assert m["bandwidth_rad_s"] == pytest.approx(w_bw, rel=1e-6)
    assert m["peak_sensitivity"] == pytest.approx(ms, rel=1e-6)
    assert m["peak_sensitivity_rad_s"] == pytest.approx(math.sqrt(u), rel=1e-3)


@pytest.mark.parametrize("k", [0.3, 1.0])
def test_discrete_integrator_margins_include_the_nyquist_crossover(k):
    """L(z) = k / (z - 1), h = 1 ms: L(-1) = -k/2, so GM = 20 log10(2/k) at pi/h; |L| = 1 at
    theta = w h = 2 asin(k/2), PM = 90 - theta/2 (degrees)."""
    h = 1e-3
    L = LinearModel([[1.0]], [[1.0]], [[k]], [[0.0]], ["x"], ["u"], ["y"], dt=h)
    m = margins(np.geomspace(1e-1, math.pi / h, 50), L)
    theta = 2 * math.asin(k / 2)
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(2 / k), rel=1e-6)
    assert m["phase_crossover_rad_s"] == pytest.approx(math.pi / h, rel=1e-9)
    assert m["gain_crossover_rad_s"] == pytest.approx(theta / h, rel=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(90 - math.degrees(theta) / 2, rel=1e-6)


def test_sampled_response_gives_grid_accuracy_only():
    K = 2.0
    w = np.geomspace(1e-2, 1e2, 4000)
    m = margins(w, K / ((1j * w) * (1j * w + 1) * (1j * w + 2)))
    assert m["phase_crossover_rad_s"] == pytest.approx(math.sqrt(2), rel=1e-4)
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(3), rel=1e-3)


@pytest.fixture(scope="module")
def analyses():
    p, sc = SgoParams(), Scenario(target="moon", t_final=1.1)
    return {c: analyse_loop(p, sc, c) for c in ("pdtrc", "ffpid", "ofmpc")}


def test_pdtrc_disturbance_response_is_the_observer_zero_times_the_layer_pole(analyses):
    """F - F_r = M R s w and w/d = s / ((s + p_o)(J s + K_bl + c_r)) (PdTDO + eq. 22)."""
    p = SgoParams()
    from sgo_drake.systems.pdt_descent_controller import boundary_layer_gain
    from sgo_drake.systems.pdt_observer import linear_gain

    an = analyses["pdtrc"]
    rig = p.rig
    K, p_o = boundary_layer_gain(rig, p.descent), linear_gain(p.observer)
    s = 1j * an.freq
    w_d = s / ((s + p_o) * (rig.J * s + K + rig.c_r))
    assert np.allclose(an.d_to_force_error, rig.M * rig.R * s * w_d, rtol=1e-6)
    assert np.allclose(an.d_to_velocity_error, rig.R * w_d, rtol=1e-6)
    assert np.allclose(an.S + an.T, 1.0)
    # the rejection bandwidth is where |G_cl / G_plant| = 1/sqrt 2
    w_r = an.rejection_bandwidth_rad_s
    ratio = (an.response_model.frequency_response(w_r, "d", "force_error")
             / an.plant_model.frequency_response(w_r, "d", "force_error"))
    assert abs(ratio) == pytest.approx(1 / math.sqrt(2), rel=1e-9)


def test_descent_controllers_have_the_expected_loop_shapes(analyses):
    pd, ff, mpc = (analyses[c].margins for c in ("pdtrc", "ffpid", "ofmpc"))
    assert pd["phase_margin_deg"] == pytest.approx(90.0, abs=0.1)  # first-order loop
    assert math.isinf(pd["gain_margin_db"]) and math.isinf(ff["gain_margin_db"])
    assert 60 < mpc["phase_margin_deg"] < 90 and 6 < mpc["gain_margin_db"] < 20
    assert mpc["peak_sensitivity"] > pd["peak_sensitivity"] >= 1.0
    for m in (pd, ff, mpc):
        assert 400 < m["bandwidth_rad_s"] < 2000  # all near PdTRC's 815.8 1/s
    # the d1 frequency (5 Hz): every controller attenuates the force error below 0.05 N/(N m)
    w1 = 10 * math.pi
    for an in analyses.values():
        assert abs(an.response_model.frequency_response(w1, "d", "force_error")) < 0.05


def test_figures_are_written(analyses, tmp_path):
    freq = analyses["pdtrc"].freq
    fig = bode_figure(freq, {c: (a.freq, a.L) for c, a in analyses.items()}, "L",
                      margins=analyses["pdtrc"].margins)
    save_figure(fig, tmp_path / "bode.png")
    save_figure(comparison_figure(analyses, "Moon"), tmp_path / "cmp.png")
    save_figure(pole_zero_figure({c: a.closed_model for c, a in analyses.items()}),
                tmp_path / "pz.png")
    for name in ("bode.png", "cmp.png", "pz.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    mag, ph = bode([1.0, 10.0], [1j, -10.0])
    assert mag == pytest.approx([0.0, 20.0]) and ph[0] == pytest.approx(90.0)


def test_crossing_from_below_root_finds_a_first_order_lag():
    """|s / (s + 1)| = 1/sqrt 2 at w = 1."""
    assert crossing_from_below(np.geomspace(1e-2, 1e2, 20),
                               lambda w: 1j * w / (1j * w + 1)) == pytest.approx(1.0, rel=1e-9)
