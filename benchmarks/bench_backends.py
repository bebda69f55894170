"""Wall time of one closed loop four ways: Python diagram, compiled diagram, scipy, best Drake.

Run from the repository root::

    python benchmarks/bench_backends.py               # full run (7 repeats, 1-2 minutes)
    python benchmarks/bench_backends.py --quick       # 1 repeat, shorter spans (< 1 min)
    python benchmarks/bench_backends.py --repeats 9

For each loop (``descent-moon pdtrc reduced d2``, ``landing-moon pdtrc full``,
``mission-moon pdtrc full``, ``descent-moon ffpid reduced d2``) and in ONE process:

a. ``python``: ``simulate(closed_loop, backend="python")`` at the scenario's
   SimulatorConfig (runge_kutta3, accuracy 1e-6, max_step 1e-3, error control).
b. ``compiled``: ``simulate(closed_loop, backend="compiled")``, the same config; the compile
   (first call, cached on the ClosedLoop) is reported apart and not in the wall times.
c. ``scipy``: the hand-written loop of ``scipy_loops.py``, ``solve_ivp`` RK45 at
   rtol = atol = 1e-6, no max_step; and, for reference, the same with max_step 1e-3.
d. ``compiled, best``: the compiled diagram with the Drake integrator and max step that ran
   fastest at accuracy 1e-6 among runge_kutta3, runge_kutta5, bogacki_shampine3, radau3 x
   max_step 1e-3, 1e-2, among those at equal accuracy: key metrics within 1e-3 relative of
   the default run's, or at least as close as the default run to a reference run
   (runge_kutta5, accuracy 1e-10); it must beat the scenario's own integrator by 10 % in
   the selection runs, else that one is kept. The selection table says which passed and
   which won.

e. ``floor``: Drake's own cost of a step, for scale: a SymbolicVectorSystem of as many
   states with x' = -x, logged as wide and as often, on the scenario's config.

Each repeat runs every way once, in turn (a, b, c, c', d, a, b, ...), so a slow spell of the
shared machine falls on all ways alike; the tables give medians. No timing is an
assertion: nothing fails because the machine is slow.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _machine import load_average, machine_lines, table  # noqa: E402
from scipy_loops import LOOPS, MissionLoop, loop_config, make_model, run  # noqa: E402

from sgo_drake.analysis.landing_metrics import landing_metrics  # noqa: E402
from sgo_drake.analysis.metrics import descent_metrics  # noqa: E402
from sgo_drake.analysis.simulate import simulate  # noqa: E402
from sgo_drake.params import copy_simulator_config  # noqa: E402
from sgo_drake.scenarios import build  # noqa: E402

ACCURACY = 1e-6
SCHEMES = ("runge_kutta3", "runge_kutta5", "bogacki_shampine3", "radau3")
MAX_STEPS = (1e-3, 1e-2)
#: a candidate integrator passes if each key metric is within this of the default run's
METRIC_RTOL = 1e-3
#: accuracy of the reference run the key metrics' errors are measured against
REFERENCE_ACCURACY = 1e-10
#: way d must beat the scenario's own integrator by this fraction in the selection runs
SELECTION_MARGIN = 0.10

#: simulated span of --quick per loop: descents and the landing shortened, the mission
#: past its touchdown (1.107 s) so that both phases run
QUICK_T_FINAL = {"descent-moon pdtrc reduced d2": 0.3, "landing-moon pdtrc full": 0.3,
                 "mission-moon pdtrc full": 1.3, "descent-moon ffpid reduced d2": 0.3}

#: the metrics that must not move when the integrator changes, per phase
KEY_METRICS = {
    "descent": ("force_error_max_after_Tp", "velocity_error_max_after_Tp",
                "omega_error_max_after_Tp"),
    "landing": ("landing_force_error_max", "max_compression", "peak_support_force"),
    "mission": ("touchdown_time", "landing_force_error_max", "max_compression",
                "peak_support_force"),
}


# --------------------------------------------------------------------------------------
# The ways.


def key_metrics(result, closed_loop) -> dict:
    names = KEY_METRICS[closed_loop.phase]
    if closed_loop.phase == "descent":
        metrics = descent_metrics(result, closed_loop.params)
    else:
        metrics = landing_metrics(result, closed_loop.params)
    return {name: float(metrics[name]) for name in names}


def worst_relative_change(metrics, baseline) -> float:
    """Largest |m - m_default| / |m_default| over the key metrics."""
    worst = 0.0
    for name, ref in baseline.items():
        scale = abs(ref) if abs(ref) > 0 else 1.0
        worst = max(worst, abs(metrics[name] - ref) / scale)
    return worst


def simulator_config(config, scheme=None, max_step=None):
    """The scenario's SimulatorConfig, copied, with the given scheme / max step."""
    sim = copy_simulator_config(config.scenario.simulator_config)
    sim.accuracy = ACCURACY
    if scheme is not None:
        sim.integration_scheme = scheme
    if max_step is not None:
        sim.max_step_size = max_step
    return sim


