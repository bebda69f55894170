"""Parameter-level guards: every bad input gets one clear line naming the field.

Each bad case asserts the exception type, that the message is one line, that it names the
field (dotted path where known) and what is allowed. The positive cases check what must
keep working: numpy scalars (stored as Python float / int) and ``--set`` number spellings.
"""

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig

from sgo_drake.params import (SEED_MAX, ActuatorLimits, DescentControllerParams,
                              DisturbanceParams, FfPidParams, LandingControllerParams,
                              LandingOfMpcParams, ObserverParams, OfMpcParams, PamParams,
                              ParameterTypeError, RigParams, Scenario, SensorParams,
                              SgoParams, dump_yaml, load_yaml, replace_path)
from sgo_drake.scenarios import SCENARIOS, resolve_run

from helpers import raises_one_line


_raises = raises_one_line


def _config(**fields):
    return Scenario(simulator_config=SimulatorConfig(**fields))


# --------------------------------------------------------------------------------------
# 1. Nested parameter objects: TypeError naming class.field, the value's type, the class.

NESTED = [
    ("rig-none", lambda: SgoParams(rig=None),
     ("SgoParams.rig = None", "expected a RigParams", "NoneType")),
    ("pam-wrong-class", lambda: SgoParams(pam=RigParams()),
     ("SgoParams.pam", "expected a PamParams", "got RigParams")),
    ("sensors-dict", lambda: SgoParams(sensors={"noise_seed": 1}),
     ("SgoParams.sensors", "expected a SensorParams", "got dict")),
    ("limits-long-repr", lambda: SgoParams(limits=LandingOfMpcParams()),
     ("SgoParams.limits", "expected an ActuatorLimits", "got LandingOfMpcParams")),
    ("disturbance-str", lambda: Scenario(disturbance="d2"),
     ("Scenario.disturbance = 'd2'", "expected a DisturbanceParams", "got str")),
    ("simulator-config-none", lambda: Scenario(simulator_config=None),
     ("Scenario.simulator_config = None", "expected a SimulatorConfig")),
    ("simulator-config-dict", lambda: Scenario(simulator_config={"accuracy": 1e-6}),
     ("Scenario.simulator_config", "expected a SimulatorConfig", "got dict")),
    ("replace-path-none", lambda: replace_path(SgoParams(), "observer", None),
     ("SgoParams.observer = None", "expected an ObserverParams")),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in NESTED],
                         ids=[c[0] for c in NESTED])
def test_nested_objects_are_type_checked(make, fragments):
    _raises(make, TypeError, *fragments)


def test_nested_type_error_is_also_a_value_error():
    # the CLI reports bad input by catching ValueError: it must get these too
    with pytest.raises(ValueError):
        SgoParams(rig=None)
    assert issubclass(ParameterTypeError, TypeError)


# --------------------------------------------------------------------------------------
# 2. Scalars of the wrong kind (ValueError naming class.field and the allowed range).

SCALARS = [
    ("str-for-float", lambda: RigParams(m_l="50"), ("RigParams.m_l = '50'", "(0, inf) kg")),
    ("none-for-float", lambda: RigParams(m_l=None), ("RigParams.m_l = None", "finite number")),
    ("bool-for-float", lambda: RigParams(m_l=True), ("RigParams.m_l = True", "finite number")),
    ("numpy-bool-for-float", lambda: RigParams(m_l=np.bool_(True)),
     ("RigParams.m_l", "finite number in (0, inf)")),
    ("inf", lambda: RigParams(m_l=float("inf")), ("RigParams.m_l = inf", "finite number")),
    ("numpy-nan", lambda: RigParams(g=np.float64("nan")), ("RigParams.g", "finite number")),
    ("str-for-unranged-float", lambda: PamParams(f1="abc"),
     ("PamParams.f1 = 'abc'", "a finite number")),
    ("fractional-horizon", lambda: OfMpcParams(horizon=20.5),
     ("OfMpcParams.horizon = 20.5", "an integer in [1, 500]")),
    ("numpy-fractional-horizon", lambda: LandingOfMpcParams(horizon=np.float64(2.5)),
     ("LandingOfMpcParams.horizon", "an integer in [1, 200]")),
    ("bool-horizon", lambda: OfMpcParams(horizon=True),
     ("OfMpcParams.horizon = True", "an integer")),
    ("int-for-bool", lambda: RigParams(include_cable_weight=1),
     ("RigParams.include_cable_weight = 1", "one of False, True")),
    ("int-for-choice", lambda: ObserverParams(gain_form=3),
     ("ObserverParams.gain_form = 3", "'literal', 'tangent'")),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in SCALARS],
                         ids=[c[0] for c in SCALARS])
