"""Figures from SimulationResults, in the paper's panel layout."""

from __future__ import annotations

import matplotlib.pyplot as plt  # the CLI selects Agg; notebooks keep their inline backend


def descent_figure(result, title: str = "", T_p: float | None = None):
    """Force error, velocity error, and observer estimate against the disturbance."""
    t = result.t
    has_observer = "d_hat" in result
    n = 3 if has_observer else 2
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.4 * n), sharex=True, constrained_layout=True)
    axes[0].plot(t, result["force_error"], lw=1.0)
    axes[0].set_ylabel("F - F_r [N]")
    axes[1].plot(t, result["velocity_error"], lw=1.0)
    axes[1].set_ylabel("velocity error [m/s]")
    if has_observer:
        axes[2].plot(t, result["d_total"], lw=1.2, label="d (true, drum-torque equivalent)")
        axes[2].plot(t, result["d_hat"], lw=1.0, ls="--", label="d_hat (observer)")
        axes[2].set_ylabel("disturbance [N m]")
        axes[2].legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if T_p is not None:
            ax.axvline(T_p, color="k", lw=0.6, ls=":")
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig, path) -> None:
    fig.savefig(path, dpi=120)
    plt.close(fig)


def comparison_figure(results: dict, title: str = "", T_p: float | None = None):
    """Force-error and velocity-error traces of several runs (controller -> result)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, constrained_layout=True)
    for name, result in results.items():
        axes[0].plot(result.t, result["force_error"], lw=1.0, label=name)
        velocity = "velocity_error" if "velocity_error" in result else "x2_dot"
        axes[1].plot(result.t, result[velocity], lw=1.0, label=name)
    axes[0].set_ylabel("F - F_r [N]")
    axes[1].set_ylabel("velocity error [m/s]" if velocity == "velocity_error"
                       else "load velocity x2_dot [m/s]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        if T_p is not None:
            ax.axvline(T_p, color="k", lw=0.6, ls=":")
    if title:
        fig.suptitle(title)
    return fig


def landing_figure(result, title: str = "", touchdown_time: float | None = None,
                   T_d: float | None = None):
    """Force error, velocities, support compression and PAM pressure (paper Figs. 8-9)."""
    t = result.t
    fig, axes = plt.subplots(4, 1, figsize=(7, 8.5), sharex=True, constrained_layout=True)
    axes[0].plot(t, result["F_p"] - result["F_s"], lw=1.0)
    axes[0].set_ylabel("F_p - F_s [N]")
    axes[1].plot(t, result["x1_dot"], lw=1.0, label="x1_dot (drum side)")
    axes[1].plot(t, result["x2_dot"], lw=1.0, ls="--", label="x2_dot (load)")
    axes[1].set_ylabel("velocity [m/s]")
    axes[1].legend(loc="lower right", fontsize=8)
    axes[2].plot(t, 1e3 * result["x2"], lw=1.0, label="x2 (load)")
    axes[2].plot(t, 1e3 * (result["x1"] - result["x2"]), lw=1.0, ls="--", label="x1 - x2 (PAM)")
    axes[2].set_ylabel("position [mm]")
    axes[2].legend(loc="lower right", fontsize=8)
    axes[3].plot(t, result["u"], lw=1.0)
    axes[3].set_ylabel("PAM pressure u [bar]")
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if touchdown_time is not None:
            ax.axvline(touchdown_time, color="k", lw=0.6, ls=":")
            if T_d is not None:
                ax.axvline(touchdown_time + T_d, color="0.5", lw=0.6, ls="--")
    if title:
        fig.suptitle(title)
    return fig
