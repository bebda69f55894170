"""Logging many named scalar signals through one Drake VectorLogSink.

The builders collect the ports a user would plot into a :class:`SignalSet`; one Multiplexer
feeds one logger sampled at a fixed period, so every signal shares one time vector.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

#: Units of every signal name the builders use (CSV headers read ``name [unit]``).
SIGNAL_UNITS = {
    "t": "s", "omega": "rad/s", "omega_ref": "rad/s", "omega_dot": "rad/s^2",
    "omega_dot_meas": "rad/s^2", "omega_meas": "rad/s", "omega_ref_dot": "rad/s^2",
    "tau": "N m", "tau_command": "N m", "d": "N m", "d_load": "N", "d_hat": "N m",
    "F": "N", "F_p": "N", "F_ref": "N", "F_s": "N", "F_g": "N", "F_meas": "N",
    "x1": "m", "x1_dot": "m/s", "x2": "m", "x2_dot": "m/s", "u": "bar", "u_command": "bar",
    "phase": "-", "omega_error": "rad/s", "velocity_error": "m/s", "force_error": "N",
    "observer_error": "N m", "d_total": "N m", "v_ref": "m/s",
    "tau_feedforward": "N m", "qp_failures": "-", "qp_slow_solves": "-", "qp_solve_time": "s",
    # landing and mission runs
    "x_p": "m", "s2": "m/s", "u_unsaturated": "bar", "u_landing": "bar",
    "tau_descent": "N m", "tau_landing": "N m", "d_load_hat": "N", "d_hat_landing": "N m",
    "u_unsaturated_landing": "bar", "qp_failures_landing": "-",
    "qp_slow_solves_landing": "-", "qp_solve_time_landing": "s",
}


@dataclass
class SignalSet:
    """Ordered named scalar output ports to log."""

    ports: dict = field(default_factory=dict)

    def add(self, name: str, port) -> None:
        if name in self.ports:
            raise ValueError(f"signal {name!r} is logged twice")
        if port.size() != 1:
            raise ValueError(f"signal {name!r} has size {port.size()}; log scalar ports only")
        self.ports[name] = port

    @property
    def names(self) -> list:
        return list(self.ports)


def add_signal_logger(builder, signals: SignalSet, period: float, on_signals=None):
    """Log every signal of ``signals`` every ``period`` s: one block ``signal_logger`` (a
    Diagram: the signals' mux and a VectorLogSink, folded so that a drawing shows one box,
    not a many-input mux), its inputs named after the signals, its output ``signals`` the
    muxed vector. Returns the VectorLogSink (``FindLog`` takes the root context).

    ``on_signals(builder, signals_output_port, names)``, if given, wires more consumers of
    the same vector (e.g. :func:`meshcat_view`'s live rig view).
    """
    if not period > 0:
        raise ValueError(f"log period = {period!r} is invalid: allowed range is (0, inf) s")
    inner = DiagramBuilder()
    mux = inner.AddNamedSystem("signal_mux", Multiplexer([1] * len(signals.ports)))
    for i, name in enumerate(signals.ports):
        inner.ExportInput(mux.get_input_port(i), name)
    sink = LogVectorOutput(mux.get_output_port(), inner, period)
    sink.set_name("log_sink")
    inner.ExportOutput(mux.get_output_port(), "signals")
    block = builder.AddNamedSystem("signal_logger", inner.Build())
    for name, port in signals.ports.items():
        builder.Connect(port, block.GetInputPort(name))
    if on_signals is not None:
        on_signals(builder, block.GetOutputPort("signals"), signals.names)
    return sink


def meshcat_view(meshcat, params, scenario, phase: str):
    """An ``on_signals`` hook that poses the rig in ``meshcat`` while the loop simulates
    (``sgo_drake.visualization.live``; imported only when asked for), or None."""
    if meshcat is None:
        return None

    def wire(builder, port, names):
        from sgo_drake.visualization.live import add_rig_publisher
        from sgo_drake.visualization.rig import RigGeometry

        geometry = RigGeometry(R=params.rig.R, x_p0=params.pam.x_p0)
        add_rig_publisher(builder, port, names, meshcat, geometry=geometry,
                          drop_height=max(scenario.h, 0.05), phase_kind=phase)

    return wire
