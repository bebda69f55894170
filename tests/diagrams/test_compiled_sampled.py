"""The compiled backend's sampled laws: a Python law whose only event is one periodic
discrete update (the sampled PdT observer) runs in C++ as a ZeroOrderHold fed by its own
update law, and samples exactly as the Python system does."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import ZeroOrderHold

from sgo_drake.analysis.simulate import simulate
from sgo_drake.diagrams.compiled import compile_loop
from sgo_drake.diagrams.compiled.sampled import sampled_law_check, sampled_law_copy
from sgo_drake.params import ObserverParams, RigParams
from sgo_drake.scenarios import build, resolve_run
from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController
from sgo_drake.systems.pdt_observer import PdTDisturbanceObserver


@pytest.mark.parametrize("form", ["descent", "load_cell"])
def test_the_copy_gives_the_python_observers_samples(form):
    period = 1e-3
    python = PdTDisturbanceObserver(RigParams(), ObserverParams(), form=form,
                                    sample_period=period)
    assert sampled_law_check(python) is None
    copy = sampled_law_copy(python)
    assert [copy.get_input_port(i).get_name() for i in range(copy.num_input_ports())] == \
        [python.get_input_port(i).get_name() for i in range(python.num_input_ports())]
    assert [copy.get_output_port(j).get_name() for j in range(copy.num_output_ports())] == \
        [python.get_output_port(j).get_name() for j in range(python.num_output_ports())]
    holds = [s for s in copy.GetSystems() if isinstance(s, ZeroOrderHold)]
    assert len(holds) == 1 and holds[0].period() == period
    samples = {}
    for name, system in (("python", python), ("copy", copy)):
        context = system.CreateDefaultContext()
        context.SetDiscreteState(0, [0.4])
        for i, value in enumerate([-10.0, -2.0, 30.0, 370.0][:system.num_input_ports()]):
            system.get_input_port(i).FixValue(context, [value])
        simulator = Simulator(system, context)
        samples[name] = []
        for k in range(1, 8):
            simulator.AdvanceTo((k + 0.5) * period)  # between samples: the held value
            samples[name].append([system.get_output_port(j).Eval(context)[0]
                                  for j in range(system.num_output_ports())])
    np.testing.assert_allclose(samples["copy"], samples["python"], rtol=1e-13, atol=1e-13)
    assert len({round(row[0], 12) for row in samples["python"]}) == 7  # it moved each sample


def test_a_sampled_loop_runs_its_observer_in_cpp_with_the_python_trajectory():
    loop = build(resolve_run("buffer-test-moon", controller="pdtrc"), cache=False)
    assert loop.params.sensors.sample_period > 0
    compiled = compile_loop(loop)
    assert compiled.sampled == ["landing_observer"] and compiled.kept == {}
    compiled_run, python_run = simulate(loop), simulate(loop, backend="python")
    assert compiled_run.info["python_systems"] == {}
    assert compiled_run.info["integrator_steps"] == python_run.info["integrator_steps"]
    for name in ("F_p", "x2", "d_hat", "tau", "u_command"):
        scale = np.ptp(python_run[name]) or 1.0
        assert np.max(np.abs(compiled_run[name] - python_run[name])) <= 1e-9 * scale, name


def test_only_a_declared_sampled_law_is_copied():
    continuous = PdTDisturbanceObserver(RigParams(), ObserverParams())
    assert "sampled_law" in sampled_law_check(continuous)
    mpc = OutputFeedbackMpcController(RigParams())
    assert "sampled_law" in sampled_law_check(mpc)  # a QP per period: it stays Python


def test_drake_discrete_symbolic_vector_system_aborts_in_a_continuous_diagram():
    """Why the sampled copy is a ZeroOrderHold and stateless laws, not one discrete
    SymbolicVectorSystem: shown on the installed Drake in a subprocess. When this test
    fails, the discrete SymbolicVectorSystem can replace them (``sampled.py``)."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent("""
        from pydrake.symbolic import Variable
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import Integrator, SymbolicVectorSystem
        x = Variable("x")
        builder = DiagramBuilder()
        law = builder.AddSystem(SymbolicVectorSystem(state=[x], dynamics=[0.5 * x],
                                                     output=[x], time_period=0.1))
        integrator = builder.AddSystem(Integrator(1))
        builder.Connect(law.get_output_port(), integrator.get_input_port())
        diagram = builder.Build()
        diagram.EvalTimeDerivatives(diagram.CreateDefaultContext())
        print("no abort")
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode != 0 and "no abort" not in run.stdout
    assert "time_period_ == 0.0" in run.stderr
