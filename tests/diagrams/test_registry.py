"""Controllers as typed configs: the kinds, the name-or-config resolution, one dispatch."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from pydrake.systems.primitives import ConstantVectorSource

from sgo_drake.analysis.simulate import simulate
from sgo_drake.diagrams.controllers import (CONTROLLERS, DESCENT_CONTROLLERS,
                                            LANDING_CONTROLLERS, ControllerConfig,
                                            ControllerPorts, add_controller, controller_config)
from sgo_drake.diagrams.baseline_controllers import DescentFfPid, DescentOfMpc
from sgo_drake.diagrams.controllers import DescentPdtrc
from sgo_drake.diagrams.descent import build_descent
from sgo_drake.diagrams.landing import build_landing
from sgo_drake.diagrams.landing_controllers import LandingFfPid, LandingOfMpc, LandingPdtrc
from sgo_drake.diagrams.mission import build_mission
from sgo_drake.params import Scenario, SgoParams

BUILT_IN = {("descent", "pdtrc"): DescentPdtrc, ("descent", "ffpid"): DescentFfPid,
            ("descent", "ofmpc"): DescentOfMpc, ("landing", "pdtrc"): LandingPdtrc,
            ("landing", "ffpid"): LandingFfPid, ("landing", "ofmpc"): LandingOfMpc}


@pytest.fixture
def declared():
    """Names declared by a test, dropped from the registries afterwards."""
    names = []
    yield names
    for phase, name in names:
        CONTROLLERS[phase].pop(name, None)


def test_every_built_in_kind_is_a_frozen_dataclass_registered_under_its_phase_and_name():
    assert set(DESCENT_CONTROLLERS) == {"pdtrc", "ffpid", "ofmpc"}
    assert set(LANDING_CONTROLLERS) == {"pdtrc", "ffpid", "ofmpc"}
    for (phase, name), kind in BUILT_IN.items():
        assert CONTROLLERS[phase][name] is kind
        assert (kind.phase, kind.name) == (phase, name)
        config = kind()
        assert dataclasses.is_dataclass(config) and hash(config) == hash(kind())
        with pytest.raises(dataclasses.FrozenInstanceError):
            config.extra = 1
    assert [f.name for f in dataclasses.fields(LandingPdtrc)] == ["pam_law"]
    assert LandingPdtrc.shares_observer and DescentPdtrc.shares_observer
    assert not (LandingFfPid.shares_observer or DescentOfMpc.shares_observer)


def test_a_name_resolves_to_its_kind_with_the_options_it_has():
    assert controller_config("descent", "ffpid") == DescentFfPid()
    assert controller_config("landing", "pdtrc") == LandingPdtrc(pam_law="pdt")
    assert controller_config("landing", "pdtrc", pam_law="constant") == LandingPdtrc("constant")
    assert controller_config("landing", "ffpid", pam_law=None) == LandingFfPid()
    config = LandingPdtrc(pam_law="force_tracking")
    assert controller_config("landing", config) is config


@pytest.mark.parametrize("call, words", [
    (lambda: controller_config("descent", "lqr"), ("controller = 'lqr'", "ffpid, ofmpc, pdtrc")),
    (lambda: controller_config("landing", "ffpid", pam_law="constant"),
     ("pam_law = 'constant' is invalid for controller 'ffpid'", "option of pdtrc only")),
    (lambda: controller_config("descent", LandingPdtrc()), ("landing controller", "descent")),
    (lambda: controller_config("landing", LandingPdtrc(), pam_law="constant"),
     ("pam_law = 'constant' given beside the config", "set it in the config")),
    (lambda: LandingPdtrc(pam_law="bang"), ("pam_law = 'bang'", "pdt, force_tracking, constant")),
    (lambda: build_landing(SgoParams(), Scenario(), LandingPdtrc(), pam_law="constant"),
     ("pam_law = 'constant' given beside the config",)),
])
def test_bad_choices_are_refused_naming_the_field_the_value_and_the_allowed(call, words):
    with pytest.raises(ValueError) as err:
        call()
    for word in words:
        assert word in str(err.value)


def test_a_config_builds_the_same_loop_as_its_name_and_the_loop_records_it():
    params, scenario = SgoParams(), Scenario(t_final=0.02)
    by_name = build_landing(params, scenario, "pdtrc", pam_law="force_tracking")
    by_config = build_landing(params, scenario, LandingPdtrc(pam_law="force_tracking"))
    assert by_config.controller == by_name.controller == "pdtrc"
    assert by_config.diagram.get_name() == by_name.diagram.get_name()
    assert by_config.signal_names == by_name.signal_names
    assert ([s.get_name() for s in by_config.diagram.GetSystems()]
            == [s.get_name() for s in by_name.diagram.GetSystems()])
    assert by_config.controllers == by_name.controllers == {
        "landing": LandingPdtrc("force_tracking")}
    a, b = simulate(by_name), simulate(by_config)
    np.testing.assert_array_equal(a["u_command"], b["u_command"])
    rebuilt = by_config.rebuild()
    assert rebuilt.controllers == by_config.controllers
    mission = build_mission(params, Scenario(t_final=0.02), "ffpid")
    assert mission.controllers == {"descent": DescentFfPid(), "landing": LandingFfPid()}


def test_a_declared_kind_with_an_option_runs_that_option(declared):
    @dataclasses.dataclass(frozen=True)
    class ConstantTorque(ControllerConfig, phase="descent", name="test_constant_torque"):
        torque: float = 1.0

        def add(self, ci):
            source = ci.builder.AddSystem(ConstantVectorSource([self.torque]))
            return ControllerPorts(tau_command=source.get_output_port())

    declared.append(("descent", "test_constant_torque"))
    assert DESCENT_CONTROLLERS["test_constant_torque"] is ConstantTorque
    loop = build_descent(SgoParams(), Scenario(t_final=0.01), ConstantTorque(torque=40.0))
    assert loop.controller == "test_constant_torque"
    result = simulate(loop, backend="python")
    assert np.all(result["tau"] == 40.0) and np.all(result["tau_command"] == 40.0)
    with pytest.raises(ValueError, match="already registered"):
        class Again(ControllerConfig, phase="descent", name="test_constant_torque"):
            pass
    with pytest.raises(ValueError, match="phase = 'orbit'"):
        class Orbit(ControllerConfig, phase="orbit", name="test_orbit"):
            pass


@pytest.mark.parametrize("ports, phase, words", [
    (lambda src: ControllerPorts(tau_command=src), "landing", "needs pressure_command"),
    (lambda src: ControllerPorts(tau_command=src, pressure_command=src), "descent",
     "takes no pressure_command"),
    (lambda src: ControllerPorts(tau_command=src, feeds={"omega": []}), "descent",
     "feeds omega are invalid: allowed values are tau_applied, pressure_applied, phase"),
    (lambda src: ControllerPorts(tau_command=None), "descent", "gave no tau_command"),
])
def test_add_controller_refuses_ports_that_the_phase_cannot_wire(declared, ports, phase, words):
    name = f"test_bad_ports_{phase}"

    class BadPorts(ControllerConfig, phase=phase, name=name):
        def add(self, ci):
            return ports(ci.builder.AddSystem(ConstantVectorSource([0.0])).get_output_port())

    declared.append((phase, name))
    build = build_descent if phase == "descent" else build_landing
    with pytest.raises(ValueError) as err:
        build(SgoParams(), Scenario(t_final=0.01), name)
    assert f"{phase} controller {name!r}" in str(err.value) and words in str(err.value)


def test_add_controller_refuses_an_add_that_returns_something_else(declared):
    class NoPorts(ControllerConfig, phase="descent", name="test_no_ports"):
        def add(self, ci):
            return {"tau_command": None}

    declared.append(("descent", "test_no_ports"))
    with pytest.raises(TypeError, match="returned dict, not ControllerPorts"):
        add_controller(NoPorts(), None)


def test_the_registry_module_imports_alone_and_the_catalog_declares_every_kind():
    """No import cycle: ``registry`` needs no controller module; ``controllers`` brings all."""
    code = ("import sgo_drake.diagrams.registry as r; print(sorted(r.DESCENT_CONTROLLERS)); "
            "import sgo_drake.diagrams.controllers as c; print(sorted(c.DESCENT_CONTROLLERS), "
            "sorted(c.LANDING_CONTROLLERS))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.splitlines()
    assert out == ["[]", "['ffpid', 'ofmpc', 'pdtrc'] ['ffpid', 'ofmpc', 'pdtrc']"]