def drake_way(closed_loop, backend, sim, t_final):
    """One simulate() call: (wall, steps, derivative evaluations, result)."""
    result = simulate(closed_loop, t_final=t_final, config=sim, backend=backend)
    if result.info["backend"] != backend:
        raise RuntimeError(f"asked for backend {backend!r}, ran {result.info['backend']!r}: "
                           f"{result.info.get('backend_note', '')}")
    return (result.info["wall_time_s"], result.info["integrator_steps"],
            result.info["derivative_evaluations"], result)


def scipy_way(model, t_final, max_step):
    """One solve_ivp run of the hand-written loop: (wall, steps, rhs evaluations, sol)."""
    start = time.perf_counter()
    sol = run(model, t_final, rtol=ACCURACY, atol=ACCURACY, method="RK45", max_step=max_step)
    wall = time.perf_counter() - start
    return wall, len(sol.t) - 1, sol.nfev, sol


def floor_way(closed_loop, sim, t_final):
    """Drake's own cost of a step, for scale: a SymbolicVectorSystem with as many states as
    the loop and trivial dynamics (x' = -x), logged as wide and as often by a
    VectorLogSink, on the same Simulator config, no watchdog. (wall, steps, evals)."""
    from pydrake.symbolic import MakeVectorVariable
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, SymbolicVectorSystem

    n = closed_loop.diagram.num_continuous_states()
    x = MakeVectorVariable(n, "x")
    width = len(closed_loop.signal_names)
    builder = DiagramBuilder()
    law = builder.AddSystem(SymbolicVectorSystem(
        state=x, dynamics=-x, output=np.array([x[k % n] for k in range(width)])))
    LogVectorOutput(law.get_output_port(0), builder, closed_loop.build_args["log_period"])
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetContinuousState(np.ones(n))
    simulator = Simulator(diagram, context)
    ApplySimulatorConfig(sim, simulator)
    context.SetAccuracy(sim.accuracy)
    start = time.perf_counter()
    simulator.AdvanceTo(t_final)
    wall = time.perf_counter() - start
    integrator = simulator.get_integrator()
    return wall, integrator.get_num_steps_taken(), integrator.get_num_derivative_evaluations()


def select_integrator(closed_loop, config, t_final, tries):
    """Time each candidate (scheme, max step) on the compiled diagram; pick the fastest at
    equal accuracy. Returns (choice, rows).

    The tries alternate over the candidates (as the main repeats alternate over the ways).
    A candidate replaces the scenario's own integrator only if it is faster by more than
    SELECTION_MARGIN: closer than that, the selection runs cannot tell them apart here.
    """
    default = simulator_config(config)
    _, _, _, base = drake_way(closed_loop, "compiled", default, t_final)
    baseline = key_metrics(base, closed_loop)
    # a yardstick for both: is the default run itself accurate in these metrics?
    tight = simulator_config(config, "runge_kutta5")
    tight.accuracy = REFERENCE_ACCURACY
    _, _, _, ref = drake_way(closed_loop, "compiled", tight, t_final)
    reference = key_metrics(ref, closed_loop)
    default_error = worst_relative_change(baseline, reference)

    candidates = [dict(scheme=scheme, max_step=max_step, walls=[], note="",
                       sim=simulator_config(config, scheme, max_step))
                  for scheme in SCHEMES for max_step in MAX_STEPS]
    for _ in range(tries):
        for c in candidates:
            if c["note"]:
                continue
            try:
                wall, c["steps"], c["evals"], result = drake_way(closed_loop, "compiled",
                                                                  c["sim"], t_final)
            except Exception as err:  # a scheme that fails is reported, not fatal
                c["note"] = f"failed: {str(err).splitlines()[0][:60]}"
                continue
            c["walls"].append(wall)
            c["metrics"] = key_metrics(result, closed_loop)
    for c in candidates:
        if c["note"]:
            c.update(wall=math.inf, steps="-", evals="-", change=math.inf, error=math.inf,
                     ok=False)
            continue
        c["wall"] = statistics.median(c["walls"])
        c["change"] = worst_relative_change(c["metrics"], baseline)
        c["error"] = worst_relative_change(c["metrics"], reference)
        # "equal accuracy": the metrics agree with the default run's, or are at least as
        # close to the reference as the default run's own (the default is not exact: the
        # FF-PID force error after T_p moves by several % between runge_kutta3 and the
        # reference)
        c["ok"] = c["change"] <= METRIC_RTOL or c["error"] <= max(default_error, METRIC_RTOL)
    own = next(c for c in candidates if c["scheme"] == default.integration_scheme
               and c["max_step"] == default.max_step_size)
    fastest = min((c for c in candidates if c["ok"]), key=lambda c: c["wall"])
    choice = fastest if fastest["wall"] < (1.0 - SELECTION_MARGIN) * own["wall"] else own
    if choice is own and fastest is not own:
        own["note"] = (f"kept: {fastest['scheme']}, max_step {fastest['max_step']:g} was "
                       f"not {SELECTION_MARGIN:.0%} faster")
    return choice, candidates


