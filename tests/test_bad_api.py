"""Python-API guards: every bad argument to a system or a builder gets one clear line.

A wrong params object (None, a dict, the wrong dataclass, arguments swapped) raises
ParameterTypeError (a TypeError, and a ValueError for the CLI) naming the class or function,
the argument, the type received and the type expected, before any AttributeError deep
inside. A bad choice string raises ValueError naming the argument and the allowed values. A
``sensors.sample_period`` past the sampled observer's stability bound is refused at build
time. The checks must not break scalar conversion (``_construct_copy``).
"""

import math

import pytest
from helpers import as_scalar_type, raises_one_line
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from sgo_drake.analysis.metrics import descent_metrics
from sgo_drake.analysis.simulate import simulate
from sgo_drake.diagrams.descent import build_descent
from sgo_drake.diagrams.landing import build_landing, landing_rest_state, touchdown_state
from sgo_drake.diagrams.mission import build_mission
from sgo_drake.diagrams.plant import add_plant, build_plant_diagram, descent_equilibrium
from sgo_drake.params import (DescentControllerParams, DisturbanceParams, FfPidParams,
                              ObserverParams, OfMpcParams, ParameterTypeError, RigParams,
                              Scenario, SensorParams, SgoParams, operating_point)
from sgo_drake.systems.descent_reference import DescentReference
from sgo_drake.systems.disturbances import DrumTorqueDisturbance
from sgo_drake.systems.ff_pid_controller import FeedforwardPidController
from sgo_drake.systems.impedance_motor_controller import ImpedanceMotorController
from sgo_drake.systems.landing_mpc_controller import LandingMpcController
from sgo_drake.systems.landing_pid_controller import LandingPidController
from sgo_drake.systems.landing_support import LandingSupport
from sgo_drake.systems.motor_drum import MotorDrum
from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController
from sgo_drake.systems.pdt_descent_controller import PdTDescentController
from sgo_drake.systems.pdt_landing_pam_controller import (ForceTrackingPamController,
                                                          PdTLandingPamController)
from sgo_drake.systems.pdt_observer import (PdTDisturbanceObserver, linear_gain,
                                            max_sample_period)
from sgo_drake.systems.phase_supervisor import PhaseSupervisor
from sgo_drake.systems.pneumatic_muscle import PneumaticMuscle
from sgo_drake.systems.suspended_load import SuspendedLoad

P = SgoParams()
RIG, OBS, LIM = P.rig, P.observer, P.limits
A_R = RIG.g / 6.0
OP = operating_point(P, A_R)
MOON = Scenario(target="moon")


_raises = raises_one_line


# --------------------------------------------------------------------------------------
# 1. Wrong params objects: TypeError naming owner: argument, the type got, the type expected.