def test_scalars_of_the_wrong_kind(make, fragments):
    _raises(make, ValueError, *fragments)


# --------------------------------------------------------------------------------------
# 3. Derived quantities a law divides by.

DERIVED = [
    ("J_L-zero", lambda: RigParams(J_m=0.0, J_r=0.0, m_c=0.0, m_p=0.0),
     ("RigParams.J_L", "= 0 kg m^2", "(0, inf) kg m^2", "J_r = 0, J_m = 0", "m_c = 0, m_p = 0",
      "make J_r + J_m or m_c + m_p positive")),
    ("J_L-overflow", lambda: RigParams(n=1e200),
     ("RigParams.J_L", "undefined (overflow)", "n = 1e+200", "(0, inf)")),
    ("observer-gain-division", lambda: ObserverParams(T_o=5e-324),
     ("ObserverParams.gain", "T_o = 4.94066e-324", "finite number in (0, inf)")),
    ("observer-linear-pole", lambda: ObserverParams(eps_o=1e-200),
     ("ObserverParams.gain / eps_o", "eps_o = 1e-200", "finite number in (0, inf)")),
    ("descent-c_p", lambda: DescentControllerParams(alpha=1e-200, beta=1e-200),
     ("DescentControllerParams.c_p", "alpha = 1e-200", "finite number in (0, inf) 1/s")),
    ("descent-K_bl", lambda: DescentControllerParams(eta_bl=1e-320),
     ("DescentControllerParams.K_bl", "eta_bl =", "finite number in (0, inf) N m s/rad")),
    ("landing-c_L", lambda: LandingControllerParams(T_d=1e-310, eta_L=1e-10),
     ("LandingControllerParams.c_L", "T_d = 1e-310", "finite number in (0, inf) 1/s")),
    ("ffpid-zero-tracking-time", lambda: FfPidParams(rule="manual", ki=100.0),
     ("FfPidParams.kp = 0.0", "(0, inf) N m s/rad", "anti_windup = 'none'")),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in DERIVED],
                         ids=[c[0] for c in DERIVED])
def test_derived_divisors_are_checked(make, fragments):
    _raises(make, ValueError, *fragments)


def test_J_L_zero_via_set_fails_before_anything_runs():
    overrides = ["rig.J_m=0", "rig.J_r=0", "rig.m_c=0", "rig.m_p=0"]
    _raises(lambda: resolve_run("landing-moon", overrides=overrides), ValueError,
            "RigParams.J_L", "(0, inf) kg m^2")


def test_one_inertia_zero_is_fine():
    assert RigParams(J_m=0.0).J_L > 0
    assert RigParams(m_c=0.0, m_p=0.0).J_L > 0


# --------------------------------------------------------------------------------------
# 4. Simulator config.

SIMULATOR = [
    ("max-step-inf", lambda: _config(max_step_size=math.inf),
     ("Scenario.simulator_config.max_step_size = inf", "finite number in (0, inf) s")),
    ("max-step-zero", lambda: _config(max_step_size=0.0),
     ("Scenario.simulator_config.max_step_size = 0.0", "(0, inf) s")),
    ("max-step-nan", lambda: _config(max_step_size=math.nan),
     ("Scenario.simulator_config.max_step_size = nan", "(0, inf) s")),
    ("accuracy-inf", lambda: _config(accuracy=math.inf),
     ("Scenario.simulator_config.accuracy = inf", "(0, 1]")),
    ("accuracy-above-one", lambda: _config(accuracy=2.0),
     ("Scenario.simulator_config.accuracy = 2.0", "(0, 1]")),
    ("accuracy-zero", lambda: _config(accuracy=0.0),
     ("Scenario.simulator_config.accuracy = 0.0", "(0, 1]")),
    ("start-time-positive", lambda: _config(start_time=0.5),
     ("Scenario.simulator_config.start_time = 0.5", "[0, 0] s")),
    ("start-time-negative", lambda: _config(start_time=-1.0),
     ("Scenario.simulator_config.start_time = -1.0", "[0, 0] s")),
    ("realtime-rate-negative", lambda: _config(target_realtime_rate=-1.0),
     ("Scenario.simulator_config.target_realtime_rate = -1.0", "[0, inf)")),
    ("realtime-rate-inf", lambda: _config(target_realtime_rate=math.inf),
     ("Scenario.simulator_config.target_realtime_rate = inf", "finite number in [0, inf)")),
    ("replace-path-max-step-inf",
     lambda: replace_path(Scenario(), "simulator_config.max_step_size", math.inf),
     ("Scenario.simulator_config.max_step_size = inf", "(0, inf) s")),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in SIMULATOR],
                         ids=[c[0] for c in SIMULATOR])
