"""Cost of simulating the descent closed loop (PdTRC + PdTDO, reduced plant, d2).

Run from the repository root::

    python benchmarks/bench_descent.py            # full run (a few minutes)
    python benchmarks/bench_descent.py --quick    # 1 repeat, 0.3 s of simulated time

Prints Markdown tables:

1. Drake's Simulator on the closed loop of ``sgo_drake.scenarios`` (``descent-moon``,
   ``descent-mars``; controller ``pdtrc``, plant ``reduced``, disturbance ``d2``) for the
   integrators ``radau3``, ``implicit_euler`` and ``runge_kutta3`` (accuracy 1e-6,
   max_step 1e-3, error control on): wall time, real-time factor, steps, derivative
   evaluations, wall time per derivative evaluation, and ``force_error_max_after_Tp`` (the
   accuracy the run delivers). The implicit integrators get their Jacobians by finite
   differences on these Python systems (no AutoDiff of the diagram).
2. The cost of one derivative evaluation of the closed-loop diagram
   (``CalcTimeDerivatives`` / ``EvalTimeDerivatives`` on a context whose time and state
   are changed before each call, so no cached value is reused), beside one call of the
   plain-Python right-hand side of table 3.
3. The same closed loop written directly as a ``scipy.integrate.solve_ivp`` script
   (reduced plant eq. 7, PdT observer eq. 15, PdTRC eq. 22 with its boundary layer, torque
   saturation, d2): RK45 and Radau at rtol = atol = 1e-6, max_step 1e-3; wall time, force
   error, and the largest |omega difference| to Drake's runs on the same 1 ms time grid.

Wall times are medians over the repeats. No timing here is an assertion: nothing fails
because the machine is slow.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from pydrake.systems.analysis import Simulator

from sgo_drake.analysis.metrics import descent_metrics
from sgo_drake.analysis.simulate import simulate
from sgo_drake.scenarios import build, resolve_run
from _machine import load_average, machine_lines, table  # noqa: E402

SCENARIOS = ("descent-moon", "descent-mars")
INTEGRATORS = ("radau3", "implicit_euler", "runge_kutta3")
ACCURACY = 1e-6
MAX_STEP = 1e-3


# --------------------------------------------------------------------------------------
# Machine description.










# --------------------------------------------------------------------------------------
# Helpers.




def config_for(name: str, scheme: str, t_final: float | None):
    overrides = [f"scenario.simulator_config.integration_scheme={scheme}",
                 f"scenario.simulator_config.accuracy={ACCURACY}",
                 f"scenario.simulator_config.max_step_size={MAX_STEP}",
                 "scenario.simulator_config.use_error_control=true"]
    return resolve_run(name, controller="pdtrc", plant="reduced", disturbance="d2",
                       t_final=t_final, overrides=overrides)


def percentile(values, q) -> float:
    return float(np.percentile(np.asarray(values, float), q))


# --------------------------------------------------------------------------------------
# 1. Drake's Simulator.


def drake_runs(name, t_final, repeats):
    """Per integrator: median wall time, counts, force error and the logged omega."""
    out = {}
    for scheme in INTEGRATORS:
        config = config_for(name, scheme, t_final)
        walls = []
        for _ in range(repeats):
            closed_loop = build(config)
            result = simulate(closed_loop)
            walls.append(result.info["wall_time_s"])
        metrics = descent_metrics(result, config.params)
        out[scheme] = dict(
            config=config, wall=statistics.median(walls), walls=walls,
            t_final=result.info["t_final"], steps=result.info["integrator_steps"],
            evals=result.info["derivative_evaluations"],
            force_error=metrics["force_error_max_after_Tp"], t=result.t.copy(),
            omega=result["omega"].copy())
    return out


# --------------------------------------------------------------------------------------
# 3. The same closed loop as a plain solve_ivp script.


class PlainClosedLoop:
    """Reduced plant (eq. 7) + PdTDO (eq. 15) + PdTRC (eq. 22) + saturation + d2.

    State y = [x1 (m), omega (rad/s), d_hat (N m)]. Every number is copied out of the
    run's parameters into a float here; the equations below are written out by hand.
    """

    def __init__(self, config):
        p = config.params
        rig, obs, ctl, lim = p.rig, p.observer, p.descent, p.limits
        self.R, self.r, self.J, self.c_r = rig.R, rig.r, rig.J, rig.c_r
        self.M, self.g = rig.M, rig.g
        self.tau_w = (rig.m_c + rig.m_p) * rig.g * rig.r if rig.include_cable_weight else 0.0
        self.load = self.M * self.g * self.r + self.tau_w  # M g r + tau_w
        self.a_r = config.scenario.a_r
        self.omega_ref_dot = -self.a_r / self.R
        self.F_ref = self.M * (self.g - self.a_r)
        # PdTRC, eq. (22) with the boundary layer: |w| -> max(|w|, eta)
        self.c_p = math.pi / (ctl.delta * ctl.T_p * math.sqrt(ctl.alpha * ctl.beta))
        self.wa = ctl.alpha * ctl.lam ** (1 - ctl.delta / 2)
        self.wb = ctl.beta * ctl.lam ** (1 + ctl.delta / 2)
        self.delta, self.k, self.eta = ctl.delta, ctl.k, ctl.eta_bl
        if ctl.law != "boundary_layer":
            raise ValueError("the plain script implements the boundary-layer law only")
        # PdTDO, eq. (15), literal gain
        if obs.gain_form != "literal":
            raise ValueError("the plain script implements the literal observer gain only")
        self.G = math.pi / (2 * obs.delta_o * obs.T_o) * (1 / obs.eps_o + obs.eps_o)
        self.eps_o = obs.eps_o
        self.tau_min, self.tau_max = lim.tau_min, lim.tau_max
        self.saturate = p.sensors.saturate_torque
        self.scale = config.scenario.disturbance.scale
        self.h = config.scenario.h
        self.T_p = ctl.T_p
        self.nfev = 0

    def disturbance(self, t):
        """d2 = sin(2 pi t) + 0.5 sin(10 pi t) + 0.3 sin(20 pi t) [N m]."""
        return self.scale * (math.sin(2 * math.pi * t) + 0.5 * math.sin(10 * math.pi * t)
                             + 0.3 * math.sin(20 * math.pi * t))

    def signals(self, t, omega, d_hat):
        """(omega_dot, tau) of the closed loop at (t, omega, d_hat)."""
        omega_ref = self.omega_ref_dot * t
        w = omega - omega_ref
        s = max(abs(w), self.eta)
        tau = (-self.c_p * (self.wa * s ** -self.delta + self.wb * s ** self.delta) * w
               - self.k * w / s
               + self.J * self.omega_ref_dot + self.c_r * omega_ref + self.load - d_hat)
        if self.saturate:
            tau = min(max(tau, self.tau_min), self.tau_max)
        omega_dot = (tau + self.disturbance(t) - self.c_r * omega - self.load) / self.J
        return omega_dot, tau

    def rhs(self, t, y):
        self.nfev += 1
        omega, d_hat = y[1], y[2]
        omega_dot, tau = self.signals(t, omega, d_hat)
        d_ap = self.J * omega_dot + self.c_r * omega + self.load - tau
        e = d_hat - d_ap
        return np.array([self.R * omega, omega_dot, -self.G * e / (abs(e) + self.eps_o)])

    def y0(self):
        return np.array([self.h, 0.0, 0.0])

    def force_error(self, t, y):
        """F_p - F_ref on the samples (F_p = M (g + R omega_dot), no load force)."""
        return np.array([self.M * (self.g + self.R * self.signals(ti, yi[1], yi[2])[0])
                         - self.F_ref for ti, yi in zip(t, y.T)])


def scipy_run(model, t_final, method, rtol, atol, max_step=MAX_STEP):
    model.nfev = 0
    start = time.perf_counter()
    sol = solve_ivp(model.rhs, (0.0, t_final), model.y0(), method=method, rtol=rtol,
                    atol=atol, max_step=max_step, dense_output=True)
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"solve_ivp {method} failed: {sol.message}")
    return sol, wall


def scipy_runs(config, t_final, repeats, drake, T_p):
    model = PlainClosedLoop(config)
    t_grid = drake["runge_kutta3"]["t"]
    # a tight reference solution (not timed against anything): the accuracy yardstick
    ref, _ = scipy_run(model, t_final, "DOP853", 1e-11, 1e-11, max_step=2.5e-4)
    omega_ref_sol = ref.sol(t_grid)[1]
    rows = []
    for method in ("RK45", "Radau"):
        walls = []
        for _ in range(repeats):
            sol, wall = scipy_run(model, t_final, method, ACCURACY, ACCURACY)
            walls.append(wall)
        y = sol.sol(t_grid)
        after = t_grid >= T_p - 1e-12
        force_err = float(np.max(np.abs(model.force_error(t_grid, y)[after])))
        diffs = {s: float(np.max(np.abs(y[1] - drake[s]["omega"]))) for s in INTEGRATORS}
        rows.append(dict(method=method, wall=statistics.median(walls), walls=walls,
                         steps=len(sol.t) - 1, nfev=sol.nfev, njev=sol.njev, nlu=sol.nlu,
                         force_error=force_err, diffs=diffs,
                         vs_reference=float(np.max(np.abs(y[1] - omega_ref_sol)))))
    drake_vs_ref = {s: float(np.max(np.abs(drake[s]["omega"] - omega_ref_sol)))
                    for s in INTEGRATORS}
    return model, rows, drake_vs_ref


# --------------------------------------------------------------------------------------
# 2. One derivative evaluation.


def trajectory_samples(config, n_samples):
    """(t, x) pairs along a Drake run: x is the diagram's whole continuous state."""
    closed_loop = build(config)
    context = closed_loop.create_context()
    simulator = Simulator(closed_loop.diagram, context)
    simulator.get_mutable_integrator().set_maximum_step_size(MAX_STEP)
    simulator.get_mutable_integrator().set_target_accuracy(ACCURACY)
    samples = []
    for t in np.linspace(0.0, config.scenario.t_final, n_samples):
        simulator.AdvanceTo(float(t))
        samples.append((context.get_time(),
                        context.get_continuous_state_vector().CopyToVector()))
    return closed_loop, samples


