"""Sine sweeps of the nonlinear closed loops against the linear frequency responses."""

import math

import numpy as np
import pytest

from sgo_drake.analysis.linear import (analysis_loop, linearize_closed_loop,
                                       ofmpc_sampled_data_model)
from sgo_drake.diagrams.descent import build_descent
from sgo_drake.analysis.sweep import compare, fit_sinusoid, sine_sweep
from sgo_drake.params import Scenario, SgoParams
from sgo_drake.systems.pdt_observer import linear_gain

#: A decade below the observer's linear pole (1138.8 1/s).
DECADE = (12.0, 38.0, 120.0)


@pytest.fixture(scope="module")
def setup():
    return SgoParams(), Scenario(target="moon", t_final=1.1)


@pytest.mark.parametrize("controller", ["pdtrc", "ffpid"])
def test_sine_sweep_of_the_nonlinear_loop_matches_the_linear_response(setup, controller):
    params, moon = setup
    assert max(DECADE) <= 0.11 * linear_gain(params.observer)
    model = linearize_closed_loop(analysis_loop(build_descent(params, moon, controller)), t=0.2,
                                  inputs=["d"], outputs=["force_error"])
    sweep = sine_sweep(params, moon, controller, frequencies=DECADE, drive="d",
                       output="force_error", amplitude=0.05)
    c = compare(sweep, model)
    assert np.all(np.abs(c["magnitude_error_db"]) < 0.5)
    assert np.all(np.abs(c["phase_error_deg"]) < 5.0)


def test_sine_sweep_of_the_sampled_ofmpc_matches_its_sampled_data_response(setup):
    params, moon = setup
    model = ofmpc_sampled_data_model(params, moon, outputs=["force_error"])
    sweep = sine_sweep(params, moon, "ofmpc", frequencies=(38.0, 120.0), drive="d",
                       output="force_error", amplitude=0.05)
    c = compare(sweep, model)
    assert np.all(np.abs(c["magnitude_error_db"]) < 0.5)
    assert np.all(np.abs(c["phase_error_deg"]) < 5.0)


def test_large_drive_leaves_the_observers_linear_range(setup):
    """|e| ~ |d| w / p_o must stay << eps_o = 0.4 N m: at 20 N m and 120 rad/s it does not."""
    params, moon = setup
    model = linearize_closed_loop(analysis_loop(build_descent(params, moon, "pdtrc")), t=0.2,
                                  inputs=["d"], outputs=["force_error"])
    sweep = sine_sweep(params, moon, "pdtrc", frequencies=(120.0,), drive="d",
                       output="force_error", amplitude=20.0)
    assert abs(compare(sweep, model)["magnitude_error_db"][0]) > 0.5


def test_fit_sinusoid_recovers_gain_and_phase():
    t = np.linspace(0.0, 3.0, 3001)
    w = 2 * math.pi * 2.0
    y = 0.3 + 0.1 * t + 2.0 * np.sin(w * t + 0.7)
    phasor, rms = fit_sinusoid(t, y, w)
    assert abs(phasor) == pytest.approx(2.0, rel=1e-9)
    assert np.angle(phasor) == pytest.approx(0.7, rel=1e-9)
    assert rms < 1e-9