WRONG_PARAMS = [
    # systems
    ("motor-drum-none", lambda: MotorDrum(None),
     ("MotorDrum: rig = None", "expected a RigParams", "got NoneType")),
    ("motor-drum-sgo-params", lambda: MotorDrum(SgoParams()),
     ("MotorDrum: rig = SgoParams(", "expected a RigParams", "got SgoParams")),
    ("motor-drum-dict", lambda: MotorDrum({"m_l": 50.0}, "reduced"),
     ("MotorDrum: rig = {'m_l': 50.0}", "expected a RigParams", "got dict")),
    ("observer-swapped", lambda: PdTDisturbanceObserver(OBS, RIG),
     ("PdTDisturbanceObserver: rig = ObserverParams(", "expected a RigParams",
      "got ObserverParams")),
    ("observer-observer-none", lambda: PdTDisturbanceObserver(RIG, None, "load_cell"),
     ("PdTDisturbanceObserver: observer = None", "expected an ObserverParams")),
    ("descent-reference-sgo", lambda: DescentReference(P, A_R),
     ("DescentReference: rig", "expected a RigParams", "got SgoParams")),
    ("pdtrc-controller-wrong-class", lambda: PdTDescentController(RIG, OBS, LIM),
     ("PdTDescentController: controller", "expected a DescentControllerParams",
      "got ObserverParams")),
    ("pdtrc-limits-dict", lambda: PdTDescentController(RIG, P.descent, {"tau_max": 1.0}),
     ("PdTDescentController: limits", "expected an ActuatorLimits", "got dict")),
    ("ffpid-ffpid-wrong-class", lambda: FeedforwardPidController(RIG, P.descent, OfMpcParams()),
     ("FeedforwardPidController: ffpid", "expected a FfPidParams", "got OfMpcParams")),
    ("ffpid-observer-none",
     lambda: FeedforwardPidController(RIG, P.descent, P.ffpid, None, LIM),
     ("FeedforwardPidController: observer = None", "expected an ObserverParams")),
    ("ofmpc-mpc-wrong-class", lambda: OutputFeedbackMpcController(RIG, FfPidParams()),
     ("OutputFeedbackMpcController: mpc", "expected an OfMpcParams", "got FfPidParams")),
    ("ofmpc-rig-sgo", lambda: OutputFeedbackMpcController(P),
     ("OutputFeedbackMpcController: rig", "expected a RigParams", "got SgoParams")),
    ("impedance-landing-wrong-class",
     lambda: ImpedanceMotorController(RIG, DescentControllerParams()),
     ("ImpedanceMotorController: landing", "expected a LandingControllerParams",
      "got DescentControllerParams")),
    ("support-none", lambda: LandingSupport(None),
     ("LandingSupport: support = None", "expected a SupportParams")),
    ("pam-wrong-class", lambda: PneumaticMuscle(RigParams()),
     ("PneumaticMuscle: pam", "expected a PamParams", "got RigParams")),
    ("load-dict", lambda: SuspendedLoad({}),
     ("SuspendedLoad: rig = {}", "expected a RigParams", "got dict")),
    ("pdt-pam-law-no-operating-point",
     lambda: PdTLandingPamController(RIG, P.landing, P.support, LIM),
     ("PdTLandingPamController: operating_point = None", "expected an OperatingPoint",
      "sgo_drake.params.operating_point")),
    ("force-tracking-pam-none", lambda: ForceTrackingPamController(None, LIM, 300.0),
     ("ForceTrackingPamController: pam = None", "expected a PamParams")),
    ("landing-pid-pid-wrong-class",
     lambda: LandingPidController(RIG, P.landing, P.descent, FfPidParams(), LIM, OP),
     ("LandingPidController: pid", "expected a LandingFfPidParams", "got FfPidParams")),
    ("landing-mpc-mpc-wrong-class",
     lambda: LandingMpcController(RIG, P.support, OfMpcParams(), LIM, OP),
     ("LandingMpcController: mpc", "expected a LandingOfMpcParams", "got OfMpcParams")),
    # builders
    ("build-descent-params-none", lambda: build_descent(None, MOON),
     ("build_descent: params = None", "expected a SgoParams", "got NoneType")),
    ("build-descent-params-rig", lambda: build_descent(RIG, MOON),
     ("build_descent: params = RigParams(", "expected a SgoParams", "got RigParams")),
    ("build-descent-scenario-dict", lambda: build_descent(P, {"target": "moon"}),
     ("build_descent: scenario", "expected a Scenario", "got dict")),
    ("build-descent-swapped", lambda: build_descent(MOON, P),
     ("build_descent: params = Scenario(", "expected a SgoParams", "got Scenario")),
    ("build-descent-nominal-rig", lambda: build_descent(P, MOON, nominal=RIG),
     ("build_descent: nominal", "expected a SgoParams or None", "got RigParams")),
    ("build-landing-scenario-none", lambda: build_landing(P, None),
     ("build_landing: scenario = None", "expected a Scenario")),
    ("build-landing-taps-str", lambda: build_landing(P, MOON, taps="tau"),
     ("build_landing: taps = 'tau'", "expected a Taps or None", "got str")),
    ("build-mission-params-dict", lambda: build_mission({}, MOON),
     ("build_mission: params = {}", "expected a SgoParams", "got dict")),
    ("build-mission-nominal-dict", lambda: build_mission(P, MOON, nominal={"rig": RIG}),
     ("build_mission: nominal", "expected a SgoParams or None", "got dict")),
    ("build-plant-diagram-none", lambda: build_plant_diagram(None),
     ("build_plant_diagram: params = None", "expected a SgoParams")),
    ("add-plant-params-rig", lambda: add_plant(DiagramBuilder(), RIG),
     ("add_plant: params", "expected a SgoParams", "got RigParams")),
    ("add-plant-builder-none", lambda: add_plant(None, P),
     ("add_plant: builder = None", "expected a DiagramBuilder")),
    ("descent-equilibrium-rig", lambda: descent_equilibrium(RIG, A_R, 1.0),
     ("descent_equilibrium: params", "expected a SgoParams", "got RigParams")),
    ("touchdown-state-none", lambda: touchdown_state(None, A_R, 1.0),
     ("touchdown_state: params = None", "expected a SgoParams")),
    ("landing-rest-state-dict", lambda: landing_rest_state({}, A_R),
     ("landing_rest_state: params = {}", "expected a SgoParams")),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in WRONG_PARAMS],
                         ids=[c[0] for c in WRONG_PARAMS])
