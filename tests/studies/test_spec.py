"""Study specs: loading, validation before any run, reproducible draws."""

import math
import pathlib

import numpy as np
import pytest

from sgo_drake.studies.spec import SpecError, load_spec

ROOT = pathlib.Path(__file__).resolve().parents[2]

ISSUE_SPEC = """\
scenario: mission-moon
controller: pdtrc
set: {landing.T_d: 0.6}            # fixed overrides, the --set names
vary:                              # any --set name
  rig.m_l: {uniform: [35.0, 55.0]}
  support.k_l: {normal: [15000.0, 3000.0]}
  sensors.noise_seed: {integers: [0, 1000]}
samples: 40                        # Monte Carlo draws (or `grid:` for a full grid)
seed: 1
metrics: [landing_force_error_max_after_Td, max_compression, meets_specs_after_Td]
"""

SMALL = """\
scenario: descent-moon
controller: pdtrc
set: {t_final: 0.2}
vary:
  rig.m_l: {uniform: [35.0, 55.0]}
samples: 4
seed: 3
metrics: [force_error_max]
"""


def test_issue_spec_loads_and_validates_as_written():
    spec = load_spec(ISSUE_SPEC, text=True)
    assert spec.n_runs == 40 and spec.phase == "mission"
    assert spec.varied == ["rig.m_l", "support.k_l", "sensors.noise_seed"]
    config = spec.resolve(5)
    assert config.params.landing.T_d == 0.6
    assert config.params.rig.m_l == spec.values(5)["rig.m_l"]
    shipped = load_spec(ROOT / "studies" / "mission-moon-mc.yaml")
    assert shipped == spec


def test_example_spec_validates():
    spec = load_spec(ROOT / "studies" / "example-descent.yaml")
    assert spec.n_runs >= 4


def test_draws_stay_in_their_supports_and_are_reproducible():
    text = """\
scenario: descent-moon
set: {t_final: 0.2}
vary:
  rig.m_l: {uniform: [35.0, 55.0]}
  descent.k: {normal: [10.0, 3.0], bounds: [6.0, 12.0]}
  descent.T_p: {lognormal: [-3.0, 0.2]}
  sensors.noise_seed: {integers: [5, 8]}
  observer.gain_form: {choice: [tangent, power]}
samples: 300
seed: 11
metrics: [force_error_max]
"""
    spec = load_spec(text, text=True, validate=False)
    draws = [spec.values(i) for i in range(spec.n_runs)]
    m = np.array([d["rig.m_l"] for d in draws])
    k = np.array([d["descent.k"] for d in draws])
    tp = np.array([d["descent.T_p"] for d in draws])
    seeds = {d["sensors.noise_seed"] for d in draws}
    assert m.min() >= 35.0 and m.max() < 55.0
    assert k.min() >= 6.0 and k.max() <= 12.0
    assert tp.min() > 0 and abs(np.median(np.log(tp)) + 3.0) < 0.05
    assert seeds == {5, 6, 7}  # integers [lo, hi): hi excluded
    assert {d["observer.gain_form"] for d in draws} == {"tangent", "power"}
    again = load_spec(text, text=True, validate=False)
    assert [again.values(i) for i in (299, 0, 17)] == [draws[299], draws[0], draws[17]]
    # one parameter's draws do not depend on the others
    fewer = load_spec(text.replace("  descent.k: {normal: [10.0, 3.0], bounds: [6.0, 12.0]}\n",
                                   ""), text=True, validate=False)
    assert fewer.values(9)["rig.m_l"] == draws[9]["rig.m_l"]
    other_seed = load_spec(text.replace("seed: 11", "seed: 12"), text=True, validate=False)
    assert other_seed.values(0) != draws[0]


def test_draws_crossed_with_a_grid_pair_every_combination_with_the_same_draw():
    text = """
scenario: mission-moon
vary:
  rig.m_l: {uniform: [35.0, 55.0]}
samples: 5
grid: {controller: [pdtrc, ffpid, ofmpc]}
seed: 2
metrics: [max_compression]
"""
    spec = load_spec(text, text=True, validate=False)
    assert spec.n_runs == 15 and spec.varied == ["rig.m_l", "controller"]
    runs = [spec.values(i) for i in range(spec.n_runs)]
    assert [r["controller"] for r in runs[:3]] == ["pdtrc", "ffpid", "ofmpc"]
    for j in range(5):  # the three controllers of draw j see the same rig
        masses = {runs[3 * j + k]["rig.m_l"] for k in range(3)}
        assert len(masses) == 1
    assert len({runs[3 * j]["rig.m_l"] for j in range(5)}) == 5
    plain = load_spec(text.replace("grid: {controller: [pdtrc, ffpid, ofmpc]}\n", ""),
                      text=True, validate=False)
    assert [plain.values(j)["rig.m_l"] for j in range(5)] == \
        [runs[3 * j]["rig.m_l"] for j in range(5)]  # draw j is the same with or without


def test_grid_is_the_cartesian_product():
    spec = load_spec("""\
scenario: descent-moon
set: {t_final: 0.2}
grid:
  rig.m_l: [40.0, 50.0]
  descent.k: [5.0, 10.0, 20.0]
metrics: [force_error_max]
""", text=True)
    assert spec.n_runs == 6
    combos = [tuple(spec.values(i).values()) for i in range(6)]
    assert combos == [(40.0, 5.0), (40.0, 10.0), (40.0, 20.0),
                      (50.0, 5.0), (50.0, 10.0), (50.0, 20.0)]


