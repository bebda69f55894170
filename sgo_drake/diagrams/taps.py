"""Analysis taps: where a builder lets linear analysis inject, cut and read signals.

Drake linearises a diagram between one *exported* input port and one exported output
port, and a built diagram can not be rewired. So a builder that accepts ``taps=`` calls
:meth:`Taps.route` at each of its documented tap points while it wires the loop, and
:meth:`Taps.probe` for each signal it offers; :meth:`Taps.finish` then exports

- input ``u``: the requested injections, in order (each added to the signal at its tap
  point), and the cut signal if the loop is broken there;
- output ``y``: the requested signals, in order, plus a last *guard* element (a signal that
  surely depends on the state: Drake 1.51's ``Linearize`` segfaults on an exported output
  with no dependence on state or input). Readers drop the guard.

Without taps (``taps=None``) the builders wire exactly as before: a tap point is a plain
wire. Breaking at a point (``break_signal``) cuts the wire there: everything downstream
takes the exported input ``<point>``, and ``<point>_return`` (a probe) is the upstream
value, so the loop transfer is ``L = -d <point>_return / d <point>``.
"""

from __future__ import annotations

from pydrake.systems.primitives import Adder, Demultiplexer, Gain, Multiplexer

#: Which side of the cut torque the controllers' ``tau_applied`` inputs measure.
APPLIED_TORQUE_SIDES = ("plant", "controller")


def check_applied_torque(side: str) -> str:
    """``side`` if it is one of :data:`APPLIED_TORQUE_SIDES`, else ValueError naming the
    allowed values."""
    if side not in APPLIED_TORQUE_SIDES:
        raise ValueError(f"applied_torque = {side!r} is invalid: allowed values are "
                         f"{', '.join(APPLIED_TORQUE_SIDES)}")
    return side


def add_sum(builder, name: str, a, b, gain_b: float = 1.0):
    """Port ``a + gain_b * b`` (an Adder named ``name``; ``a`` itself if ``b`` is None)."""
    if b is None:
        return a
    if gain_b != 1.0:
        g = builder.AddNamedSystem(f"{name}_gain", Gain(float(gain_b), 1))
        builder.Connect(b, g.get_input_port())
        b = g.get_output_port()
    adder = builder.AddNamedSystem(name, Adder(2, 1))
    builder.Connect(a, adder.get_input_port(0))
    builder.Connect(b, adder.get_input_port(1))
    return adder.get_output_port()


def add_error_signals(builder, plant_outputs: dict, reference: dict, R: float,
                      prefix: str = "lin") -> dict:
    """The descent errors against ``DescentReference``'s ports: ``omega_error``
    (``omega - omega_ref``), ``velocity_error`` (``x2_dot - R omega_ref``) and
    ``force_error`` (``F_p - F_r``)."""
    return {
        "omega_error": add_sum(builder, f"{prefix}_omega_error", plant_outputs["omega"],
                               reference["omega_ref"], -1.0),
        "velocity_error": add_sum(builder, f"{prefix}_velocity_error", plant_outputs["x2_dot"],
                                  reference["omega_ref"], -R),
        "force_error": add_sum(builder, f"{prefix}_force_error", plant_outputs["F_p"],
                               reference["force_ref"], -1.0),
    }


def export_signals(builder, ports: dict, names, guard, name: str = "taps_output_mux") -> None:
    """Export ``ports[n]`` for ``n`` in ``names``, then ``guard``, as one output ``y``."""
    names = list(names)
    mux = builder.AddNamedSystem(name, Multiplexer([1] * (len(names) + 1)))
    for i, n in enumerate(names):
        builder.Connect(ports[n], mux.get_input_port(i))
    builder.Connect(guard, mux.get_input_port(len(names)))
    builder.ExportOutput(mux.get_output_port(), "y")