def test_wrong_params_object_is_a_type_error_naming_the_argument(make, fragments):
    text = _raises(make, ParameterTypeError, *fragments)
    assert " is invalid: expected " in text


def test_wrong_params_error_is_a_type_error_and_a_value_error():
    with pytest.raises(TypeError):
        MotorDrum(None)
    with pytest.raises(ValueError):  # the CLI's except ValueError reports it too
        build_descent(RIG, MOON)


def test_long_values_are_cut_to_one_short_line():
    text = _raises(lambda: MotorDrum(SgoParams()), TypeError, "...")
    assert len(text) < 200


# --------------------------------------------------------------------------------------
# 2. Bad choice strings: ValueError naming the argument and the allowed values.

BAD_CHOICES = [
    ("motor-drum-variant", lambda: MotorDrum(RIG, "rigid"),
     ("variant = 'rigid'", "full, reduced")),
    ("observer-form", lambda: PdTDisturbanceObserver(RIG, OBS, "landing"),
     ("form = 'landing'", "descent, load_cell")),
    ("supervisor-mode", lambda: PhaseSupervisor(mode="auto"),
     ("mode = 'auto'", "witness, input")),
    ("disturbance-kind", lambda: DrumTorqueDisturbance("d3"),
     ("kind = 'd3'", "'none', 'd1', 'd2'")),
    ("descent-law", lambda: DescentControllerParams(law="smooth"),
     ("DescentControllerParams.law = 'smooth'", "boundary_layer")),
    ("add-plant-variant", lambda: add_plant(DiagramBuilder(), P, "half"),
     ("plant = 'half'", "full, reduced")),
    ("build-descent-controller", lambda: build_descent(P, MOON, controller="pid"),
     ("controller = 'pid'", "ffpid, ofmpc, pdtrc")),
    ("build-descent-controller-none", lambda: build_descent(P, MOON, controller=None),
     ("controller = None", "ffpid, ofmpc, pdtrc")),
    ("build-descent-plant", lambda: build_descent(P, MOON, plant="rigid"),
     ("plant = 'rigid'", "full, reduced")),
    ("build-landing-pam-law", lambda: build_landing(P, MOON, pam_law="bang"),
     ("pam_law = 'bang'", "pdt, force_tracking, constant")),
    ("build-landing-plant", lambda: build_landing(P, MOON, plant="reduced"),
     ("plant = 'reduced'", "'full'")),
    ("build-landing-start", lambda: build_landing(P, MOON, start="air"),
     ("start = 'air'", "touchdown, rest")),
    ("build-mission-controller", lambda: build_mission(P, MOON, controller="mpc"),
     ("controller = 'mpc'", "ffpid, ofmpc, pdtrc")),
    ("build-mission-controller-list", lambda: build_mission(P, MOON, controller=["pdtrc"]),
     ("controller = ['pdtrc']", "ffpid, ofmpc, pdtrc")),
    ("build-mission-fixed-phase", lambda: build_mission(P, MOON, fixed_phase="touchdown"),
     ("fixed_phase = 'touchdown'", "descent, landing")),
    ("build-mission-share-observer", lambda: build_mission(P, MOON, share_observer="no"),
     ("share_observer = 'no'", "False, True")),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in BAD_CHOICES],
                         ids=[c[0] for c in BAD_CHOICES])
