"""Parameters: defaults of docs/model.md section 10, derived quantities, validation, YAML."""

import dataclasses
import math

import pytest
from pydrake.systems.analysis import SimulatorConfig

from sgo_drake.params import (ActuatorLimits, DescentControllerParams, DisturbanceParams,
                              ObserverParams, PamParams, RigParams, Scenario, SgoParams,
                              dump_yaml, load_yaml, operating_point, parameter_table,
                              replace_path)


def test_derived_inertias_match_the_documented_defaults():
    rig = RigParams()
    assert rig.M == 45.0
    assert rig.J == pytest.approx(0.5057, abs=1e-4)
    assert rig.J_L == pytest.approx(0.2177, abs=1e-4)
    # J = J_L + M r R by construction (eq. 7 vs eq. 8)
    assert rig.J - rig.J_L == pytest.approx(rig.M * rig.r * rig.R, rel=1e-12)


@pytest.mark.parametrize("target, u0, K_a, K_b, F_s", [
    ("moon", 3.573, 16.3e3, 593.0, 367.5),
    ("mars", 3.091, 14.7e3, 540.0, 273.42),
])
def test_operating_point_matches_the_documented_table(target, u0, K_a, K_b, F_s):
    op = operating_point(SgoParams(), Scenario(target=target).a_r)
    assert op.F_s == pytest.approx(F_s, rel=1e-9)
    assert op.u0 == pytest.approx(u0, abs=5e-4)
    assert op.K_a == pytest.approx(K_a, rel=5e-3)
    assert op.K_b == pytest.approx(K_b, abs=0.5)
    assert op.K_c == pytest.approx(195.1, abs=0.05)


def test_gravity_targets():
    assert Scenario(target="moon").a_r == pytest.approx(9.8 / 6)
    assert Scenario(target="mars").a_r == pytest.approx(0.38 * 9.8)


def test_observer_and_controller_gains():
    assert ObserverParams().gain == pytest.approx(math.pi / (2 * 0.5 * 0.02) * (2.5 + 0.4))
    assert DescentControllerParams().c_p == pytest.approx(math.pi / (0.5 * 0.05 * 0.9))


@pytest.mark.parametrize("cls, field_name, value", [
    (RigParams, "m_l", -1.0),
    (RigParams, "m_l", 0.0),
    (RigParams, "J_m", -1e-3),
    (RigParams, "R", 0.0),
    (ObserverParams, "delta_o", 1.0),
    (ObserverParams, "delta_o", 0.0),
    (ObserverParams, "T_o", 0.0),
    (DescentControllerParams, "delta", 1.5),
    (DescentControllerParams, "T_p", -0.05),
    (DescentControllerParams, "law", "fast"),
    (PamParams, "x_p0", 0.5),
    (ActuatorLimits, "u_max", -1.0),
    (DisturbanceParams, "kind", "d3"),
    (Scenario, "target", "venus"),
    (RigParams, "m_l", float("nan")),
])
def test_invalid_values_raise_with_field_name(cls, field_name, value):
    with pytest.raises(ValueError) as err:
        cls(**{field_name: value})
    text = str(err.value)
    assert f"{cls.__name__}.{field_name}" in text
    assert repr(value) in text or str(value) in text
    assert "allowed" in text


def test_limits_must_be_ordered():
    with pytest.raises(ValueError, match="ActuatorLimits.tau_max"):
        ActuatorLimits(tau_min=10.0, tau_max=5.0)


def test_operating_point_outside_pressure_limits_raises():
    params = SgoParams(limits=ActuatorLimits(u_max=3.0))
    with pytest.raises(ValueError, match=r"u0 = 3.573 bar.*\[0, 3\] bar"):
        operating_point(params, Scenario(target="moon").a_r)
    # Mars needs 3.09 bar: also outside 3 bar
    with pytest.raises(ValueError, match="u_max"):
        operating_point(params, Scenario(target="mars").a_r)


def test_operating_point_rejects_impossible_gravity():
    with pytest.raises(ValueError, match="a_r"):
        operating_point(SgoParams(), 12.0)


