"""The paper's figure set (Yan et al. 2025, Figs. 3-12) and its figure-level claims.

:data:`FIGURES` names each paper figure, the runs it needs and its caption;
:func:`figure_claims` checks the paper's claims of a figure against the runs' metrics
(:class:`Claim`: the claim, our number, whether it holds) and :func:`summary_markdown`
tables them for ``summary.md``. Running the figure set is
:func:`sgo_drake.reproduction.reproduce`, drawing a figure
:func:`sgo_drake.paper_figures.plot_figure`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: (scenario, controller, disturbance or None for the scenario's own).
RunKey = tuple

THREE = ("pdtrc", "ffpid", "ofmpc")
TARGETS = {"moon": "Moon", "mars": "Mars"}


@dataclass(frozen=True)
class FigureSpec:
    """One paper figure: its file, the runs it needs, and its caption."""

    filename: str
    paper: str
    runs: tuple
    caption: str = ""


def _grid(scenarios, controllers, disturbance):
    return tuple((s, c, disturbance) for s in scenarios for c in controllers)


FIGURES = {
    "observer": FigureSpec(
        "fig3_observer.png", "Fig. 3",
        (("descent-moon", "pdtrc", "d1"), ("descent-moon", "pdtrc", "d2")),
        "PdT observer under d1 and d2 (Moon, PdTRC, reduced plant): d vs d_hat, and "
        "d_hat - d against the 0.04 N m claim after T_o and the R-6 bound"),
    "descent-d1": FigureSpec(
        "fig4_5_descent_d1.png", "Figs. 4-5",
        _grid(("descent-moon", "descent-mars"), THREE, "d1"),
        "descent under d1 (reduced plant), PdTRC, FF-PID, OF-MPC: F - F_r, and |F - F_r|, "
        "|v - v_r| on log axes against the 20 N claim"),
    "descent-d2": FigureSpec(
        "fig6_7_descent_d2.png", "Figs. 6-7",
        _grid(("descent-moon", "descent-mars"), THREE, "d2"),
        "descent under d2 (reduced plant), PdTRC, FF-PID, OF-MPC: F - F_r, and |F - F_r|, "
        "|v - v_r| on log axes against the claims 20 N, 1 N and 3e-3 m/s after T_p"),
    "landing": FigureSpec(
        "fig8_9_landing.png", "Figs. 8-9",
        _grid(("mission-moon", "mission-mars"), ("pdtrc", "ofmpc"), None),
        "h = 1 m drop through touchdown (full rig), PdTRC and OF-MPC, zoomed on the landing: "
        "F_p - F_s against the 30 N claim, drum-side and load velocities"),
    "buffer-test": FigureSpec(
        "fig11_buffer_test.png", "Fig. 11",
        _grid(("buffer-test-moon", "buffer-test-mars"), THREE, None),
        "tray buffer test with assumed experiment non-idealities: F_p - F_s against the "
        "claims PdTRC <= 25 N and OF-MPC > 30 N"),
    "rejection": FigureSpec(
        "fig12_rejection.png", "Fig. 12",
        _grid(("rejection-moon",), THREE, None) + (("descent-moon", "pdtrc", "irregular"),),
        "constant-force hold under the irregular 20 N peak load force d_load: F_p - F_s "
        "against the 3 N claim (FF-PID, OF-MPC zoomed); observer error from the Moon "
        "descent with the same force against 2 N"),
}


#: The best law (29) setting ``studies/landing-law.yaml`` found: landing-moon, 480 runs of
#: differential evolution (seed 7) over the landing parameters the paper leaves open,
#: 2026-12-16; its record is ``studies/results/landing-law/summary.json`` (a test keeps
#: the two equal). reproduce runs it beside every failing PdTRC landing claim.
BEST_LAW_29 = {"landing.gamma": 31.526496230651375, "landing.eta_L": 0.440188165456315,
               "landing.T_d": 1.1541513204902853, "landing.k_p": 3060.4004759317095,
               "landing.k_v": 99.2889193216072, "support.k_l": 14434.612732805865,
               "support.c_l": 2004.5654661450524}
BEST_LAW_29_SOURCE = "studies/landing-law.yaml, 480 runs on landing-moon"

#: The PdTRC landing runs whose claims get a "best law (29) found" line when they fail.
LANDING_CLAIM_RUNS = (("mission-moon", "pdtrc", None), ("mission-mars", "pdtrc", None),
                      ("buffer-test-moon", "pdtrc", None), ("buffer-test-mars", "pdtrc", None),
                      ("rejection-moon", "pdtrc", None))


def best_law_text(value: float) -> str:
    """The claim line's text for the best law (29) found, measured at ``value`` [N]."""
    settings = ", ".join(f"{k.rsplit('.', 1)[1]} = {v:.4g}" for k, v in BEST_LAW_29.items())
    here = "the run failed" if not math.isfinite(value) else f"{value:.4g} N here"
    return f"best law (29) found ({BEST_LAW_29_SOURCE}): {settings}: {here}"


@dataclass
class Claim:
    figure: str
    paper: str
    claim: str
    metric: str
    ours: float
    holds: bool
    unit: str = ""
    note: str = ""
    key: tuple = ()  # the run the claim reads
    best_law_29: str = ""  # a failing PdTRC landing claim: the best law (29) found

    def as_dict(self):
        from sgo_drake.output import json_value  # the package's JSON convention

        ours = json_value(self.ours)
        out = {"figure": self.figure, "paper": self.paper, "claim": self.claim,
               "metric": self.metric, "ours": ours, "unit": self.unit,
               "holds": "yes" if self.holds else "no", "note": self.note}
        if self.best_law_29:
            out["best_law_29"] = self.best_law_29
        return out