def bench_loop(name, t_final, repeats, select_tries):
    config = loop_config(name, t_final)
    tf = config.scenario.t_final
    closed_loop = build(config)  # one loop for both Drake backends: the compile is cached
    default = simulator_config(config)

    # warm-up: the first compiled call compiles (its time reported apart)
    first = time.perf_counter()
    _, _, _, compiled_first = drake_way(closed_loop, "compiled", default, tf)
    first_call = time.perf_counter() - first
    compile_time = compiled_first.info["compile_time_s"]
    _, _, _, python_first = drake_way(closed_loop, "python", default, tf)
    omega_diff = float(np.max(np.abs(compiled_first["omega"] - python_first["omega"])))

    choice, candidates = select_integrator(closed_loop, config, tf, select_tries)
    model = make_model(name, config)
    scipy_way(model, tf, np.inf)  # warm-up

    ways = {
        "python": lambda: drake_way(closed_loop, "python", default, tf)[:3],
        "compiled": lambda: drake_way(closed_loop, "compiled", default, tf)[:3],
        "scipy RK45": lambda: scipy_way(model, tf, np.inf)[:3],
        "scipy RK45, max_step 1e-3": lambda: scipy_way(model, tf, 1e-3)[:3],
        "compiled, best": lambda: drake_way(closed_loop, "compiled", choice["sim"], tf)[:3],
        "floor": lambda: floor_way(closed_loop, default, tf),
    }
    walls = {way: [] for way in ways}
    counts = {}
    for _ in range(repeats):  # alternate the ways inside each repeat
        for way, fn in ways.items():
            wall, steps, evals = fn()
            walls[way].append(wall)
            counts[way] = (steps, evals)
    return dict(name=name, t_final=tf, walls=walls, counts=counts, compile_time=compile_time,
                first_call=first_call, omega_diff=omega_diff, choice=choice,
                candidates=candidates, touchdown=isinstance(model, MissionLoop))


# --------------------------------------------------------------------------------------
# Reporting.


def median(values) -> float:
    return statistics.median(values)