def test_yaml_round_trip_is_exact():
    params = SgoParams(rig=RigParams(m_l=50.0), observer=ObserverParams(gain_form="tangent"))
    again = load_yaml(SgoParams, data=dump_yaml(params))
    assert again == params
    scenario = Scenario(target="mars", simulator_config=SimulatorConfig(
        integration_scheme="radau3", accuracy=1e-7, max_step_size=5e-4))
    again = load_yaml(Scenario, data=dump_yaml(scenario))
    assert again == scenario
    assert again.simulator_config.integration_scheme == "radau3"


def test_yaml_partial_keeps_defaults():
    params = load_yaml(SgoParams, data="rig: {m_l: 40}\n")
    assert params.rig.m_l == 40.0 and isinstance(params.rig.m_l, float)
    assert params.pam == PamParams()


@pytest.mark.parametrize("text, named", [
    ("rig: {m_ll: 40}", "rig.m_ll"),
    ("rigg: {m_l: 40}", "rigg"),
    ("rig: {m_l: -40}", "RigParams.m_l"),
    ("rig: {m_l: forty}", "rig.m_l"),
    ("observer: {gain_form: 3}", "observer.gain_form"),
])
def test_yaml_errors_name_the_field(text, named):
    with pytest.raises(ValueError, match=named.replace(".", r"\.")):
        load_yaml(SgoParams, data=text)


def test_yaml_unknown_simulator_key():
    with pytest.raises(ValueError, match=r"simulator_config\.acuracy"):
        load_yaml(Scenario, data="simulator_config: {acuracy: 1.0e-6}")


def test_replace_path_sets_nested_and_validates():
    s = replace_path(SgoParams(), "descent.k", 10.0)
    assert s.descent.k == 10.0
    with pytest.raises(ValueError, match="valid keys"):
        replace_path(SgoParams(), "descent.kk", 1.0)
    with pytest.raises(ValueError, match="DescentControllerParams.k"):
        replace_path(SgoParams(), "descent.k", -1.0)
    sc = replace_path(Scenario(), "simulator_config.accuracy", 1e-8)
    assert sc.simulator_config.accuracy == 1e-8


def test_every_field_documents_unit_and_source():
    rows = parameter_table(SgoParams()) + parameter_table(Scenario())
    assert len(rows) > 60
    for row in rows:
        assert row["source"], row["key"]
        assert row["doc"], row["key"]


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RigParams().m_l = 3.0


def test_equal_scenarios_hash_equal_and_unequal_ones_differ():
    from sgo_drake.params import Scenario

    a, b = Scenario(), Scenario()
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    c = Scenario(t_final=0.7)
    assert c != a and len({a, c}) == 2


def test_yaml_converts_scalars_as_the_fields_store_them_and_builds_frozen_validated_objects():
    """One converter, no mutable copies: number strings and ints become floats, integral
    floats ints, a SimulatorConfig field changes only what is named, and the frozen
    dataclasses are built again (validated, not mutated)."""
    base = Scenario(target="mars")
    text = ("h: 2\nt_final: '1e-01'\ndisturbance: {irregular_seed: 3.0}\n"
            "simulator_config: {max_step_size: 1e-4}\n")
    got = load_yaml(Scenario, data=text, defaults=base)
    assert got.h == 2.0 and isinstance(got.h, float)
    assert got.t_final == 0.1
    assert got.disturbance.irregular_seed == 3 and isinstance(got.disturbance.irregular_seed, int)
    assert got.simulator_config.max_step_size == 1e-4
    assert got.simulator_config.accuracy == base.simulator_config.accuracy
    assert got.target == "mars" and base.h == Scenario().h  # the defaults object untouched
    assert base.simulator_config.max_step_size == Scenario().simulator_config.max_step_size
    assert type(got) is Scenario and type(got.disturbance).__name__ == "DisturbanceParams"
    with pytest.raises(ValueError, match=r"Scenario\.simulator_config\.max_step_size = -1\.0"):
        load_yaml(Scenario, data="simulator_config: {max_step_size: -1}")