class Taps:
    """Injection, break and probe points requested by an analysis (see the module doc).

    Args:
        inputs: injection names (and the break point, if any) exported as the elements
            of input ``u``, in order.
        outputs: probe names exported as the elements of output ``y``, in order.
        break_signal: a tap point to cut, or None (the loop stays closed).
        applied_torque: ``"plant"`` (default) or ``"controller"``: the side of the torque
            tap point the ``tau_applied`` inputs (observer, anti-windup) measure.
    """

    def __init__(self, inputs=(), outputs=(), break_signal: str | None = None,
                 applied_torque: str = "plant"):
        check_applied_torque(applied_torque)
        self.inputs = list(inputs)
        self.outputs = list(outputs)
        self.break_signal = break_signal
        self.applied_torque = applied_torque
        if len(set(self.inputs)) != len(self.inputs):
            raise ValueError(f"taps inputs {self.inputs} name an injection twice")
        if break_signal is not None and break_signal not in self.inputs:
            self.inputs.append(break_signal)
        self.ports: dict = {}
        self.offered: list = []  # injection names the builder offered, in order
        self.points: list = []  # break points the builder offered
        self._builder = None
        self._demux = None

    # -- while the builder wires ------------------------------------------------------

    def attach(self, builder) -> None:
        """Called once by the builder before the first :meth:`route`."""
        self._builder = builder
        if self.inputs:
            self._demux = builder.AddNamedSystem("taps_input_demux",
                                                 Demultiplexer(len(self.inputs), 1))
            builder.ExportInput(self._demux.get_input_port(), "u")

    def _source(self, name):
        return self._demux.get_output_port(self.inputs.index(name))

    def route(self, point: str, port, injection: str | None = None):
        """The signal downstream of tap ``point``, given its upstream ``port``.

        Cut at the break point (downstream takes input ``point``; ``point_return`` is
        ``port``); ``port + input injection`` if ``injection`` is requested; else ``port``.
        """
        injection = injection or point
        self.points.append(point)
        self.offered.append(injection)
        if point == self.break_signal:
            self.ports[f"{point}_return"] = port
            return self._source(point)
        if injection in self.inputs:
            adder = self._builder.AddNamedSystem(f"taps_{injection}", Adder(2, 1))
            self._builder.Connect(port, adder.get_input_port(0))
            self._builder.Connect(self._source(injection), adder.get_input_port(1))
            return adder.get_output_port()
        return port

    def probe(self, name: str, port) -> None:
        """Offer signal ``name`` as an output (the first port offered under a name wins)."""
        self.ports.setdefault(name, port)

    def applied(self, plant_side, controller_side):
        """The torque the controllers' ``tau_applied`` inputs measure: the rig's side of
        the tap point ``tau`` (default) or the controller's (``applied_torque``)."""
        return plant_side if self.applied_torque == "plant" else controller_side

    def difference(self, name: str, a, b, gain_b: float = 1.0) -> None:
        """Probe ``name = a - gain_b b`` (an Adder only analysis diagrams get), unless a
        probe of that name is already offered."""
        if name not in self.ports:
            self.probe(name, add_sum(self._builder, f"taps_{name}", a, b, -gain_b))

    def probe_descent_errors(self, plant_outputs: dict, reference: dict, R: float) -> None:
        """Probe :func:`add_error_signals` (the descent errors against the reference)."""
        for name, port in add_error_signals(self._builder, plant_outputs, reference, R,
                                            prefix="taps").items():
            self.probe(name, port)

    def finish(self, guard) -> None:
        """Check the requested names and export ``y`` (called by the builder, before
        ``Build``). ``guard``: an output port that depends on the state."""
        if self.break_signal is not None and self.break_signal not in self.points:
            raise ValueError(f"break_signal = {self.break_signal!r} is invalid: this diagram's "
                             f"break points are {', '.join(self.points)}")
        allowed_inputs = set(self.offered) | set(self.points)
        unknown = [n for n in self.inputs if n not in allowed_inputs]
        if unknown:
            raise ValueError(f"taps input {unknown[0]!r} is invalid: this diagram's injection "
                             f"points are {', '.join(self.offered)}")
        for name in self.outputs:
            if name not in self.ports:
                raise ValueError(f"taps output {name!r} is invalid: allowed outputs are "
                                 f"{', '.join(sorted(self.ports))}")
        if self.outputs:
            export_signals(self._builder, self.ports, self.outputs, guard)

    def fix(self, diagram, context, values=None) -> None:
        """Fix the exported ``u`` of ``diagram`` in ``context`` (zeros by default)."""
        if self.inputs:
            diagram.GetInputPort("u").FixValue(
                context, [0.0] * len(self.inputs) if values is None else list(values))

    def initializers(self, diagram) -> list:
        """``fn(root_context)`` for the ClosedLoop: fixes ``u`` at 0 (the injections off;
        a cut signal at 0 until the analysis fixes its operating value)."""
        return [lambda root: self.fix(diagram, root)] if self.inputs else []

    @property
    def output_names(self) -> list:
        """Names of the elements of ``y``, guard included (last)."""
        return self.outputs + ["guard"] if self.outputs else []


class _NoTaps:
    """The builders' default: every tap point is a plain wire; nothing is added or
    exported."""

    def attach(self, builder) -> None:
        pass

    def route(self, point: str, port, injection: str | None = None):
        return port

    def probe(self, name: str, port) -> None:
        pass

    def applied(self, plant_side, controller_side):
        return plant_side

    def difference(self, name: str, a, b, gain_b: float = 1.0) -> None:
        pass

    def probe_descent_errors(self, plant_outputs: dict, reference: dict, R: float) -> None:
        pass

    def finish(self, guard) -> None:
        pass

    def initializers(self, diagram) -> list:
        return []


#: Used by the builders when ``taps=None``.
NO_TAPS = _NoTaps()