def print_report(results, repeats, quick):
    labels = {"python": "a. Python diagram", "compiled": "b. compiled",
              "scipy RK45": "c. scipy RK45", "scipy RK45, max_step 1e-3":
              "c'. scipy RK45, max_step 1e-3", "compiled, best": "d. compiled, best",
              "floor": "e. Drake floor (trivial law, same logger and config)"}
    print("## 1. Wall time per way (median of "
          f"{repeats} repeat{'s' if repeats > 1 else ''}, ways alternated)\n")
    rows = []
    for r in results:
        for way, walls in r["walls"].items():
            steps, evals = r["counts"][way]
            extra = ""
            if way == "compiled, best":
                c = r["choice"]
                extra = f" ({c['scheme']}, max_step {c['max_step']:g})"
            wall = median(walls)
            rows.append([r["name"], labels[way] + extra, f"{r['t_final']:g}",
                         f"{wall * 1e3:.1f}", f"{r['t_final'] / wall:.1f}", steps, evals,
                         " ".join(f"{w * 1e3:.1f}" for w in walls)])
    print(table(["loop", "way", "simulated [s]", "wall [ms]", "real-time factor", "steps",
                 "derivative evals", "wall of each repeat [ms]"], rows))
    print("\nDrake's steps include the stops at the logger's 1 ms publish times; scipy's "
          "'steps' are solve_ivp's accepted steps, its 'derivative evals' the rhs calls "
          "(both mission pieces).\n")

    print("## 2. Ratios of the median wall times\n")
    rows = []
    for r in results:
        m = {way: median(w) for way, w in r["walls"].items()}
        rows.append([r["name"], f"{m['python'] / m['compiled']:.1f}",
                     f"{m['scipy RK45'] / m['compiled']:.2f}",
                     f"{m['python'] / m['scipy RK45']:.1f}",
                     f"{m['compiled'] / m['compiled, best']:.2f}",
                     f"{r['compile_time'] * 1e3:.0f}", f"{r['first_call'] * 1e3:.0f}",
                     f"{r['omega_diff']:.1e}"])
    print(table(["loop", "Python / compiled", "scipy / compiled", "Python / scipy",
                 "compiled / compiled best", "compile [ms]", "first compiled call, "
                 "compile + run [ms]", "max |omega compiled - omega python| [rad/s]"], rows))
    print("\nscipy is the RK45 row without max_step (way c).\n")

    print("## 2b. Cost of one step: the compiled loop against Drake's floor\n")
    rows = []
    for r in results:
        m = {way: median(w) for way, w in r["walls"].items()}
        steps, evals = r["counts"]["compiled"]
        f_steps, f_evals = r["counts"]["floor"]
        rows.append([r["name"], f"{m['compiled'] / steps * 1e6:.1f}",
                     f"{m['compiled'] / evals * 1e6:.2f}", f"{m['floor'] / f_steps * 1e6:.1f}",
                     f"{f_steps}", f"{m['floor'] / m['compiled']:.2f}"])
    print(table(["loop", "compiled [us/step]", "compiled [us/derivative]",
                 "floor [us/step]", "floor steps", "floor / compiled (wall)"], rows))
    print("\nThe floor (way e) is a SymbolicVectorSystem of as many states with x' = -x, "
          "logged as wide and as often, on the same config: what Drake's Simulator, "
          "integrator, caches and logger cost per step before any law is evaluated.\n")

    print("## 3. Choice of the Drake integrator for way d (compiled, accuracy "
          f"{ACCURACY:g})\n")
    rows = []
    for r in results:
        for c in r["candidates"]:
            chosen = c is r["choice"]
            rows.append([r["name"], c["scheme"], f"{c['max_step']:g}",
                         "-" if math.isinf(c["wall"]) else f"{c['wall'] * 1e3:.1f}",
                         c["steps"], c["evals"],
                         "-" if math.isinf(c["change"]) else f"{c['change']:.1e}",
                         "-" if math.isinf(c["error"]) else f"{c['error']:.1e}",
                         ("yes" if c["ok"] else "no") + (" **chosen**" if chosen else "")
                         + (f" {c['note']}" if c["note"] else "")])
    print(table(["loop", "scheme", "max_step [s]", "wall [ms]", "steps", "derivative evals",
                 "worst rel. change of the key metrics vs default",
                 "worst rel. error vs reference", "equal accuracy"], rows))
    print("\nKey metrics compared with the default run (runge_kutta3, max_step 1e-3): "
          + "; ".join(f"{phase}: {', '.join(names)}" for phase, names in KEY_METRICS.items())
          + f". 'error vs reference': the same against a compiled runge_kutta5 run at "
          f"accuracy {REFERENCE_ACCURACY:g} (the default run's own error is its first row). "
          f"'equal accuracy': the change is within {METRIC_RTOL:g}, or the error is at most "
          f"max(the default run's error, {METRIC_RTOL:g}). The fastest such candidate is "
          f"chosen if it is more than {SELECTION_MARGIN:.0%} faster than the scenario's own "
          "integrator, else that one is kept (wall times here are medians of the selection "
          "runs, alternated over the candidates: a coarser figure than table 1).\n")
    if quick:
        print("(--quick: 1 repeat and shortened spans; the numbers only show the script "
              "runs.)\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="1 repeat, shorter simulated spans: checks the script runs")
    parser.add_argument("--repeats", type=int, default=None,
                        help="repeats per way (default 7; 1 with --quick)")
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 7)
    if repeats < 1:
        parser.error("--repeats must be at least 1")
    select_tries = 1 if args.quick else 5
    start = time.perf_counter()
    load_before = load_average()
    print("# bench_backends: Python diagram, compiled diagram, scipy solve_ivp\n")
    print("\n".join(machine_lines()))
    print(f"- mode: {'quick' if args.quick else 'full'}; {repeats} repeat(s) per way, "
          f"{select_tries} run(s) per integrator candidate; accuracy / rtol = atol = "
          f"{ACCURACY:g}\n")
    sys.stdout.flush()
    results = []
    for name in LOOPS:
        t_final = QUICK_T_FINAL[name] if args.quick else None
        results.append(bench_loop(name, t_final, repeats, select_tries))
    print_report(results, repeats, args.quick)
    print(f"- load average (1/5/15 min) before: {load_before}; after: {load_average()}")
    print(f"- total wall time of the benchmark: {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
