"""Per-step cost of the descent controllers: PdTRC (+ PdTDO), FF-PID and OF-MPC.

Run from the repository root::

    python benchmarks/bench_controllers.py            # full run (a few minutes)
    python benchmarks/bench_controllers.py --quick    # fewer calls and steps

Prints Markdown tables:

1. ``pdtrc`` (``PdTDescentController`` and its ``PdTDisturbanceObserver``) and ``ffpid``
   (``FeedforwardPidController``): microseconds per ``tau`` output evaluation and per
   ``CalcTimeDerivatives`` of each system alone, on its own context. Before every timed
   call the inputs (and the state) are set, untimed, to the next sample of a Drake
   closed-loop run (moon, d2), so no cached value is reused.
2. ``ofmpc`` (``OutputFeedbackMpcController``), per QP solver and horizon: one control
   period split into its pieces, timed inside a loop that reproduces the controller's
   discrete update (``_update``): the *data update* (``observe``: observer correction;
   ``gradient`` and ``LinearCost.UpdateCoefficients``: this period's QP data), the *QP
   solve* (``solver.Solve`` on the prebuilt program) and the *extraction* (first move,
   success check, clipping). The loop is closed on the reduced model (eq. 7, zero-order
   hold, d2) so the estimator and the QP see realistic data. Beside it, the same input
   sequence through Drake's own dispatch (``EvalUniquePeriodicDiscreteUpdate``, which
   calls ``_update`` with port evaluations and bookkeeping), and the controller's
   ``qp_solve_time`` statistic. Wall-clock and thread-CPU time of the whole step are both
   reported: on a loaded machine the wall-clock tail (p99) is mostly preemption.
3. The largest horizon whose p99 wall-clock step cost (data update + solve + extraction)
   fits one period (1 ms), searched upward from the listed horizons (doubling past the
   last, then bisecting); the same search on the CPU-time p99 is shown for comparison.

Statistics are medians over repeated trials of each trial's median and 99th percentile.
The garbage collector is off inside timed loops. Nothing here is an assertion.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import math
import statistics
import sys
import time

import numpy as np

from sgo_drake.params import SgoParams
from sgo_drake.scenarios import resolve_run, run
from sgo_drake.systems.disturbances import drum_disturbance
from sgo_drake.systems.ff_pid_controller import FeedforwardPidController
from sgo_drake.systems.of_mpc_controller import (OutputFeedbackMpcController,
                                                 discretise_reduced_model)
from sgo_drake.systems.pdt_descent_controller import PdTDescentController
from sgo_drake.systems.pdt_observer import PdTDisturbanceObserver
from _machine import load_average, machine_lines, table  # noqa: E402

HORIZONS = (5, 10, 20, 40, 80)
MAX_HORIZON = 500  # OfMpcParams.horizon's upper bound
SOLVERS = ("clarabel", "osqp")


# --------------------------------------------------------------------------------------
# Machine description.












def stats_us(ns) -> tuple:
    """(median, p99) [us] of an array of nanoseconds."""
    ns = np.asarray(ns, float)
    return float(np.median(ns)) / 1e3, float(np.percentile(ns, 99)) / 1e3


def median_stats(trials) -> tuple:
    """Median over trials of (median, p99)."""
    return (statistics.median(t[0] for t in trials), statistics.median(t[1] for t in trials))


def fmt(pair, digits=1) -> str:
    return f"{pair[0]:.{digits}f} / {pair[1]:.{digits}f}"


# --------------------------------------------------------------------------------------
# 1. PdTRC, PdTDO and FF-PID.


def time_calls(fn, prepare, n, trials):
    """Median over trials of (median, p99) [us] of fn() after an untimed prepare(i)."""
    out = []
    clock = time.perf_counter_ns
    for _ in range(trials):
        ns = np.empty(n)
        gc.disable()
        try:
            for i in range(n):
                prepare(i)
                t0 = clock()
                fn()
                ns[i] = clock() - t0
        finally:
            gc.enable()
        out.append(stats_us(ns))
    return median_stats(out)


def continuous_controller_costs(params: SgoParams, samples, n, trials):
    rig, lim = params.rig, params.limits
    m = len(samples["omega"])
    rows = []

    def fixer(context, ports_and_signals, state_signal=None):
        def prepare(i):
            k = i % m
            for port, name in ports_and_signals:
                port.FixValue(context, [float(samples[name][k])])
            if state_signal is not None:
                value = samples[state_signal][k] if isinstance(state_signal, str) else \
                    state_signal(k)
                context.SetContinuousState(np.atleast_1d(value))
        return prepare

    # PdTRC (stateless law, eq. 22)
    ctl = PdTDescentController(rig, params.descent, lim, saturate=False)
    ctx = ctl.CreateDefaultContext()
    prep = fixer(ctx, [(ctl.GetInputPort("omega"), "omega"),
                            (ctl.GetInputPort("omega_ref"), "omega_ref"),
                            (ctl.GetInputPort("omega_ref_dot"), "omega_ref_dot"),
                            (ctl.GetInputPort("d_hat"), "d_hat")])
    tau = ctl.GetOutputPort("tau")
    rows.append(["pdtrc", "PdTDescentController (eq. 22), 0 states",
                 fmt(time_calls(lambda: tau.Eval(ctx), prep, n, trials)), "- (no state)"])

    # PdTDO (eq. 15)
    obs = PdTDisturbanceObserver(rig, params.observer)
    octx = obs.CreateDefaultContext()
    oprep = fixer(octx, [(obs.GetInputPort("omega"), "omega"),
                              (obs.GetInputPort("omega_dot"), "omega_dot"),
                              (obs.GetInputPort("tau_applied"), "tau")], "d_hat")
    oder = obs.AllocateTimeDerivatives()
    d_hat = obs.GetOutputPort("d_hat")
    rows.append(["pdtrc", "PdTDisturbanceObserver (eq. 15), 1 state",
                 fmt(time_calls(lambda: d_hat.Eval(octx), oprep, n, trials)) + " (d_hat)",
                 fmt(time_calls(lambda: obs.CalcTimeDerivatives(octx, oder), oprep, n,
                                trials))])

    # FF-PID (integral state, back-calculation anti-windup)
    pid = FeedforwardPidController(rig, params.descent, params.ffpid, params.observer, lim,
                                   saturate=False)
    pctx = pid.CreateDefaultContext()
    n_states = pctx.num_continuous_states()
    pprep = fixer(pctx, [(pid.GetInputPort("omega"), "omega"),
                              (pid.GetInputPort("omega_ref"), "omega_ref"),
                              (pid.GetInputPort("omega_ref_dot"), "omega_ref_dot"),
                              (pid.GetInputPort("tau_applied"), "tau")],
                  lambda k: np.full(n_states, 1e-4 * math.sin(k)))
    pder = pid.AllocateTimeDerivatives()
    ptau = pid.GetOutputPort("tau")
    rows.append(["ffpid", f"FeedforwardPidController, {n_states} state(s)",
                 fmt(time_calls(lambda: ptau.Eval(pctx), pprep, n, trials)),
                 fmt(time_calls(lambda: pid.CalcTimeDerivatives(pctx, pder), pprep, n,
                                trials))])
    return rows


# --------------------------------------------------------------------------------------
# 2. OF-MPC.


class MpcBench:
    """One OF-MPC configuration, timed over closed-loop steps on the reduced model."""

    def __init__(self, params: SgoParams, horizon: int, solver: str, a_r: float):
        self.params = params
        rig, lim = params.rig, params.limits
        mpc = dataclasses.replace(params.ofmpc, horizon=horizon, solver=solver)
        self.h = mpc.period
        self.tau0 = min(max(rig.J * (-a_r / rig.R) + rig.M * rig.g * rig.r
                            + rig.drum_weight_torque, lim.tau_min), lim.tau_max)
        self.ctrl = OutputFeedbackMpcController(rig, mpc, lim, initial_omega=0.0,
                                                initial_torque=self.tau0)
        self.a, self.b = discretise_reduced_model(rig, self.h)
        self.load = rig.M * rig.g * rig.r + rig.drum_weight_torque
        self.omega_ref_dot = -a_r / rig.R

    def instrumented(self, n_steps: int, warmup: int = 20) -> dict:
        """The discrete update's pieces, step by step, closed on the reduced model."""
        c = self.ctrl
        lo, hi = c.limits.tau_min, c.limits.tau_max
        cost = c.linear_cost.evaluator()
        solver, prog, options, U = c.solver, c.prog, c.solver_options, c.U
        clock, cpu = time.perf_counter_ns, time.thread_time_ns
        total = n_steps + warmup
        t_upd, t_qp, t_ext, t_tot, t_cpu = (np.empty(total) for _ in range(5))
        log = dict(omega=np.empty(total), omega_ref=np.empty(total),
                   tau_applied=np.empty(total), tau=np.empty(total))
        omega = 0.0  # the plant (reduced model, ZOH, d2 held over the period)
        x_hat = np.array([c.initial_omega, 0.0])
        tau_prev = c.initial_torque
        failures = 0
        gc.disable()
        try:
            for k in range(total):
                t = k * self.h
                omega_ref = self.omega_ref_dot * t
                tau_applied = tau_prev  # the held command that acted over the last period
                c0 = cpu()
                t0 = clock()
                # -- data update: observer correction and this period's QP data
                x_hat = c.observe(x_hat, tau_applied, omega, k == 0)
                cost.UpdateCoefficients(
                    c.gradient(x_hat[0], x_hat[1], tau_prev, omega_ref, self.omega_ref_dot),
                    0.0)
                t1 = clock()
                # -- QP solve
                result = solver.Solve(prog, None, options)
                t2 = clock()
                # -- extraction: first move, checked and projected onto the box
                tau = float(result.GetSolution(U)[0]) if result.is_success() else math.nan
                if math.isfinite(tau):
                    tau = min(max(tau, lo), hi)
                else:
                    failures += 1
                    tau = tau_prev
                t3 = clock()
                c3 = cpu()
                t_upd[k], t_qp[k], t_ext[k], t_tot[k] = t1 - t0, t2 - t1, t3 - t2, t3 - t0
                t_cpu[k] = c3 - c0
                log["omega"][k], log["omega_ref"][k] = omega, omega_ref
                log["tau_applied"][k], log["tau"][k] = tau_applied, tau
                # the plant over [t_k, t_k+1)
                omega = self.a * omega + self.b * (tau + float(drum_disturbance("d2", t))
                                                   - self.load)
                tau_prev = tau
        finally:
            gc.enable()
        s = slice(warmup, None)
        return dict(update=stats_us(t_upd[s]), qp=stats_us(t_qp[s]), extract=stats_us(t_ext[s]),
                    total=stats_us(t_tot[s]), cpu=stats_us(t_cpu[s]), failures=failures,
                    log=log, tracking=float(np.max(np.abs(
                        log["omega"][s] - log["omega_ref"][s]))))

    def drake_dispatch(self, log: dict) -> dict:
        """The same inputs through Drake's discrete-update dispatch of ``_update``."""
        c = self.ctrl
        context = c.CreateDefaultContext()
        ports = (c.omega_port, c.omega_ref_port, c.omega_ref_dot_port, c.tau_applied_port)
        clock = time.perf_counter_ns
        n = len(log["tau"])
        ns, solve_s, taus = np.empty(n), np.empty(n), np.empty(n)
        gc.disable()
        try:
            for k in range(n):
                for port, value in zip(ports, (log["omega"][k], log["omega_ref"][k],
                                               self.omega_ref_dot, log["tau_applied"][k])):
                    port.FixValue(context, [float(value)])
                t0 = clock()
                values = c.EvalUniquePeriodicDiscreteUpdate(context)
                ns[k] = clock() - t0
                context.SetDiscreteState(values)
                taus[k] = context.get_discrete_state(0).GetAtIndex(2)
                solve_s[k] = context.get_discrete_state(1).GetAtIndex(3)
        finally:
            gc.enable()
        s = slice(20, None)
        return dict(total=stats_us(ns[s]), qp_solve_time=stats_us(1e9 * solve_s[s]),
                    tau_diff=float(np.max(np.abs(taus - log["tau"]))))