def test_bad_choice_is_a_value_error_naming_the_allowed_values(make, fragments):
    _raises(make, ValueError, *fragments, "allowed")


# --------------------------------------------------------------------------------------
# 3. The checks leave scalar conversion alone.

CONVERTIBLE = [
    ("motor-drum", lambda: MotorDrum(RIG, "full")),
    ("observer-discrete", lambda: PdTDisturbanceObserver(RIG, OBS, "load_cell", 1e-4)),
    ("descent-reference", lambda: DescentReference(RIG, A_R)),
    ("pdtrc", lambda: PdTDescentController(RIG, P.descent, LIM)),
    ("ffpid", lambda: FeedforwardPidController(RIG, P.descent, P.ffpid, OBS, LIM)),
    ("impedance", lambda: ImpedanceMotorController(RIG, P.landing)),
    ("support", lambda: LandingSupport(P.support)),
    ("pam", lambda: PneumaticMuscle(P.pam)),
    ("load", lambda: SuspendedLoad(RIG)),
    ("pdt-pam-law", lambda: PdTLandingPamController(RIG, P.landing, P.support, LIM, OP)),
    ("force-tracking", lambda: ForceTrackingPamController(P.pam, LIM, OP.F_s)),
    ("landing-pid", lambda: LandingPidController(RIG, P.landing, P.descent, P.landing_ffpid,
                                                 LIM, OP)),
]


@pytest.mark.parametrize("T", [AutoDiffXd, Expression], ids=["autodiff", "symbolic"])
@pytest.mark.parametrize("make", [c[1] for c in CONVERTIBLE], ids=[c[0] for c in CONVERTIBLE])
def test_checked_systems_still_convert_scalar_type(make, T):
    system = make()
    other = as_scalar_type(system, T)
    assert other.num_input_ports() == system.num_input_ports()
    assert other.num_output_ports() == system.num_output_ports()
    other.CreateDefaultContext()


# --------------------------------------------------------------------------------------
# 4. The sampled observer's stability bound: forward Euler of the pole k is stable for h < 2/k.

BOUND = max_sample_period(OBS)
TANGENT = ObserverParams(gain_form="tangent")


def _sampled(h, observer=OBS):
    return SgoParams(observer=observer, sensors=SensorParams(sample_period=h))


def test_bound_is_two_over_the_linear_pole():
    assert BOUND == pytest.approx(2.0 * OBS.eps_o / OBS.gain, rel=1e-12)
    assert BOUND == pytest.approx(2.0 / linear_gain(OBS), rel=1e-12)
    assert BOUND == pytest.approx(1.756e-3, abs=1e-6)
    assert max_sample_period(TANGENT) == pytest.approx(2.037e-3, abs=1e-6)