def test_simulator_config_is_checked(make, fragments):
    _raises(make, ValueError, *fragments)


def test_good_simulator_configs_still_pass():
    Scenario()
    _config(integration_scheme="radau3", max_step_size=5e-4, accuracy=1.0,
            target_realtime_rate=1.0)


# --------------------------------------------------------------------------------------
# 5. Seeds: integers in [0, 2^32 - 1].

SEEDS = [
    ("noise-seed-2^32", lambda: SensorParams(noise_seed=2**32),
     ("SensorParams.noise_seed = 4294967296", "[0, 4294967295]")),
    ("noise-seed-negative", lambda: SensorParams(noise_seed=-1),
     ("SensorParams.noise_seed = -1", "[0, 4294967295]")),
    ("noise-seed-fractional", lambda: SensorParams(noise_seed=1.5),
     ("SensorParams.noise_seed = 1.5", "an integer in [0, 4294967295]")),
    ("irregular-seed-2^32", lambda: DisturbanceParams(irregular_seed=2**32),
     ("DisturbanceParams.irregular_seed = 4294967296", "[0, 4294967295]")),
    ("irregular-seed-float-huge", lambda: DisturbanceParams(irregular_seed=1e12),
     ("DisturbanceParams.irregular_seed = 1000000000000", "[0, 4294967295]")),
    ("irregular-seed-str", lambda: DisturbanceParams(irregular_seed="7"),
     ("DisturbanceParams.irregular_seed = '7'", "an integer in [0, 4294967295]")),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in SEEDS],
                         ids=[c[0] for c in SEEDS])
def test_seeds_are_32_bit_integers(make, fragments):
    _raises(make, ValueError, *fragments)


def test_seed_bounds_are_accepted():
    assert SensorParams(noise_seed=SEED_MAX).noise_seed == 4294967295
    seed = DisturbanceParams(irregular_seed=3.0).irregular_seed
    assert seed == 3 and type(seed) is int
    seed = SensorParams(noise_seed=np.uint32(SEED_MAX)).noise_seed
    assert seed == SEED_MAX and type(seed) is int


# --------------------------------------------------------------------------------------
# 6. --set and YAML: the dotted key named, the value, what is allowed.

SETS = [
    ("overflow", "sensors.omega_noise_std=1e400",
     ("params.sensors.omega_noise_std", "expected a finite float")),
    ("nan", "sensors.omega_noise_std=nan",
     ("params.sensors.omega_noise_std = 'nan'", "expected a finite float")),
    ("inf", "sensors.omega_noise_std=inf",
     ("params.sensors.omega_noise_std = 'inf'", "expected a finite float")),
    ("yaml-inf", "rig.m_l=.inf", ("params.rig.m_l = inf", "expected a finite float")),
    ("word", "rig.m_l=forty", ("params.rig.m_l = 'forty'", "wrong type: expected float")),
    ("hex-float", "rig.m_l=0x1p-3", ("params.rig.m_l = '0x1p-3'", "expected float")),
    ("two-dots", "rig.m_l=1.5.2", ("params.rig.m_l = '1.5.2'", "expected float")),
    ("fractional-seed", "sensors.noise_seed=1.5",
     ("params.sensors.noise_seed = 1.5", "expected an int")),
    ("seed-too-big", "sensors.noise_seed=4294967296",
     ("SensorParams.noise_seed = 4294967296", "[0, 4294967295]")),
    ("max-step-yaml-inf", "simulator_config.max_step_size=.inf",
     ("scenario.simulator_config.max_step_size = inf", "expected a finite float")),
    ("accuracy-word", "simulator_config.accuracy=abc",
     ("scenario.simulator_config.accuracy = 'abc'", "expected float")),
    ("start-time", "simulator_config.start_time=1e-3",
     ("Scenario.simulator_config.start_time", "[0, 0] s")),
    ("rig-null", "rig=null", ("params.rig = null", "a mapping of RigParams fields")),
    ("config-null", "simulator_config=null",
     ("scenario.simulator_config = null", "a mapping of SimulatorConfig fields")),
    ("config-scalar", "simulator_config=3",
     ("scenario.simulator_config must be a mapping", "got 3")),
    ("int-for-bool", "rig.include_cable_weight=1",
     ("params.rig.include_cable_weight = 1", "expected bool")),
]


@pytest.mark.parametrize("assignment, fragments", [c[1:] for c in SETS],
                         ids=[c[0] for c in SETS])
