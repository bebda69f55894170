"""The linear model of a linearised loop, and the errors linearisation raises.

:class:`LinearModel` holds ``A, B, C, D`` with named states, inputs and outputs, continuous
(``dt = 0``) or discrete; the linearisation itself is
:mod:`sgo_drake.analysis.operating_points` and :mod:`sgo_drake.analysis.linear`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


# --------------------------------------------------------------------------------------
# Errors.


class LinearizationError(ValueError):
    """A closed loop cannot be linearised as asked (the message says what to do)."""


class DiscreteStateError(LinearizationError):
    """The diagram holds discrete or abstract state (Drake's Linearize would abort)."""


class NotAnEquilibriumError(LinearizationError):
    """The context is not an equilibrium and no snapshot time was given."""


class NoEquilibriumError(LinearizationError):
    """:func:`trim` found no state and input with zero derivatives."""


# --------------------------------------------------------------------------------------
# The linear model.


@dataclass
class LinearModel:
    """``x' = A x + B u, y = C x + D u`` in deviations from an operating point.

    ``dt = 0``: continuous time (``x' = dx/dt``). ``dt > 0``: discrete time with period
    ``dt`` (``x' = x[k+1]``); frequency responses use ``z = exp(j w dt)``. ``notes`` say
    which smoothing and which operating point were used; ``operating_point`` holds ``t``,
    ``x0``, ``u0``, ``y0`` and ``xdot0`` (the Taylor model's ``f0``, ~0 at an equilibrium).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: list
    input_names: list
    output_names: list
    dt: float = 0.0
    notes: list = field(default_factory=list)
    operating_point: dict = field(default_factory=dict)

    def __post_init__(self):
        self.A = np.atleast_2d(np.asarray(self.A, float)).reshape(len(self.state_names),
                                                                  len(self.state_names))
        n, m, p = len(self.state_names), len(self.input_names), len(self.output_names)
        self.B = np.asarray(self.B, float).reshape(n, m)
        self.C = np.asarray(self.C, float).reshape(p, n)
        self.D = np.asarray(self.D, float).reshape(p, m)
        self.state_names = list(self.state_names)
        self.input_names = list(self.input_names)
        self.output_names = list(self.output_names)

    # -- facts ----------------------------------------------------------------------

    @property
    def is_discrete(self) -> bool:
        return self.dt > 0

    @property
    def nyquist_rad_s(self) -> float:
        """pi / dt for a discrete model, inf for a continuous one."""
        return math.pi / self.dt if self.is_discrete else math.inf

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (1/s, or z for a discrete model)."""
        return np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)

    def s_poles(self) -> np.ndarray:
        """Poles in the s-plane (1/s); ``log(z) / dt`` for a discrete model."""
        p = self.poles()
        if not self.is_discrete:
            return p
        with np.errstate(divide="ignore"):
            return np.log(p.astype(complex)) / self.dt

    def _index(self, names, key, what):
        if isinstance(key, (int, np.integer)):
            return int(key)
        try:
            return names.index(key)
        except ValueError:
            raise KeyError(f"no {what} {key!r}; {what}s are {', '.join(names)}") from None

    def input_index(self, name) -> int:
        return self._index(self.input_names, name, "input")

    def output_index(self, name) -> int:
        return self._index(self.output_names, name, "output")

    # -- frequency response ---------------------------------------------------------

    def evaluate(self, s) -> np.ndarray:
        """``C (s I - A)^-1 B + D`` at complex points ``s`` (z for discrete): (p, m, N)."""
        s = np.atleast_1d(np.asarray(s, complex))
        n = self.A.shape[0]
        if n == 0:
            return np.repeat(self.D[:, :, None].astype(complex), s.size, axis=2)
        M = s[:, None, None] * np.eye(n)[None] - self.A[None]
        X = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (s.size,) + self.B.shape))
        H = np.einsum("pn,knm->pmk", self.C, X) + self.D[:, :, None]
        return H

    def points(self, freq) -> np.ndarray:
        """``j w`` (continuous) or ``exp(j w dt)`` (discrete) for frequencies w (rad/s)."""
        w = np.asarray(freq, float)
        return np.exp(1j * w * self.dt) if self.is_discrete else 1j * w

    def frequency_response(self, freq, input=None, output=None) -> np.ndarray:
        """Response at ``freq`` (rad/s): 1-D if ``input`` and ``output`` are given (names or
        indices; a SISO model needs neither), else (n_outputs, n_inputs, n_freq)."""
        H = self.evaluate(self.points(freq))
        if input is None and output is None and H.shape[:2] != (1, 1):
            return H
        i = 0 if input is None else self.input_index(input)
        o = 0 if output is None else self.output_index(output)
        out = H[o, i]
        return out if np.ndim(freq) else out[0]

    def transfer(self, output=None, input=None):
        """The SISO response ``w -> H(j w)`` (callable on floats or arrays)."""
        o = 0 if output is None else self.output_index(output)
        i = 0 if input is None else self.input_index(input)

        def H(w):
            val = self.evaluate(self.points(np.atleast_1d(w)))[o, i]
            return val if np.ndim(w) else val[0]

        return H

    # -- derived models -------------------------------------------------------------

    def select(self, inputs=None, outputs=None) -> "LinearModel":
        """The model restricted to some inputs and outputs (names or indices)."""
        ii = list(range(len(self.input_names))) if inputs is None else \
            [self.input_index(n) for n in inputs]
        oo = list(range(len(self.output_names))) if outputs is None else \
            [self.output_index(n) for n in outputs]
        op = dict(self.operating_point)
        for key, picked, n in (("u0", ii, len(self.input_names)),
                               ("y0", oo, len(self.output_names))):
            if key in op and np.size(op[key]) == n:  # the operating values follow
                op[key] = np.asarray(op[key])[picked]
        return LinearModel(self.A, self.B[:, ii], self.C[oo], self.D[np.ix_(oo, ii)],
                           self.state_names, [self.input_names[i] for i in ii],
                           [self.output_names[o] for o in oo], self.dt, list(self.notes), op)

    def zeros(self, output=None, input=None) -> np.ndarray:
        """Zeros of one SISO channel (1/s, or z), from ``scipy.signal.ss2zpk``."""
        import scipy.signal

        m = self.select([0 if input is None else input], [0 if output is None else output])
        if m.A.size == 0:
            return np.zeros(0, complex)
        z, _, _ = scipy.signal.ss2zpk(m.A, m.B, m.C, m.D)
        return np.asarray(z, complex)

    # -- files ----------------------------------------------------------------------

    def to_npz(self, path) -> None:
        """Write A, B, C, D, state_names, input_names, output_names, dt, notes, t0, x0,
        u0, y0, xdot0 (readable with ``np.load(path)``, no pickling)."""
        op = self.operating_point
        np.savez(path, A=self.A, B=self.B, C=self.C, D=self.D,
                 state_names=np.array(self.state_names, dtype=str),
                 input_names=np.array(self.input_names, dtype=str),
                 output_names=np.array(self.output_names, dtype=str),
                 dt=np.array(float(self.dt)), notes=np.array(self.notes, dtype=str),
                 t0=np.array(float(op.get("t", math.nan))),
                 x0=np.asarray(op.get("x0", []), float), u0=np.asarray(op.get("u0", []), float),
                 y0=np.asarray(op.get("y0", []), float),
                 xdot0=np.asarray(op.get("xdot0", []), float))

    @classmethod
    def from_npz(cls, path) -> "LinearModel":
        with np.load(path, allow_pickle=False) as f:
            op = {"t": float(f["t0"]), "x0": f["x0"], "u0": f["u0"], "y0": f["y0"],
                  "xdot0": f["xdot0"]} if "t0" in f else {}
            return cls(f["A"], f["B"], f["C"], f["D"], [str(s) for s in f["state_names"]],
                       [str(s) for s in f["input_names"]], [str(s) for s in f["output_names"]],
                       float(f["dt"]) if "dt" in f else 0.0,
                       [str(s) for s in f["notes"]] if "notes" in f else [], op)


def close_loop(open_model: LinearModel, loop_input, loop_output) -> LinearModel:
    """Close ``loop_input = loop_output + r`` around an open model whose ``loop_output``
    has no direct feedthrough of ``loop_input``; the new input ``r`` keeps the name."""
    i, o = open_model.input_index(loop_input), open_model.output_index(loop_output)
    if abs(open_model.D[o, i]) > 0:
        raise ValueError("close_loop: the loop has an algebraic path (D != 0)")
    A = open_model.A + np.outer(open_model.B[:, i], open_model.C[o])
    B = open_model.B.copy()
    C = open_model.C + np.outer(open_model.D[:, i], open_model.C[o])
    D = open_model.D.copy()
    return LinearModel(A, B, C, D, open_model.state_names, open_model.input_names,
                       open_model.output_names, open_model.dt,
                       list(open_model.notes) + [f"loop closed: {loop_input} = {loop_output} + r"])