BAD = [
    # (replace what, by what, words the message must contain)
    ("seed: 3\n", "seed: 3\nsamplez: 4\n", "samplez"),
    ("scenario: descent-moon", "scenario: descent-venus", "scenario"),
    ("controller: pdtrc", "controller: lqr", "controller"),
    ("rig.m_l: {uniform", "rig.m_lx: {uniform", "vary.rig.m_lx"),
    ("rig.m_l: {uniform", "rig.bogus: {uniform", "vary.rig.bogus"),
    ("{uniform: [35.0, 55.0]}", "{uniform: [55.0, 35.0]}", "vary.rig.m_l"),
    ("{uniform: [35.0, 55.0]}", "{gamma: [1.0, 2.0]}", "vary.rig.m_l"),
    ("{uniform: [35.0, 55.0]}", "{normal: [40.0, -1.0]}", "vary.rig.m_l"),
    ("{uniform: [35.0, 55.0]}", "{uniform: [35.0]}", "vary.rig.m_l"),
    ("{uniform: [35.0, 55.0]}", "{uniform: [-5.0, 55.0]}", "vary.rig.m_l"),
    ("{uniform: [35.0, 55.0]}", "{normal: [40.0, 20.0]}", "vary.rig.m_l"),
    ("{uniform: [35.0, 55.0]}", "{normal: [40.0, 1.0], bounds: [100.0, 200.0]}",
     "vary.rig.m_l"),
    ("{uniform: [35.0, 55.0]}", "{uniform: [35.0, 55.0], bounds: [1.0, 2.0]}",
     "vary.rig.m_l"),
    ("rig.m_l: {uniform: [35.0, 55.0]}", "sensors.noise_seed: {uniform: [0.0, 5.0]}",
     "vary.sensors.noise_seed"),
    ("rig.m_l: {uniform: [35.0, 55.0]}", "sensors.noise_seed: {integers: [-5, 5]}",
     "vary.sensors.noise_seed"),
    ("rig.m_l: {uniform: [35.0, 55.0]}", "observer.gain_form: {choice: [tangent, nope]}",
     "vary.observer.gain_form"),
    ("rig.m_l: {uniform: [35.0, 55.0]}", "controller: {choice: [ffpid]}", "controller"),
    ("samples: 4", "samples: 0", "samples"),
    ("samples: 4", "samples: 2.5", "samples"),
    ("samples: 4\n", "", "samples"),
    ("seed: 3", "seed: -1", "seed"),
    ("metrics: [force_error_max]", "metrics: [max_compression]", "max_compression"),
    ("metrics: [force_error_max]", "metrics: [wall_time_s]", "wall_time_s"),
    ("metrics: [force_error_max]", "metrics: []", "metrics"),
    ("set: {t_final: 0.2}", "set: {t_final: -1.0}", "set"),
    ("set: {t_final: 0.2}", "set: {rig.nothing: 1.0}", "set"),
    ("set: {t_final: 0.2}", "set: {t_final: 0.2, rig.m_l: 40.0}", "vary.rig.m_l"),
    ("seed: 3", "seed: 3\ntime_limit_s: 0", "time_limit_s"),
    ("seed: 3", "seed: 3\ntime_limit_s: 0.1", "time_limit_s"),
    ("samples: 4", "samples: 600000\ngrid: {descent.k: [1.0, 2.0]}", "grid: more than"),
    ("scenario: descent-moon", "scenario: &a descent-moon", "anchor"),
    ("scenario: descent-moon", "scenario: !!python/object:os.system descent-moon", "tag"),
    ("seed: 3", "seed: 3\nseed: 4", "twice"),
]


@pytest.mark.parametrize("old,new,words", BAD, ids=[b[2] + str(i) for i, b in enumerate(BAD)])
def test_bad_spec_is_refused_naming_the_entry(old, new, words, monkeypatch):
    import sgo_drake.scenarios

    def no_run(*a, **k):
        raise AssertionError("a bad spec must be refused before any run")

    monkeypatch.setattr(sgo_drake.scenarios, "run", no_run)
    assert old in SMALL
    with pytest.raises(SpecError) as err:
        load_spec(SMALL.replace(old, new), text=True)
    assert words in str(err.value), str(err.value)


def test_a_drawn_value_outside_the_range_is_refused_before_any_run():
    """A choice of a float field is not range-checked as a whole; the run that draws the
    bad value is still caught by resolve_run on every run's overrides."""
    text = SMALL.replace("{uniform: [35.0, 55.0]}", "{choice: [40.0, -1.0]}").replace(
        "samples: 4", "samples: 10")
    with pytest.raises(SpecError, match=r"run \d+ \(rig.m_l="):
        load_spec(text, text=True)


def test_cli_exits_2_for_a_bad_spec(tmp_path, capsys):
    from sgo_drake.cli import main

    path = tmp_path / "bad.yaml"
    path.write_text(SMALL.replace("rig.m_l: {uniform", "rig.m_lx: {uniform"))
    assert main(["study", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "vary.rig.m_lx" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert math.isfinite(1.0)


def test_noise_sweep_study_validates():
    spec = load_spec(ROOT / "studies" / "noise-sweep.yaml")
    assert spec.n_runs == 40
    assert spec.varied == ["sensors.acceleration_source", "sensors.omega_noise_std",
                           "sensors.sample_period"]