def test_bad_set_values_name_the_key(assignment, fragments):
    _raises(lambda: resolve_run("descent-moon", overrides=[assignment]), ValueError,
            *fragments)


def test_negative_exponent_number_gets_a_range_message_not_a_type_message():
    text = _raises(
        lambda: resolve_run("descent-moon", overrides=["sensors.omega_noise_std=-2.5E-3"]),
        ValueError, "SensorParams.omega_noise_std = -0.0025", "[0, inf) rad/s")
    assert "wrong type" not in text


def test_yaml_text_non_finite_string_is_refused():
    _raises(lambda: load_yaml(SgoParams, data="sensors: {omega_noise_std: 1e400}\n"),
            ValueError, "sensors.omega_noise_std = '1e400'", "expected a finite float")


# --------------------------------------------------------------------------------------
# Positive: numpy scalars and other reals are stored as the declared Python type.

@pytest.mark.parametrize("value", [np.float64(50), np.float32(50), np.int64(50), np.int32(50),
                                   50, 50.0, Fraction(100, 2)],
                         ids=["float64", "float32", "int64", "int32", "int", "float",
                              "Fraction"])
def test_real_numbers_are_stored_as_python_float(value):
    rig = RigParams(m_l=value)
    assert type(rig.m_l) is float and rig.m_l == 50.0


@pytest.mark.parametrize("value", [np.int64(30), np.int8(30), np.float64(30.0), 30.0, 30],
                         ids=["int64", "int8", "float64-integral", "float-integral", "int"])
def test_integral_numbers_are_stored_as_python_int(value):
    mpc = OfMpcParams(horizon=value)
    assert type(mpc.horizon) is int and mpc.horizon == 30


def test_numpy_bool_and_str_are_stored_as_python_types():
    assert type(RigParams(include_cable_weight=np.bool_(True)).include_cable_weight) is bool
    assert type(ObserverParams(gain_form=np.str_("tangent")).gain_form) is str


def test_numpy_params_dump_typed_yaml_and_round_trip():
    params = SgoParams(rig=RigParams(m_l=np.float32(50), n=np.int64(4)),
                       ofmpc=OfMpcParams(horizon=np.int64(25)),
                       sensors=SensorParams(noise_seed=np.int64(7)))
    text = dump_yaml(params)
    assert "m_l: 50.0" in text and "horizon: 25" in text and "noise_seed: 7" in text
    assert load_yaml(SgoParams, data=text) == params


def test_replace_converts_too():
    rig = dataclasses.replace(RigParams(), m_l=np.float64(60))
    assert type(rig.m_l) is float
    params = replace_path(SgoParams(), "rig.n", np.int64(5))
    assert type(params.rig.n) is float and params.rig.n == 5.0


def test_every_scenario_default_still_resolves():
    for name in SCENARIOS:
        resolve_run(name)


# --------------------------------------------------------------------------------------
# Positive: --set number spellings (YAML 1.1 reads several of them as strings).

@pytest.mark.parametrize("text", ["1e-5", "1.0e-5", "1E-5", "1e-05", "1e300", "+1e300",
                                  "1E+3", ".5e2", "2.5e-3", "0.0001", "3", "0"])
def test_set_number_spellings_are_accepted(text):
    config = resolve_run("descent-moon", overrides=[f"sensors.omega_noise_std={text}"])
    value = config.params.sensors.omega_noise_std
    assert type(value) is float and value == float(text)


def test_set_number_spellings_in_simulator_config_and_seeds():
    config = resolve_run("descent-moon", overrides=["simulator_config.max_step_size=1e-5",
                                                    "simulator_config.accuracy=1E-8",
                                                    "sensors.noise_seed=3.0",
                                                    "disturbance.irregular_seed=4294967295"])
    cfg = config.scenario.simulator_config
    assert cfg.max_step_size == 1e-5 and cfg.accuracy == 1e-8
    assert config.params.sensors.noise_seed == 3
    assert type(config.params.sensors.noise_seed) is int
    assert config.scenario.disturbance.irregular_seed == SEED_MAX


def test_yaml_text_number_strings_are_accepted():
    params = load_yaml(SgoParams, data="sensors: {omega_noise_std: 1e-5}\n"
                                       "rig: {m_l: 5E+1}\n")
    assert params.sensors.omega_noise_std == 1e-5 and params.rig.m_l == 50.0
    assert type(params.rig.m_l) is float


def test_limits_relation_still_checked():
    _raises(lambda: ActuatorLimits(tau_min=10.0, tau_max=5.0), ValueError,
            "ActuatorLimits.tau_max = 5.0", "(10, inf) N m")
