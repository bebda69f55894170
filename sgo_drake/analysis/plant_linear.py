"""The rig alone, linearised at a plant state, and the OF-MPC's discrete-time model.

:func:`linearize_plant` (torque held, inputs ``tau``, ``d``, ``d_load``), the zero-order
hold discretisation, and the OF-MPC linearised through its unconstrained first move
(:func:`ofmpc_linear_model`, :func:`ofmpc_sampled_data_model`); see the module docstring of
:mod:`sgo_drake.analysis.linear`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer

from sgo_drake.analysis.linear_model import LinearizationError, LinearModel
from sgo_drake.analysis.operating_points import (continuous_states_by_path,
                                                 linearize, plant_value, snapshot_time)
from sgo_drake.diagrams.loop import leaf_contexts
from sgo_drake.diagrams.plant import add_plant, descent_equilibrium
from sgo_drake.diagrams.taps import add_error_signals, check_applied_torque, export_signals
from sgo_drake.params import SgoParams, operating_point
from sgo_drake.systems.descent_reference import DescentReference


# --------------------------------------------------------------------------------------
# The plant alone, and the OF-MPC's discrete-time model.


PLANT_INPUTS = ("tau", "d", "d_load")


def linearize_plant(params: SgoParams, scenario, plant: str = "reduced",
                    outputs=("omega", "omega_error", "velocity_error", "force_error"), *,
                    state=None, tau: float | None = None, t: float = 0.0,
                    pressure: float | None = None) -> LinearModel:
    """The rig alone (torque held), inputs ``tau``, ``d``, ``d_load``, at a plant state.

    ``state``: a :class:`~sgo_drake.diagrams.plant.PlantState` or a dict subsystem path ->
    state vector (default: the descent start ``descent_equilibrium``); ``tau`` the torque
    (default: that state's); ``pressure`` the held PAM pressure on the full plant (bar,
    default ``u0``). Outputs as in :func:`analysis_loop` (errors against the
    descent reference at time ``t``). A first-order Taylor model (the descent is not an
    equilibrium).
    """
    from sgo_drake.diagrams.plant import PlantState, set_plant_state

    builder = DiagramBuilder()
    ph = add_plant(builder, params, plant)
    demux = builder.AddNamedSystem("lin_input_demux", Demultiplexer(3, 1))
    builder.ExportInput(demux.get_input_port(), "u")
    for i, name in enumerate(("tau", "drum_disturbance", "load_disturbance")):
        builder.Connect(demux.get_output_port(i), ph.inputs[name])
    if plant == "full":
        u_held = operating_point(params, scenario.a_r).u0 if pressure is None else pressure
        held = builder.AddNamedSystem("pressure_held", ConstantVectorSource([float(u_held)]))
        builder.Connect(held.get_output_port(), ph.inputs["pressure_command"])
    ref = builder.AddNamedSystem("reference", DescentReference(params.rig, scenario.a_r))
    reference = {n: ref.GetOutputPort(n) for n in ("omega_ref", "omega_ref_dot", "force_ref")}
    ports = dict(ph.outputs)
    ports.update(add_error_signals(builder, ph.outputs, reference, params.rig.R))
    for name in outputs:
        if name not in ports:
            raise ValueError(f"plant output {name!r} is invalid: allowed outputs are "
                             f"{', '.join(sorted(ports))}")
    export_signals(builder, ports, outputs, ph.outputs["omega"], "lin_output_mux")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    ctx.SetTime(t)
    if state is None or isinstance(state, PlantState):
        st = descent_equilibrium(params, scenario.a_r, scenario.h) if state is None else state
        set_plant_state(ph, ctx, st)
        tau = st.tau if tau is None else tau
    else:
        for path, leaf, sub in leaf_contexts(diagram, ctx):
            if sub.num_continuous_states():
                sub.SetContinuousState(np.asarray(state[path], float))
        if tau is None:
            raise ValueError("linearize_plant: give tau with a state dict")
    diagram.GetInputPort("u").FixValue(ctx, [tau, 0.0, 0.0])
    return linearize(diagram, ctx, "u", "y", allow_non_equilibrium=True,
                     input_names=list(PLANT_INPUTS), output_names=list(outputs) + ["guard"],
                     guarded=True)


def discretize_zoh(model: LinearModel, h: float) -> LinearModel:
    """Zero-order-hold discretisation at period ``h`` (exact for held inputs)."""
    n, m = model.B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = model.A * h
    M[:n, n:] = model.B * h
    E = scipy.linalg.expm(M)
    return LinearModel(E[:n, :n], E[:n, n:], model.C, model.D, model.state_names,
                       model.input_names, model.output_names, h,
                       list(model.notes) + [f"zero-order-hold discretisation at h = {h:g} s"],
                       dict(model.operating_point))


OFMPC_OUTPUTS = ("tau", "tau_command", "omega_hat", "d_hat")


def _ofmpc_parts(params, scenario, plant, nominal, inputs, outputs, break_signal,
                 applied_torque, closed_loop, context):
    """(law, continuous plant model, its outputs, notes, t0, allowed inputs) of the OF-MPC."""
    from sgo_drake.diagrams.baseline_controllers import ofmpc_run_params
    from sgo_drake.systems.of_mpc_controller import OutputFeedbackMpcController

    check_applied_torque(applied_torque)
    nominal = params if nominal is None else nominal
    law = OutputFeedbackMpcController(nominal.rig, ofmpc_run_params(nominal),
                                      nominal.limits).unconstrained_gain()
    v_name = "tau" if break_signal == "tau" else "tau_in"
    allowed = (v_name, "d", "d_load")
    for name in inputs:
        if name not in allowed:
            raise ValueError(f"OF-MPC model input {name!r} is invalid: allowed inputs are "
                             f"{', '.join(allowed)}")
    ctrl_out = OFMPC_OUTPUTS + (("tau_return",) if break_signal == "tau" else ())
    plant_out = [o for o in outputs if o not in ctrl_out]
    plant_outputs = ["omega"] + [o for o in plant_out if o != "omega"]
    notes = ["OF-MPC linearised through its unconstrained first move (no active torque "
             "bound)"]
    t0 = 0.0
    state = None
    tau0 = None
    if closed_loop is not None and context is not None:
        t0 = float(context.get_time())
        state = continuous_states_by_path(closed_loop.diagram, context)
        tau0 = plant_value(closed_loop, context, "tau")
        snap = snapshot_time(closed_loop, context)
        if snap is not None:
            notes.append(f"plant linearised at the snapshot of the trajectory at t = {snap:g} s")
    pc = linearize_plant(params, scenario, plant, plant_outputs, state=state, tau=tau0, t=t0)
    return law, pc, plant_outputs, notes, t0, allowed


@dataclass
class SampledDataModel:
    """Exact fundamental-frequency response of the sampled OF-MPC loop to continuous inputs.

    The plant is continuous, the controller acts at ``t_k = k h``. For an input
    ``U e^{j w t}`` the measurement samples are ``omega_k = P_c,omega(jw) U + P_d(z) tau``
    (``P_d``: zero-order-hold discretisation, ``z = e^{j w h}``), the observer reads the
    applied torque ``z^-1 tau + V`` at ``t_k`` (``V``: the ``tau_in`` part, plant side),
    and a continuous output's component at ``w`` is
    ``P_c,y(jw) U + P_c,y,tau(jw) Z(jw) tau`` with ``Z = (1 - e^{-jwh}) / (j w h)``, the
    fundamental of the staircase (aliases at ``w + 2 pi n / h`` are left out: that is what
    a sine fit at ``w`` measures). Same ``frequency_response`` / ``transfer`` interface as
    :class:`LinearModel` for SISO use.
    """

    law: object
    plant: LinearModel  # continuous, inputs (tau, d, d_load), outputs: omega first
    input_names: list
    output_names: list
    applied_torque: str = "plant"
    notes: list = field(default_factory=list)

    @property
    def dt(self) -> float:
        return self.law.period

    is_discrete = False  # its responses are functions of j w (continuous inputs/outputs)

    def _solve(self, w: float):
        law, pc = self.law, self.plant
        h = law.period
        z = np.exp(1j * w * h)
        Pc = pc.evaluate(np.array([1j * w]))[:, :, 0]  # (p, 3)
        if getattr(self, "_pd", None) is None:
            self._pd = discretize_zoh(pc, h)
        Phi, Gam = self._pd.A, self._pd.B
        n = Phi.shape[0]
        Pd = pc.C[0] @ np.linalg.solve(z * np.eye(n) - Phi, Gam[:, 0])
        Zh = (1 - np.exp(-1j * w * h)) / (1j * w * h) if w > 0 else 1.0
        K1, K2, K3 = law.K_state[0]
        Am, Bm, Cm, L = law.A, law.B[:, 0], law.C[0], law.L[:, 0]
        IL = np.eye(2) - np.outer(L, Cm)
        return z, Pc, Pd, Zh, (K1, K2, K3), Am, Bm, L, IL

    def response(self, w: float, input, output) -> complex:
        z, Pc, Pd, Zh, (K1, K2, K3), Am, Bm, L, IL = self._solve(float(w))
        u = np.zeros(3)
        u[("tau_in", "d", "d_load").index(input)] = 1.0
        W = Pc[0] @ u
        V = 1.0 if (input == "tau_in" and self.applied_torque == "plant") else 0.0
        # unknowns q = (omega_hat, d_hat, tau)
        M = np.zeros((3, 3), complex)
        rhs = np.zeros(3, complex)
        M[:2, :2] = np.eye(2) - IL @ Am / z
        M[:2, 2] = -(IL @ Bm) / z - L * Pd
        rhs[:2] = IL @ Bm * V + L * W
        M[2] = [-K1, -K2, 1.0 - K3 / z]
        q = np.linalg.solve(M, rhs)
        tau = q[2]
        if output in self.plant.output_names:
            k = self.plant.output_names.index(output)
            return complex(Pc[k] @ u + Pc[k, 0] * Zh * tau)
        if output == "tau":
            return complex(Zh * tau + (1.0 if input == "tau_in" else 0.0))
        if output == "tau_command":
            return complex(Zh * tau)
        if output == "d_hat":
            return complex(Zh * q[1])
        if output == "omega_hat":
            return complex(Zh * q[0])
        raise KeyError(f"no output {output!r}; outputs are {', '.join(self.output_names)}")

    def frequency_response(self, freq, input=None, output=None) -> np.ndarray:
        input = self.input_names[0] if input is None else input
        output = self.output_names[0] if output is None else output
        w = np.atleast_1d(np.asarray(freq, float))
        out = np.array([self.response(x, input, output) for x in w])
        return out if np.ndim(freq) else out[0]

    def transfer(self, output=None, input=None):
        return lambda w: self.frequency_response(w, input, output)


def ofmpc_sampled_data_model(params: SgoParams, scenario, plant: str = "reduced", *,
                             nominal: SgoParams | None = None,
                             outputs=("omega_error", "velocity_error", "force_error", "tau"),
                             applied_torque: str = "plant", closed_loop=None,
                             context=None) -> SampledDataModel:
    """The OF-MPC closed loop's exact response to continuous sinusoids
    (:class:`SampledDataModel`), inputs ``tau_in``, ``d``, ``d_load``."""
    inputs = ("tau_in", "d", "d_load")
    law, pc, plant_outputs, notes, _, _ = _ofmpc_parts(
        params, scenario, plant, nominal, inputs, outputs, None, applied_torque,
        closed_loop, context)
    return SampledDataModel(law, pc, list(inputs), list(outputs), applied_torque,
                            notes + ["sampled-data fundamental response (continuous inputs "
                                     "and outputs, controller at t_k)"])


def ofmpc_linear_model(params: SgoParams, scenario, plant: str = "reduced", *,
                       nominal: SgoParams | None = None, inputs=("tau_in", "d", "d_load"),
                       outputs=("omega_error", "velocity_error", "force_error", "tau"),
                       break_signal: str | None = None, applied_torque: str = "plant",
                       closed_loop=None, context=None) -> LinearModel:
    """Discrete-time linear model (``dt = h``) of the OF-MPC descent loop.

    The OF-MPC without active bounds is the linear law of
    ``OutputFeedbackMpcController.unconstrained_gain()`` (first move ``K``, estimator
    ``L`` on the model ``A, B, C``), executed at ``t_k = k h``. The plant (linearised by
    Drake at the operating point: the plant states of ``context`` if given, else the
    descent start) is discretised with a zero-order hold at ``h``. State
    ``[plant states, omega_hat, d_hat, tau]`` at ``t_k`` just after the update, where
    ``tau`` is the command held over ``[t_k, t_k+1)``::

        x[k+1]     = Phi x[k] + Gamma (tau_a[k], d[k], d_load[k])
        x_hat[k+1] = (I - L C)(A x_hat[k] + B tau_m[k]) + L omega[k+1]
        tau[k+1]   = K_state (omega_hat[k+1], d_hat[k+1], tau[k])

    with ``tau_a = tau + tau_in`` (closed) or the input ``tau`` (``break_signal="tau"``,
    output ``tau_return = tau``), and ``tau_m`` the measured applied torque
    (``applied_torque`` side). References enter affinely and are left out (deviations).
    Outputs: plant signals at ``t_k+`` and :data:`OFMPC_OUTPUTS`.
    """
    if break_signal not in (None, "tau"):
        raise LinearizationError("the OF-MPC's discrete model is broken at 'tau' only")
    law, pc, plant_outputs, notes, t0, allowed = _ofmpc_parts(
        params, scenario, plant, nominal, inputs, outputs, break_signal, applied_torque,
        closed_loop, context)
    h = law.period
    notes = notes + [f"h = {h:g} s; plant discretised with a zero-order hold; outputs "
                     "sampled at t_k+; inputs held over [t_k, t_k+1) (the observer reads the "
                     "applied torque of that interval at t_k+1)"]
    pd = discretize_zoh(pc, h)
    n = pd.A.shape[0]
    c_w = pd.C[0]
    if np.any(pd.D[0] != 0):
        raise LinearizationError("the measured speed has direct feedthrough: the OF-MPC "
                                 "model assumes it has none")
    K1, K2, K3 = law.K_state[0]
    Am, Bm, Cm, L = law.A, law.B[:, 0], law.C, law.L[:, 0]
    N = n + 3  # [x, omega_hat, d_hat, tau]
    iw, idh, itau = n, n + 1, n + 2
    # plant inputs (tau_a, d, d_load) = Pz Z + Pu U with U = (v, d, d_load)
    Pz = np.zeros((3, N))
    Pu = np.eye(3)
    if break_signal is None:
        Pz[0, itau] = 1.0  # tau_a = tau + tau_in
    # measured applied torque
    Mz = Pz[0].copy() if applied_torque == "plant" else np.eye(N)[itau]
    Mu = Pu[0].copy() if applied_torque == "plant" else np.zeros(3)
    Xz = np.hstack([pd.A, np.zeros((n, 3))]) + pd.B @ Pz
    Xu = pd.B @ Pu
    S = np.zeros((2, N))
    S[:, [iw, idh]] = np.eye(2)
    pred_z = Am @ S + np.outer(Bm, Mz)
    pred_u = np.outer(Bm, Mu)
    IL = np.eye(2) - np.outer(L, Cm[0])
    xh_z = IL @ pred_z + np.outer(L, c_w @ Xz)
    xh_u = IL @ pred_u + np.outer(L, c_w @ Xu)
    tau_z = K1 * xh_z[0] + K2 * xh_z[1] + K3 * np.eye(N)[itau]
    tau_u = K1 * xh_u[0] + K2 * xh_u[1]
    Ad = np.vstack([Xz, xh_z, tau_z])
    Bd = np.vstack([Xu, xh_u, tau_u])

    rows_C, rows_D = [], []
    for name in outputs:
        if name in plant_outputs:
            k = plant_outputs.index(name)
            rows_C.append(np.concatenate([pd.C[k], np.zeros(3)]) + pd.D[k] @ Pz)
            rows_D.append(pd.D[k] @ Pu)
        elif name == "tau":
            rows_C.append(Pz[0])
            rows_D.append(Pu[0])
        elif name in ("tau_command", "tau_return"):
            rows_C.append(np.eye(N)[itau])
            rows_D.append(np.zeros(3))
        elif name == "omega_hat":
            rows_C.append(np.eye(N)[iw])
            rows_D.append(np.zeros(3))
        elif name == "d_hat":
            rows_C.append(np.eye(N)[idh])
            rows_D.append(np.zeros(3))
        else:
            raise ValueError(f"OF-MPC model output {name!r} is invalid")
    cols = [allowed.index(n_) for n_ in inputs]
    C = np.array(rows_C).reshape(len(outputs), N)
    D = np.array(rows_D).reshape(len(outputs), 3)[:, cols]
    names = pd.state_names + ["ofmpc.omega_hat", "ofmpc.d_hat", "ofmpc.tau"]
    if break_signal:
        notes.append(f"loop broken at 'tau'; tau_applied measured on the {applied_torque} side")
    op = {"t": t0, "x0": np.zeros(0), "u0": np.zeros(len(inputs)), "y0": np.zeros(len(outputs)),
          "xdot0": np.zeros(0)}
    return LinearModel(Ad, Bd[:, cols], C, D, names, list(inputs), list(outputs), h, notes, op)