def per_call_us(fn, prepare, n, repeats):
    """Median and p99 [us] of single calls of fn(i) after an untimed prepare(i)."""
    medians, p99s = [], []
    clock = time.perf_counter_ns
    for _ in range(repeats):
        ns = np.empty(n)
        for i in range(n):
            prepare(i)
            t0 = clock()
            fn(i)
            ns[i] = clock() - t0
        medians.append(float(np.median(ns)) / 1e3)
        p99s.append(percentile(ns, 99) / 1e3)
    return statistics.median(medians), statistics.median(p99s)


def derivative_costs(config, model, n_calls, repeats, n_samples):
    closed_loop, samples = trajectory_samples(config, n_samples)
    diagram = closed_loop.diagram
    context = closed_loop.create_context()
    derivatives = diagram.AllocateTimeDerivatives()
    m = len(samples)

    def prepare(i):  # new time and state: every cached value is stale
        t, x = samples[i % m]
        context.SetTime(t)
        context.SetContinuousState(x)

    calc = per_call_us(lambda i: diagram.CalcTimeDerivatives(context, derivatives),
                       prepare, n_calls, repeats)
    evalu = per_call_us(lambda i: diagram.EvalTimeDerivatives(context), prepare, n_calls,
                        repeats)
    cached = per_call_us(lambda i: diagram.EvalTimeDerivatives(context), lambda i: None,
                         n_calls, repeats)

    # the plain right-hand side, on the same states (mapped to y = [x1, omega, d_hat])
    drum = closed_loop.plant.motor_drum
    observer = closed_loop.systems["observer"]
    # where x1, omega, d_hat sit in the diagram's state vector
    probe = closed_loop.diagram.CreateDefaultContext()
    probe.SetContinuousState(np.zeros(probe.num_continuous_states()))
    drum.GetMyMutableContextFromRoot(probe).SetContinuousState([1.0, 2.0])
    observer.GetMyMutableContextFromRoot(probe).SetContinuousState([3.0])
    order = list(probe.get_continuous_state_vector().CopyToVector())
    index = [order.index(v) for v in (1.0, 2.0, 3.0)]
    ys = []
    max_rhs_diff = 0.0
    for t, x in samples:
        context.SetTime(t)
        context.SetContinuousState(x)
        y = x[index]
        ys.append((t, y))
        f_plain = model.rhs(t, y)
        diagram.CalcTimeDerivatives(context, derivatives)
        f_drake = derivatives.CopyToVector()[index]
        scale = np.maximum(1.0, np.abs(f_drake))
        max_rhs_diff = max(max_rhs_diff, float(np.max(np.abs(f_plain - f_drake) / scale)))
    plain = per_call_us(lambda i: model.rhs(*ys[i % m]), lambda i: None, n_calls, repeats)
    return dict(calc=calc, eval=evalu, cached=cached, plain=plain, rhs_diff=max_rhs_diff,
                n_states=context.num_continuous_states())


