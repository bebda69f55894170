"""The PNG of one paper figure (Yan et al. 2025, Figs. 3-12) from its runs.

:func:`plot_figure` draws figure ``name`` of :data:`~sgo_drake.paper_claims.FIGURES`
from its runs' results; :func:`sgo_drake.reproduction.reproduce` writes it.
"""

from __future__ import annotations

import textwrap

from sgo_drake.paper_claims import FIGURES, TARGETS, THREE


def plot_figure(name: str, results: dict, configs: dict):
    """The PNG of figure ``name`` (an ``SgoFigure``, drawn without pyplot): the paper's
    controller names, its claims as labelled bands, T_o / T_p / touchdown / touchdown +
    T_d as labelled event lines, landing panels zoomed on the landing."""
    from sgo_drake.analysis.landing_metrics import find_touchdown
    from sgo_drake.plotting import (CLAIMS, DESCENT_CLAIMS, claim_band, controller_label,
                                    controller_style, descent_events, descent_panels,
                                    finish_landing_axes, fit_y, landing_window, legend,
                                    plot_landing_force_error, subplots)

    spec = FIGURES[name]
    any_config = configs[spec.runs[0]]
    params = any_config.params
    T_p, T_o, T_d = params.descent.T_p, params.observer.T_o, params.landing.T_d

    def runs(scenario, controllers, disturbance):
        return [(controller_label(c), controller_style(c), results[(scenario, c, disturbance)])
                for c in controllers]

    def finish(fig):
        fig.suptitle(textwrap.fill(f"{spec.paper}: {spec.caption}", 110), fontsize=10)
        return fig

    if name == "observer":
        from sgo_drake.systems.disturbances import max_rate
        from sgo_drake.systems.pdt_observer import residual_radius

        fig, axes = subplots(2, 2, figsize=(11, 6), sharex=True, squeeze=False)
        bound, label = CLAIMS["observer"]
        for j, key in enumerate(spec.runs):
            r = results[key]
            top, err = axes[0, j], axes[1, j]
            top.plot(r.t, r["d_total"], lw=1.4, color="k", label="d (true)")
            top.plot(r.t, r["d_hat"], lw=1.1, ls="--", color="C3", label="d_hat (PdT observer)")
            top.set_title(f"{key[2]}, Moon, PdTRC", fontsize=9)
            err.plot(r.t, r["observer_error"], lw=1.2, color="C0", label="d_hat - d")
            claim_band(err, bound, label, T_o, float(r.t[-1]))
            pred = residual_radius(configs[key].params.observer, max_rate(key[2]))
            claim_band(err, pred, f"R-6 bound: {pred:.4f} N m", T_o, float(r.t[-1]),
                       color="0.45", ls=":", shade=False, text_below=True)
            err.set_ylim(-2.5 * bound, 2.5 * bound)
            for i, ax in enumerate((top, err)):
                descent_events(ax, T_o, None, text=i == 0)
                ax.grid(True, alpha=0.3)
                legend(ax, loc="upper right")
            err.set_xlabel("t [s]")
        axes[0, 0].set_ylabel("disturbance [N m]")
        axes[1, 0].set_ylabel("d_hat - d [N m]")
        return finish(fig)
    if name in ("descent-d1", "descent-d2"):
        kind = "d1" if name == "descent-d1" else "d2"
        claims = DESCENT_CLAIMS if kind == "d2" else ("descent_force",)
        fig, axes = subplots(3, 2, figsize=(12, 8.5), sharex="col", squeeze=False)
        for j, scen in enumerate(("descent-moon", "descent-mars")):
            descent_panels(axes[0, j], axes[1, j], axes[2, j], runs(scen, THREE, kind),
                           T_p=T_p, T_o=T_o, claims=claims)
            axes[0, j].set_title(f"{TARGETS[scen.split('-')[1]]}, {kind}", fontsize=9)
            axes[2, j].set_xlabel("t [s]")
        return finish(fig)
    if name == "landing":
        fig, axes = subplots(3, 2, figsize=(12, 8.5), sharex="col", squeeze=False)
        for j, scen in enumerate(("mission-moon", "mission-mars")):
            rs = runs(scen, ("pdtrc", "ofmpc"), None)
            t_td = min(find_touchdown(r) for _, _, r in rs)
            window = landing_window(t_td, T_d, max(float(r.t[-1]) for _, _, r in rs))
            plot_landing_force_error(axes[0, j], rs, touchdown_time=t_td, window=window)
            for label, style, r in rs:
                axes[1, j].plot(r.t, r["x1_dot"], label=label, **style)
                axes[2, j].plot(r.t, r["x2_dot"], label=label, **style)
            finish_landing_axes(axes[:, j], window, t_td, T_d, xlabel=False)
            axes[2, j].set_xlabel(f"t [s], zoomed on the landing (run 0 to "
                                  f"{float(rs[0][2].t[-1]):g} s; descent before touchdown)")
            axes[0, j].set_title(f"{TARGETS[scen.split('-')[1]]}, drop from h = 1 m, "
                                 f"touchdown at {t_td:.4g} s", fontsize=9)
            legend(axes[0, j], loc="lower right")
        axes[1, 0].set_ylabel("x1_dot (drum side) [m/s]")
        axes[2, 0].set_ylabel("x2_dot (load) [m/s]")
        return finish(fig)
    if name == "buffer-test":
        fig, axes = subplots(1, 2, figsize=(12, 4.2), squeeze=False)
        for j, scen in enumerate(("buffer-test-moon", "buffer-test-mars")):
            ax = axes[0, j]
            rs = runs(scen, THREE, None)
            t_td = find_touchdown(rs[0][2])
            window = landing_window(t_td, T_d, float(rs[0][2].t[-1]))
            bound, label = CLAIMS["buffer_ofmpc"]
            claim_band(ax, bound, label, shade=False, ls=":")
            bound, label = CLAIMS["buffer_pdtrc"]
            claim_band(ax, bound, label, text_below=True)
            plot_landing_force_error(ax, rs, touchdown_time=t_td, claims=(), window=window)
            finish_landing_axes([ax], window, t_td, T_d)
            ax.set_title(f"{TARGETS[scen.split('-')[2]]}, F_s = "
                         f"{float(rs[0][2]['F_s'][0]):.2f} N", fontsize=9)
            legend(ax, loc="lower right")
        return finish(fig)
    if name == "rejection":
        fig, axes = subplots(2, 2, figsize=(12, 7), squeeze=False)
        rs = runs("rejection-moon", THREE, None)
        r0 = rs[0][2]
        load, force, zoom, obs = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
        load.plot(r0.t, r0["d_load"], lw=1.2, color="k", label="d_load (seeded, 20 N peak)")
        load.set_ylabel("load force d_load [N]")
        load.set_title("rejection-moon: the irregular force on the load", fontsize=9)
        bound, label = CLAIMS["rejection_others"]
        claim_band(force, bound, label, shade=False, ls=":", color="0.4", text_below=True)
        bound, label = CLAIMS["rejection_pdtrc"]
        claim_band(force, bound, label, text_below=True)
        plot_landing_force_error(force, rs, claims=(), peak=(rs[0][0],))
        force.set_title("rejection-moon: F_p - F_s, PdTRC, FF-PID, OF-MPC", fontsize=9)
        plot_landing_force_error(zoom, rs[1:], claims=(), peak=True)
        zoom.set_title("FF-PID and OF-MPC, zoomed (PdTRC off this scale)", fontsize=9)
        for ax in (load, force, zoom):
            ax.set_xlim(float(r0.t[0]), float(r0.t[-1]))
            ax.set_xlabel("t [s]")
        fit_y(zoom, float(r0.t[0]), float(r0.t[-1]))
        key = ("descent-moon", "pdtrc", "irregular")
        r, rad = results[key], configs[key].params.rig.r
        obs.plot(r.t, r["observer_error"] / rad, lw=1.2, color="C0", label="(d_hat - d) / r")
        bound, label = CLAIMS["rejection_observer"]
        claim_band(obs, bound, label, T_o, float(r.t[-1]))
        obs.set_ylim(-1.6 * bound, 1.6 * bound)
        descent_events(obs, T_o, None)
        obs.set_ylabel("observer error, force units [N]")
        obs.set_xlabel("t [s]")
        obs.set_title("observer: descent-moon, PdTRC, the same irregular force", fontsize=9)
        for ax in axes.flat:
            ax.grid(True, alpha=0.3)
            legend(ax, loc="lower right" if ax is force else "upper right")
        return finish(fig)
    raise ValueError(f"figure {name!r} is unknown")