def _le(value, bound):
    return bool(math.isfinite(value) and value <= bound)


def _lt(value, bound):
    return bool(math.isfinite(value) and value < bound)


def figure_claims(name: str, metrics: dict, configs: dict) -> list:
    """The paper's claims of figure ``name``, checked against ``metrics`` (key -> dict)."""
    from sgo_drake.systems.disturbances import max_rate
    from sgo_drake.systems.pdt_observer import residual_radius

    spec = FIGURES[name]
    rows = []

    def add(claim, metric, key, bound_fn, unit="", note="", value=None):
        v = float(metrics[key][metric]) if value is None else float(value)
        rows.append(Claim(name, spec.paper, claim, f"{metric} ({'/'.join(k for k in key if k)})",
                          v, bound_fn(v), unit, note, key=tuple(key)))

    if name == "observer":
        obs = configs[spec.runs[0]].params.observer
        for key in spec.runs:
            kind = key[2]
            pred = residual_radius(obs, max_rate(kind))
            add(f"|d_hat - d| <= 0.04 after T_o ({kind})", "observer_error_max_after_To", key,
                lambda v: _le(v, 0.04), "N m", f"R-6 bound predicts {pred:.4f}")
    elif name in ("descent-d1", "descent-d2"):
        kind = "d1" if name == "descent-d1" else "d2"
        for scen in ("descent-moon", "descent-mars"):
            target = TARGETS[scen.split("-")[1]]
            if kind == "d1":
                for c in THREE:
                    add(f"{target}, {c}: force error within 20 N", "force_error_max",
                        (scen, c, kind), lambda v: _le(v, 20.0), "N")
            p = metrics[(scen, "pdtrc", kind)]["force_error_max_after_Tp"]
            f = metrics[(scen, "ffpid", kind)]["force_error_max_after_Tp"]
            rows.append(Claim(name, spec.paper, f"{target}: PdTRC < FF-PID force error after T_p",
                              f"force_error_max_after_Tp (pdtrc / ffpid, {scen}, {kind})",
                              float(p), _lt(p, f), "N", f"FF-PID {f:.4g} N"))
            if kind == "d2":
                add(f"{target}, PdTRC: force error < 1 N after T_p", "force_error_max_after_Tp",
                    (scen, "pdtrc", kind), lambda v: _lt(v, 1.0), "N")
                add(f"{target}, PdTRC: velocity error < 3e-3 m/s after T_p",
                    "velocity_error_max_after_Tp", (scen, "pdtrc", kind),
                    lambda v: _lt(v, 3e-3), "m/s")
    elif name == "landing":
        for key in spec.runs:
            target = TARGETS[key[0].split("-")[1]]
            add(f"{target}, {key[1]}: max force error after touchdown <= 30 N",
                "landing_force_error_max", key, lambda v: _le(v, 30.0), "N")
    elif name == "buffer-test":
        for scen in ("buffer-test-moon", "buffer-test-mars"):
            target = TARGETS[scen.split("-")[2]]
            add(f"{target}, PdTRC: max force error <= 25 N", "landing_force_error_max",
                (scen, "pdtrc", None), lambda v: _le(v, 25.0), "N")
            add(f"{target}, OF-MPC: max force error > 30 N", "landing_force_error_max",
                (scen, "ofmpc", None), lambda v: bool(v > 30.0), "N")
    elif name == "rejection":
        add("PdTRC: force error within 3 N", "landing_force_error_max",
            ("rejection-moon", "pdtrc", None), lambda v: _le(v, 3.0), "N")
        for c in ("ffpid", "ofmpc"):
            m = metrics[("rejection-moon", c, None)]["landing_force_error_max"]
            rows.append(Claim(name, spec.paper, f"{c}: force error about 10 N (worse than PdTRC)",
                              "landing_force_error_max (rejection-moon/" + c + ")", float(m),
                              bool(m > metrics[("rejection-moon", "pdtrc", None)]
                                   ["landing_force_error_max"]), "N",
                              "holds = larger than PdTRC's"))
        key = ("descent-moon", "pdtrc", "irregular")
        r = configs[key].params.rig.r
        e = float(metrics[key]["observer_error_max_after_To"])
        rows.append(Claim(name, spec.paper, "observer error <= 2 N",
                          "observer_error_max_after_To / r (descent-moon/pdtrc/irregular)",
                          e / r, _le(e / r, 2.0), "N",
                          f"{e:.4g} N m at the drum over r = {r:g} m"))
    return rows


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if not math.isfinite(value) else f"{value:.4g}"
    return str(value)


def summary_markdown(claims: list, wall_time: float, n_runs: int, jobs: int) -> str:
    lines = ["# sgo-drake reproduce: the paper's claims against our runs", "",
             f"{n_runs} runs, {jobs} process(es), wall time {wall_time:.1f} s.", "",
             "| figure | paper | claim | metric | ours | unit | holds | note |",
             "|---|---|---|---|---|---|---|---|"]
    for c in claims:
        cells = [c.figure, c.paper, c.claim, c.metric, _fmt(c.ours), c.unit,
                 "yes" if c.holds else "no", c.note]
        lines.append("| " + " | ".join(str(x).replace("|", "\\|") for x in cells) + " |")
    held = sum(c.holds for c in claims)
    lines += ["", f"{held} of {len(claims)} claims hold."]
    laws = [c for c in claims if c.best_law_29]
    if laws:
        lines += ["", "Failing PdTRC landing claims with the best law (29) setting our search "
                  "found (`studies/landing-law.yaml`; the same run with these overrides):", ""]
        lines += [f"- {c.paper}, {c.claim}: {c.best_law_29}" for c in laws]
    return "\n".join(lines) + "\n"