@pytest.mark.parametrize("build", [
    lambda p: build_descent(p, MOON),
    lambda p: build_descent(p, MOON, plant="full"),
    lambda p: build_landing(p, MOON),
    lambda p: build_mission(p, MOON),
    lambda p: build_mission(p, MOON, share_observer=False),
], ids=["descent", "descent-full", "landing", "mission", "mission-unshared"])
def test_sample_period_past_the_observer_bound_is_refused_at_build_time(build):
    _raises(lambda: build(_sampled(1.01 * BOUND)), ValueError,
            "sensors.sample_period = 0.00177", "must be < 2 / (G/eps_o) = 1.756 ms",
            "for the discretised observer to be stable", "allowed range is [0, 0.001756) s")


def test_tangent_observer_bound_is_its_own():
    build_descent(_sampled(1.9e-3, TANGENT), MOON)  # past the literal bound, below its own
    _raises(lambda: build_descent(_sampled(2.1e-3, TANGENT), MOON), ValueError,
            "sensors.sample_period = 0.0021", "2 / (pi/(2 delta_o T_o) / eps_o^2) = 2.037 ms")


def test_the_bound_follows_the_controllers_nominal_observer():
    # the observer is built from nominal.observer: its bound decides
    build_descent(_sampled(1.9e-3), MOON, nominal=SgoParams(observer=TANGENT))


@pytest.mark.parametrize("controller", ["ffpid", "ofmpc"])
def test_controllers_without_the_pdt_observer_are_not_refused(controller):
    build_descent(_sampled(2.0 * BOUND), MOON, controller=controller)


def test_just_below_the_bound_runs_with_a_bounded_error():
    h = 0.97 * BOUND
    params = _sampled(h)
    scenario = Scenario(target="moon", t_final=0.3, disturbance=DisturbanceParams(kind="d1"))
    result = simulate(build_descent(params, scenario))
    m = descent_metrics(result, params)
    assert m["observer_error_max_after_To"] < 0.04  # the continuous observer's residual set
    assert m["force_error_max_after_Tp"] < 1.0


def _isolated_error(h, observer=OBS, e0=1e-3, steps=200):
    """|d_hat - d_ap| after ``steps`` updates of the observer alone, d_ap = 0, from e0."""
    obs = PdTDisturbanceObserver(RIG, observer, "descent", sample_period=h)
    ctx = obs.CreateDefaultContext()
    obs.GetInputPort("omega").FixValue(ctx, [0.0])
    obs.GetInputPort("omega_dot").FixValue(ctx, [0.0])
    tau_hold = RIG.M * RIG.g * RIG.r + RIG.drum_weight_torque  # makes d_ap = 0
    obs.GetInputPort("tau_applied").FixValue(ctx, [tau_hold])
    assert obs.GetOutputPort("d_ap").Eval(ctx)[0] == pytest.approx(0.0, abs=1e-12)
    obs.set_initial_estimate(ctx, e0)
    Simulator(obs, ctx).AdvanceTo((steps + 0.5) * h)
    return abs(ctx.get_discrete_state_vector().GetAtIndex(0))


def test_isolated_observer_error_decays_below_and_grows_above_the_bound():
    """Below: geometric decay |1 - h k|^n. Above: a small error grows until the saturation
    of e / (|e| + eps_o) holds it in a Nyquist-rate chatter of |e| = h G / 2 - eps_o."""
    assert _isolated_error(0.9 * BOUND) < 1e-15
    assert _isolated_error(0.99 * BOUND) < 1e-4
    for factor in (1.01, 1.1, 1.5):
        h = factor * BOUND
        assert _isolated_error(h) > 1e-3  # grew from e0 = 1e-3 ...
        e = _isolated_error(h, steps=2000)  # ... into the chatter, not to infinity
        assert math.isfinite(e)
        assert e == pytest.approx(h * OBS.gain / 2.0 - OBS.eps_o, rel=0.02)
    assert _isolated_error(0.9 * max_sample_period(TANGENT), TANGENT) < 1e-12
    assert _isolated_error(1.1 * max_sample_period(TANGENT), TANGENT) > 1e-3