def measure_mpc(params, horizon, solver, a_r, n_steps, trials) -> dict:
    bench = MpcBench(params, horizon, solver, a_r)
    runs = [bench.instrumented(n_steps) for _ in range(trials)]
    drake = bench.drake_dispatch(runs[-1]["log"])
    out = {key: median_stats([r[key] for r in runs])
           for key in ("update", "qp", "extract", "total", "cpu")}
    out.update(horizon=horizon, failures=sum(r["failures"] for r in runs),
               tracking=runs[-1]["tracking"], drake=drake["total"],
               qp_solve_time=drake["qp_solve_time"], tau_diff=drake["tau_diff"])
    return out


def search_horizon(measure, key: str, budget_us: float, listed: dict) -> tuple:
    """Largest N with p99 of ``key`` <= budget: up the list, doubling, then bisecting.

    ``measure(N)`` returns (and caches) a measurement. Returns (N or 0, first failing N).
    """
    fits = lambda N: measure(N)[key][1] <= budget_us  # noqa: E731
    good, bad = 0, None
    for N in sorted(listed):
        if fits(N):
            good = N
        else:
            bad = N
            break
    if bad is None:  # everything listed fits: double until it fails
        N = good
        while N < MAX_HORIZON:
            N = min(2 * N, MAX_HORIZON)
            if fits(N):
                good = N
            else:
                bad = N
                break
        if bad is None:
            return good, None
    while bad - good > 1:
        mid = (good + bad) // 2
        if fits(mid):
            good = mid
        else:
            bad = mid
    return good, bad


