"""Sensor-side signal processing: a first-order filtered derivative."""

import math

from pydrake.systems.framework import LeafSystem_

from sgo_drake.scalar import template_system


@template_system("FilteredDerivative_", __name__)
def FilteredDerivative_(T):
    class Impl(LeafSystem_[T]):
        """First-order filtered derivative of a scalar signal, ``s / (T s + 1)``.

        Used to obtain the acceleration ``omega_dot`` the observer needs from a measured
        speed (docs/model.md section 6, the "filtered" acceleration option)::

            z_dot      = (y - z) / T
            derivative = (y - z) / T

        ``z`` is the low-passed signal; the output is its rate, which lags the true
        derivative by about ``T`` and has direct feedthrough of ``y``. Start ``z`` at the
        signal's initial value (:meth:`set_initial_signal`) to avoid an initial spike of
        ``y(0) / T``.

        State: ``z`` (the signal's unit), initial value 0.

        Args:
            time_constant: filter time constant T [s], T > 0.

        Input ports:
            signal (any unit u): the signal y.

        Output ports:
            derivative (u/s): the filtered derivative (direct feedthrough of ``signal``).
        """

        #: names of the continuous states, in order (the filter state)
        state_names = ("z",)

        def _construct(self, time_constant: float = 1e-3, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            if isinstance(time_constant, bool) or \
                    not isinstance(time_constant, (int, float)) or \
                    not math.isfinite(time_constant) or not time_constant > 0:
                raise ValueError(f"FilteredDerivative time_constant = {time_constant!r} is "
                                 f"invalid: allowed range is (0, inf) s")
            self.time_constant = float(time_constant)
            self.signal_port = self.DeclareVectorInputPort("signal", 1)
            self.DeclareContinuousState(1)
            self.derivative_port = self.DeclareVectorOutputPort(
                "derivative", 1, self._calc_derivative,
                {self.xc_ticket(), self.input_port_ticket(self.signal_port.get_index())})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.time_constant, converter=converter)

        def derivative(self, context):
            """(y - z) / T [u/s]."""
            y = self.signal_port.Eval(context)[0]
            z = context.get_continuous_state_vector().GetAtIndex(0)
            return (y - z) / self.time_constant

        def DoCalcTimeDerivatives(self, context, derivatives):
            derivatives.get_mutable_vector().SetAtIndex(0, self.derivative(context))

        def _calc_derivative(self, context, output):
            output.SetAtIndex(0, self.derivative(context))

        def set_initial_signal(self, context, value) -> None:
            """Set z to ``value`` in this system's ``context`` (zero initial derivative)."""
            context.get_mutable_continuous_state_vector().SetAtIndex(0, value)

    return Impl


FilteredDerivative = FilteredDerivative_[None]