# --------------------------------------------------------------------------------------


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="1 repeat, 0.3 s of simulated time, fewer timing calls")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else 3
    scipy_repeats = 1 if args.quick else 5  # short runs: more repeats against noise
    t_final = 0.3 if args.quick else None  # None: the scenario's own t_final
    n_calls = 2000 if args.quick else 20000
    n_samples = 50 if args.quick else 200

    print("# bench_descent: PdTRC + PdTDO, reduced plant, disturbance d2\n")
    print("\n".join(machine_lines()))
    print(f"- mode: {'quick' if args.quick else 'full'}; {repeats} repeat(s) per Drake wall "
          f"time, {scipy_repeats} per solve_ivp wall time (medians reported); accuracy "
          f"{ACCURACY:g}, max_step {MAX_STEP:g} s\n")
    sys.stdout.flush()

    sim_rows, deriv_rows, scipy_rows, check_rows = [], [], [], []
    for name in SCENARIOS:
        drake = drake_runs(name, t_final, repeats)
        tf = drake["runge_kutta3"]["t_final"]
        for scheme in INTEGRATORS:
            r = drake[scheme]
            sim_rows.append([name, scheme, f"{r['wall']:.3f}", f"{r['t_final'] / r['wall']:.3f}",
                             r["steps"], r["evals"], f"{1e6 * r['wall'] / r['evals']:.1f}",
                             f"{r['force_error']:.5f}",
                             " ".join(f"{w:.3f}" for w in r["walls"])])
        config = drake["runge_kutta3"]["config"]
        T_p = config.params.descent.T_p
        model, rows, drake_vs_ref = scipy_runs(config, tf, scipy_repeats, drake, T_p)
        for row in rows:
            njev = f", njev {row['njev']}, nlu {row['nlu']}" if row["method"] == "Radau" else ""
            scipy_rows.append([
                name, f"solve_ivp {row['method']}", f"{row['wall']:.3f}",
                f"{tf / row['wall']:.3f}", row["steps"], f"{row['nfev']}{njev}",
                f"{1e6 * row['wall'] / row['nfev']:.1f}", f"{row['force_error']:.5f}",
                " ".join(f"{row['diffs'][s]:.2e}" for s in INTEGRATORS),
                f"{row['vs_reference']:.2e}", " ".join(f"{w:.3f}" for w in row["walls"])])
        for scheme in INTEGRATORS:
            check_rows.append([name, f"Drake {scheme}", f"{drake_vs_ref[scheme]:.2e}"])
        for row in rows:
            check_rows.append([name, f"solve_ivp {row['method']}", f"{row['vs_reference']:.2e}"])
        d = derivative_costs(config, model, n_calls, repeats, n_samples)
        deriv_rows.append([name, d["n_states"], f"{d['calc'][0]:.1f} / {d['calc'][1]:.1f}",
                           f"{d['eval'][0]:.1f} / {d['eval'][1]:.1f}",
                           f"{d['cached'][0]:.2f} / {d['cached'][1]:.2f}",
                           f"{d['plain'][0]:.1f} / {d['plain'][1]:.1f}",
                           f"{d['rhs_diff']:.1e}"])
        sys.stdout.flush()

    span = "0.3 s" if args.quick else "each scenario's t_final: moon 1.1 s, mars 0.73 s"
    print(f"## 1. Drake Simulator (simulated span: {span})\n")
    print(table(["scenario", "integrator", "wall [s]", "real-time factor", "steps",
                 "derivative evals", "us / eval (in sim)", "force_error_max_after_Tp [N]",
                 "wall of each repeat [s]"], sim_rows))
    print("\nradau3 and implicit_euler build their Jacobians by finite differences (the "
          "systems are Python, double only); those evaluations are in the counts. "
          "'us / eval (in sim)' is wall time / derivative evaluations: it includes the "
          "integrator's own work (Newton solves, error control) and logging.\n")
    print("## 2. One derivative evaluation of the closed-loop diagram "
          "(median / p99 over single calls, us)\n")
    print(table(["scenario", "continuous states", "CalcTimeDerivatives",
                 "EvalTimeDerivatives", "EvalTimeDerivatives, cached (no change)",
                 "plain-Python rhs (table 3)", "max rel. |rhs - Drake| at the samples"],
                deriv_rows))
    print(f"\nEach call follows an untimed SetTime + SetContinuousState to one of {n_samples} "
          f"states along a Drake run (every cache entry is then stale); {n_calls} calls x "
          f"{repeats} repeat(s), median of the per-repeat statistics.\n")
    print("## 3. The same closed loop as a plain scipy.integrate.solve_ivp script "
          f"(rtol = atol = {ACCURACY:g}, max_step {MAX_STEP:g} s)\n")
    print(table(["scenario", "solver", "wall [s]", "real-time factor", "steps", "rhs evals",
                 "us / eval (in solve)", "force_error_max_after_Tp [N]",
                 "max abs omega diff vs Drake " + " / ".join(INTEGRATORS) + " [rad/s]",
                 "max abs omega diff vs reference [rad/s]", "wall of each repeat [s]"],
                scipy_rows))
    print("\nomega is compared on Drake's 1 ms log grid (solve_ivp's dense output there). "
          "Radau's Jacobian is also by finite differences (no jac= given). "
          "|omega| reaches about 22 rad/s (moon) and 34 rad/s (mars). With steps near "
          "max_step, solve_ivp's step count is set by max_step, not by its error control.\n")
    print("### Accuracy against a reference solution (solve_ivp DOP853, rtol = atol = 1e-11, "
          "max_step 0.25 ms)\n")
    print(table(["scenario", "run", "max abs omega error [rad/s]"], check_rows))
    print(f"\nload average (1/5/15 min) at end: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
