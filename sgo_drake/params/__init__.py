"""Typed, validated parameters of the SGO rig and its controllers.

Every default is in the table of ``docs/model.md`` section 10; each field carries its unit and
source in ``dataclasses.field(metadata=...)`` (see :func:`parameter_table`). Derived
quantities (J, J_L, M, F_s, u0, K_a, K_b, K_c) are computed by properties and
:func:`operating_point`, never typed in.

All parameter classes are frozen dataclasses validated in ``__post_init__``: a bad value
raises ``ValueError`` naming the field, the value and the allowed range. YAML in and out
(:func:`load_yaml`, :func:`dump_yaml`) is one small converter between these dataclasses and
plain YAML data: the text is bounded and parsed, every key and scalar checked against the
field types, then the frozen dataclasses are built again (so their validation runs).
"""

from sgo_drake.params.controllers import (FFPID_GAIN_RULES, LANDING_MPC_OBSERVERS,
                                          LANDING_PID_RULES, MPC_OBSERVERS, MPC_SOLVERS,
                                          DescentControllerParams, FfPidParams,
                                          LandingControllerParams, LandingFfPidParams,
                                          LandingOfMpcParams, ObserverParams, OfMpcParams,
                                          SensorParams, SgoParams, Specs)
from sgo_drake.params.fields import ParameterTypeError, check_choice, range_text, short_repr
from sgo_drake.params.rig import (G_EARTH, GRAVITY_TARGETS, SEED_MAX, ActuatorLimits,
                                  PamParams, RigParams, SupportParams)
from sgo_drake.params.scenario import (INTEGRATION_SCHEMES, SCENARIO_STARTS, DisturbanceParams,
                                       OperatingPoint, Scenario, operating_point)
from sgo_drake.params.simulator import copy_simulator_config, simulator_config_fields
from sgo_drake.params.yaml_io import (MAX_YAML_BYTES, MAX_YAML_DEPTH, MAX_YAML_EVENTS,
                                      YamlInputError, check_yaml_text, dump_yaml, load_yaml,
                                      parameter_table, parse_yaml, read_yaml_text, replace_path,
                                      save_yaml)

__all__ = ["FFPID_GAIN_RULES", "GRAVITY_TARGETS", "G_EARTH", "INTEGRATION_SCHEMES",
           "LANDING_MPC_OBSERVERS", "LANDING_PID_RULES", "MAX_YAML_BYTES", "MAX_YAML_DEPTH",
           "MAX_YAML_EVENTS", "MPC_OBSERVERS", "MPC_SOLVERS", "SCENARIO_STARTS", "SEED_MAX",
           "ActuatorLimits", "DescentControllerParams", "DisturbanceParams", "FfPidParams",
           "LandingControllerParams", "LandingFfPidParams", "LandingOfMpcParams",
           "ObserverParams", "OfMpcParams", "OperatingPoint", "PamParams",
           "ParameterTypeError", "RigParams", "Scenario", "SensorParams", "SgoParams", "Specs",
           "SupportParams", "YamlInputError", "check_choice", "check_yaml_text",
           "copy_simulator_config", "dump_yaml", "load_yaml", "operating_point",
           "parameter_table", "parse_yaml", "range_text", "read_yaml_text", "replace_path",
           "save_yaml", "short_repr", "simulator_config_fields"]