# --------------------------------------------------------------------------------------


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="fewer calls and MPC steps (below the 2000 steps of a full run)")
    parser.add_argument("--solvers", default=",".join(SOLVERS),
                        help="comma-separated QP solvers of the OF-MPC (default: %(default)s)")
    args = parser.parse_args(argv)
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    n_calls = 2000 if args.quick else 20000
    n_steps = 300 if args.quick else 2000
    trials = 1 if args.quick else 3

    print("# bench_controllers: per-step cost of the descent controllers\n")
    print("\n".join(machine_lines()))
    print(f"- mode: {'quick' if args.quick else 'full'}; {trials} trial(s); "
          f"{n_calls} calls per continuous-controller entry, {n_steps} MPC steps per trial "
          "(after 20 warm-up steps)\n")
    sys.stdout.flush()

    params = SgoParams()
    config = resolve_run("descent-moon", controller="pdtrc", plant="reduced",
                         disturbance="d2")
    a_r = config.scenario.a_r
    result, _ = run(config)
    samples = dict(omega=result["omega"], omega_ref=result["omega_ref"],
                   omega_ref_dot=np.full_like(result.t, -a_r / params.rig.R),
                   omega_dot=result["omega_dot"], tau=result["tau"], d_hat=result["d_hat"])

    print("## 1. Continuous controllers (us per call, median / p99)\n")
    rows = continuous_controller_costs(params, samples, n_calls, trials)
    print(table(["controller", "system", "tau output Eval", "CalcTimeDerivatives"], rows))
    print(f"\nInputs (and state) set, untimed, to one of {len(samples['omega'])} samples of a "
          "Drake run (descent-moon, pdtrc, d2) before each call. A pdtrc control step is "
          "one PdTDescentController tau plus the PdTDisturbanceObserver's derivative.\n")
    sys.stdout.flush()

    budget_us = 1e6 * params.ofmpc.period
    for solver in solvers:
        cache: dict = {}

        def measure(N, solver=solver, cache=cache):
            if N not in cache:
                cache[N] = measure_mpc(params, N, solver, a_r, n_steps, trials)
            return cache[N]

        for N in HORIZONS:
            measure(N)
        best_wall, fail_wall = search_horizon(measure, "total", budget_us, HORIZONS)
        best_cpu, fail_cpu = search_horizon(measure, "cpu", budget_us, HORIZONS)

        print(f"## 2. OF-MPC, solver {solver} (us per step, median / p99; period "
              f"{budget_us:.0f} us)\n")
        mrows = []
        for N in sorted(cache):
            r = cache[N]
            mark = []
            if N == best_wall:
                mark.append("largest N fitting (wall p99)")
            if N == best_cpu:
                mark.append("largest N fitting (CPU p99)")
            mrows.append([N, fmt(r["update"]), fmt(r["qp"]), fmt(r["extract"]),
                          fmt(r["total"]), fmt(r["cpu"]), fmt(r["drake"]),
                          fmt(r["qp_solve_time"]),
                          "yes" if r["total"][1] <= budget_us else "no",
                          f"{r['tau_diff']:.1e}", r["failures"], "; ".join(mark)])
        print(table(["horizon N", "data update", "QP solve", "extract", "total (wall)",
                     "total (thread CPU time)", "Drake dispatch of _update", "qp_solve_time stat",
                     "p99 wall <= period", "max abs tau diff, Drake vs loop [N m]",
                     "QP failures", "note"], mrows))

        def verdict(best, fail, key):
            if best == 0:
                return (f"no horizon fits: N = {fail} already has p99 {key} "
                        f"{cache[fail][key][1]:.0f} us")
            text = f"N = {best} (p99 {cache[best][key][1]:.0f} us)"
            if fail is not None:
                text += f"; N = {fail} does not ({cache[fail][key][1]:.0f} us"
                if key == "total" and cache[fail]["cpu"][1] <= budget_us:
                    text += (f"; its thread-CPU p99 is {cache[fail]['cpu'][1]:.0f} us: the "
                             f"miss is time spent preempted")
                text += ")"
            else:
                text += " (the largest allowed horizon)"
            return text

        print(f"\nLargest horizon whose p99 step cost fits {budget_us:.0f} us, solver "
              f"{solver}:\n")
        print(f"- wall clock (the criterion): {verdict(best_wall, fail_wall, 'total')}")
        print(f"- thread CPU time (no time spent preempted inside this machine; hypervisor "
              f"steal and cache effects remain): {verdict(best_cpu, fail_cpu, 'cpu')}")
        for key, best, label in (("total", best_wall, "wall"), ("cpu", best_cpu, "CPU")):
            above = [N for N in sorted(cache) if N > best and cache[N][key][1] <= budget_us]
            if above:
                print(f"- not monotone ({label}): N = {', '.join(map(str, above))} also "
                      f"fit(s) in this run; the p99 tail here is set by preemption and "
                      f"noise, not by the horizon alone")
        print()
        sys.stdout.flush()

    print("Rows beyond the listed horizons (5, 10, 20, 40, 80) are the search's probes. "
          "'total' = data update + QP solve + extract, timed as one interval. 'Drake dispatch' "
          "replays the loop's inputs through EvalUniquePeriodicDiscreteUpdate (port "
          "evaluations, bookkeeping, the discrete-state copy); its tau must equal the loop's "
          "(the 'tau diff' column checks that the loop reproduces _update). "
          "'qp_solve_time stat' is the controller's own wall time of Solve in that replay.\n")
    print(f"load average (1/5/15 min) at end: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
