"""Closed-loop stability of a test diagram, from finite differences of Drake's own steps.

A controller that reads a sensor the plant's response to its own torque drives closes a
discrete feedback loop; if the loop's gain exceeds one at some frequency with the wrong
phase, the torque chatters. Three measurements, each a finite difference of the systems'
own discrete updates (no model of them is assumed):

* :func:`one_step_jacobian` -- the whole closed-loop diagram's one-step map
  x_{k+1} = F(x_k) (every discrete state: plant, sensing latches and filters, controllers)
  linearised at a context; its eigenvalues (:func:`modes`) are the loop's local modes, and
  a real eigenvalue below -1 is a divergence at the sample rate (period-2 chatter).
* :func:`impulse_response` -- an open-loop system's response h_n = d y_{k+n} / d u_k to a
  one-step pulse on an input (here: the station's ``tactile.s`` after n steps per newton
  metre of ``arm.actuation`` in step k, the other inputs held).
* :func:`nyquist_gain` -- the loop through a sensitivity L = d tau / d y closed around that
  response, G = L H(z) with H(z) = sum_n h_n z^-n, at z = -1 (the sample rate's Nyquist
  frequency). With tau = L y the closed loop's poles solve det(I - L H(z)) = 0, so a real
  eigenvalue of G reaching +1 puts a pole at z = -1: the loop chatters at the sample rate.

:func:`physical_tactile_sensitivity` is the pads' physics d tau / d s = -kappa J_G^T R_WG E^T
(pad i's spring force kappa s_i along its axis e_i, acting through the grasp centre G at
which every pad axis points, carried to the arm joints by the translational Jacobian J_G;
:func:`drake_tactile.tactile_physics.spring_torque_matrix`), the slope against which a
learned map's d tau / d s is compared.
"""

from __future__ import annotations

import numpy as np

__all__ = ["discrete_state", "set_discrete_state", "one_step_jacobian", "modes", "sample_rate_radius",
           "impulse_response", "nyquist_gain", "physical_tactile_sensitivity"]


def discrete_state(context) -> np.ndarray:
    """Every discrete state group of ``context``, concatenated (group order)."""
    ds = context.get_discrete_state()
    return np.concatenate([ds.get_vector(i).CopyToVector() for i in range(ds.num_groups())]) \
        if ds.num_groups() else np.zeros(0)


def set_discrete_state(context, x: np.ndarray) -> None:
    """Sets every discrete state group of ``context`` from the concatenation ``x``."""
    ds = context.get_discrete_state()
    i = 0
    for g in range(ds.num_groups()):
        n = ds.get_vector(g).size()
        context.SetDiscreteState(g, x[i:i + n])
        i += n
    if i != len(x):
        raise ValueError(f"discrete state has {i} entries, got {len(x)}")


def _updated(system, context) -> np.ndarray:
    values = system.EvalUniquePeriodicDiscreteUpdate(context)
    return np.concatenate([values.get_vector(i).CopyToVector() for i in range(values.num_groups())])


def _steps_for(x: np.ndarray, rel_eps: float, abs_eps) -> np.ndarray:
    abs_eps = np.broadcast_to(np.asarray(abs_eps, dtype=float), x.shape)
    return np.maximum(rel_eps * np.abs(x), abs_eps)


def one_step_jacobian(system, context, *, rel_eps: float = 1e-6, abs_eps=1e-8, skip=None) -> np.ndarray:
    """d x_{k+1} / d x_k of ``system``'s unique periodic discrete update (every discrete
    state group) at ``context``, by central differences (step rel_eps |x_i| or abs_eps,
    whichever is larger). ``skip``: indices left unperturbed (their column is zero), e.g. a
    noise source's state. ``context`` is left as it was."""
    x0 = discrete_state(context)
    work = context.Clone()
    h = _steps_for(x0, rel_eps, abs_eps)
    J = np.zeros((x0.size, x0.size))
    skip = set() if skip is None else set(int(i) for i in skip)
    for i in range(x0.size):
        if i in skip:
            continue
        x = x0.copy()
        x[i] = x0[i] + h[i]
        set_discrete_state(work, x)
        plus = _updated(system, work)
        x[i] = x0[i] - h[i]
        set_discrete_state(work, x)
        minus = _updated(system, work)
        J[:, i] = (plus - minus) / (2.0 * h[i])
    return J


def modes(J: np.ndarray) -> np.ndarray:
    """The eigenvalues of a one-step Jacobian, largest magnitude first."""
    lam = np.linalg.eigvals(J)
    return lam[np.argsort(-np.abs(lam))]


def sample_rate_radius(eigenvalues: np.ndarray) -> float:
    """The largest |lambda| among the eigenvalues with a negative real part (modes that
    alternate sign step to step); above one, the loop diverges at the sample rate."""
    neg = [abs(v) for v in eigenvalues if v.real < 0]
    return float(max(neg)) if neg else 0.0


def impulse_response(system, context, input_port, output_port, n_steps: int, *, eps: float = 1e-4,
                     u0: np.ndarray | None = None) -> np.ndarray:
    """h (n_steps, n_out, n_in): h[n-1] = d y(after n updates) / d u (held during the first
    update only, then back at ``u0``) of ``system`` started at ``context`` (a standalone
    context of ``system``, whose ``input_port`` is fixed here; other inputs as fixed by the
    caller). Central differences of size ``eps``; ``u0`` defaults to the value fixed on the
    port. ``context`` is left as it was."""
    if u0 is None:
        u0 = input_port.Eval(context)
    u0 = np.asarray(u0, dtype=float)
    n_in, n_out = u0.size, output_port.size()
    h = np.zeros((n_steps, n_out, n_in))
    dt = system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec()
    for j in range(n_in):
        runs = []
        for sign in (1.0, -1.0):
            work = context.Clone()
            t0 = work.get_time()
            ys = []
            for n in range(n_steps):
                u = u0.copy()
                if n == 0:
                    u[j] += sign * eps
                input_port.FixValue(work, u)
                x_next = _updated(system, work)
                set_discrete_state(work, x_next)
                work.SetTime(t0 + (n + 1) * dt)
                ys.append(output_port.Eval(work).copy())
            runs.append(np.array(ys))
        h[:, :, j] = (runs[0] - runs[1]) / (2.0 * eps)
    return h


def nyquist_gain(L: np.ndarray, h: np.ndarray) -> np.ndarray:
    """G = sum_n L h_n (-1)^n (n = 1 .. len(h)): the loop gain at the Nyquist frequency of
    tau_{k+n} = ... + L y_{k+n} closed around the impulse response ``h`` (from
    :func:`impulse_response`). The loop chatters at the sample rate once G has a real
    eigenvalue of +1 or more (I - G singular: a closed-loop pole at z = -1)."""
    signs = (-1.0) ** np.arange(1, len(h) + 1)
    return np.einsum("n,ij,njk->ik", signs, L, h)


def physical_tactile_sensitivity(scene, plant_context) -> np.ndarray:
    """The pads' physical d tau / d s (n_arm x n_pads) at the configuration in
    ``plant_context``: :func:`drake_tactile.tactile_physics.spring_torque_matrix`."""
    from drake_tactile.tactile_physics import spring_torque_matrix

    return spring_torque_matrix(scene, plant_context)


# ----------------------------------------------------------------------------- along a trial


def torque_jitter(tau: np.ndarray) -> np.ndarray:
    """|tau_k - (tau_{k-1} + tau_{k+1}) / 2| per step and joint (rows 1 .. n-2 of ``tau``):
    the second difference, which a smooth torque keeps near zero and a period-2 chatter of
    amplitude A makes 2 A."""
    tau = np.asarray(tau, dtype=float)
    return np.abs(tau[1:-1] - 0.5 * (tau[:-2] + tau[2:]))


def _station_copy(station, root_context):
    """A standalone context of the rig's station with the rig's station state (time, state,
    parameters: the object's mass), its inputs free to fix."""
    sub = station.system.GetMyContextFromRoot(root_context)
    ctx = station.system.CreateDefaultContext()
    ctx.SetTimeStateAndParametersFrom(sub)
    return ctx


def analyse_trial(config, models, strategy: str, trajectory: float, trial: int = 0, *, every: int = 50,
                  response_steps: int = 40, sensitivity=None, progress=None) -> dict:
    """One test trial of ``strategy`` (as :func:`~drake_tactile.experiment.run_test_trial`
    runs it), with the loop analysed at every ``every``-th step k: the whole diagram's
    one-step modes, the station's impulse response from arm.actuation to tactile.s
    (``response_steps`` steps), the learned map's d tau / d s and its support
    (``sensitivity(k, x_d, s) -> (L (3, 5), activations or None)``, None for a strategy
    without one; ``support``: the smallest over outputs of the largest receptive-field
    activation at the query) and the pads' physical d tau / d s, and the Nyquist loop gains
    of both. Returns arrays by name (the traces' ``tau`` included)."""
    from drake_tactile.trials import mass_schedule, trial_seed
    from drake_tactile.simulation import run_trial
    from drake_tactile.rig import build_rig, reset_rig
    from drake_tactile.trajectories import joint_trajectory

    from drake_tactile.strategies import check_strategy

    if config.control.estimator_period_steps > 1 and check_strategy(strategy).estimates_mass:
        raise ValueError(f"the loop analysis takes one periodic update a step; {strategy!r} with "
                         f"control.estimator_period_steps = {config.control.estimator_period_steps} updates every "
                         "N steps (set it to 1)")
    jt = joint_trajectory(config.task, trajectory, config.trajectory)
    n_steps = jt.n_steps if config.test_steps <= 0 else min(jt.n_steps, config.test_steps)
    masses = mass_schedule(config, jt.n_steps)[:n_steps]
    rig = build_rig(strategy, config, jt, models)
    reset_rig(rig, config, masses[0], trial_seed(config, trial))
    station, scene = rig.station, rig.station.scene
    act, s_port = station.GetInputPort("arm.actuation"), station.GetOutputPort("tactile.s")
    push = station.GetInputPort("object.external_force")
    rows = {k: [] for k in ("step", "spectral_radius", "sample_rate_radius", "nyquist_learned",
                            "nyquist_learned_radius", "nyquist_physical", "nyquist_physical_radius",
                            "sensitivity_ratio", "response_norm", "support")}
    mats = {"L": [], "P": [], "h": [], "eigenvalues": []}

    def analyse(k):
        if k % every or k >= n_steps:
            return
        context = rig.simulator.get_context()
        work = context.Clone()
        station.set_object_mass(work, masses[k])
        lam = modes(one_step_jacobian(rig.diagram, work))
        st = _station_copy(station, work)
        sub = station.system.GetMyContextFromRoot(work)
        act.FixValue(st, act.Eval(sub))  # tau_k, the torque the plant gets in step k
        push.FixValue(st, push.Eval(sub) if push.HasValue(sub) else np.zeros(3))
        h = impulse_response(station.system, st, act, s_port, response_steps)
        P = physical_tactile_sensitivity(scene, station.plant_context(work))
        s_now = s_port.Eval(sub)
        L = w = None
        if sensitivity is not None:
            L, w = sensitivity(k, rig.x_desired[k], s_now)
            L = np.asarray(L, dtype=float)
        G_p = nyquist_gain(P, h)
        rows["step"].append(k)
        rows["spectral_radius"].append(float(abs(lam[0])))
        rows["sample_rate_radius"].append(sample_rate_radius(lam))
        rows["nyquist_physical"].append(float(np.max(np.linalg.eigvals(G_p).real)))
        rows["nyquist_physical_radius"].append(float(max(abs(np.linalg.eigvals(G_p)))))
        rows["response_norm"].append(float(np.linalg.norm(h[:5], axis=(1, 2)).max()))
        if L is not None:
            G_l = nyquist_gain(L, h)
            rows["nyquist_learned"].append(float(np.max(np.linalg.eigvals(G_l).real)))
            rows["nyquist_learned_radius"].append(float(max(abs(np.linalg.eigvals(G_l)))))
            rows["sensitivity_ratio"].append(float(np.linalg.norm(L) / np.linalg.norm(P)))
            mats["L"].append(L)
            if w is not None:
                rows["support"].append(float(np.min(w)))
        mats["P"].append(P)
        mats["h"].append(h)
        mats["eigenvalues"].append(lam[:8])
        if progress is not None:
            progress(k)

    analyse(0)
    run_trial(rig.simulator, rig.station, n_steps, lambda k, t: masses[k], on_chunk=analyse)
    logs = {name: lg.FindLog(rig.simulator.get_context()) for name, lg in rig.loggers.items()}
    tau = logs["tau"].data().T[1:n_steps + 1]
    out = {k: np.asarray(v, dtype=float) for k, v in rows.items() if v}
    out.update({k: np.asarray(v) for k, v in mats.items() if v})
    out.update(tau=tau, t=np.arange(1, n_steps + 1) * config.scene.time_step, m_true=masses,
               s=logs["s"].data().T[1:n_steps + 1])
    return out


def summarize_analysis(data: dict, tail: int = 2000, window: int = 100) -> dict:
    """Figures of :func:`analyse_trial`'s arrays: the torque jitter's s.d. (of the signed
    second difference) per joint over the last ``tail`` steps and over the first ``tail``;
    the step at which the trailing ``window``-step RMS jitter of the worst joint first
    exceeds 10x its median over the first ``tail`` steps (chatter onset; None if never);
    the closed loop's largest spectral radius (its step and frequency) and the fraction of
    analysed steps with a mode growing faster than 0.1 % a step; the largest loop figures
    and the first analysed step where each exceeds 1."""
    tau = np.asarray(data["tau"], dtype=float)
    second = tau[1:-1] - 0.5 * (tau[:-2] + tau[2:])
    out = {"jitter_sd_last": np.std(second[-tail:], axis=0).tolist(),
           "jitter_sd_first": np.std(second[:tail], axis=0).tolist()}
    j = int(np.argmax(out["jitter_sd_last"]))
    sq = np.convolve(second[:, j] ** 2, np.ones(window) / window, mode="full")[:len(second)]
    rms = np.sqrt(sq)
    base = np.median(rms[window:tail])
    above = np.nonzero(rms > 10 * base)[0]
    above = above[above >= window]
    out["chatter_joint"] = j
    out["chatter_onset_step"] = int(above[0] + 1) if above.size else None
    steps = np.asarray(data["step"], dtype=int)
    radius = np.asarray(data["spectral_radius"], dtype=float)
    worst = int(np.argmax(radius))
    out["spectral_radius_max"] = float(radius[worst])
    out["spectral_radius_max_step"] = int(steps[worst])
    dt = float(data["t"][1] - data["t"][0])
    if "eigenvalues" in data:
        out["spectral_radius_max_hz"] = float(abs(np.angle(np.asarray(data["eigenvalues"])[worst][0])) / (2 * np.pi * dt))
    out["growing_fraction"] = float(np.mean(radius > 1.001))
    if "support" in data:
        w = np.asarray(data["support"], dtype=float)
        out["support_median"] = float(np.median(w))
        unsupported = np.nonzero(w < 1e-3)[0]
        out["unsupported_fraction"] = float(unsupported.size / w.size)
        out["first_unsupported_step"] = int(steps[unsupported[0]]) if unsupported.size else None
    for key in ("sample_rate_radius", "nyquist_learned", "nyquist_physical", "sensitivity_ratio"):
        if key in data:
            v = np.asarray(data[key], dtype=float)
            out[f"{key}_max"] = float(v.max())
            out[f"{key}_median"] = float(np.median(v))
            over = np.nonzero(v > 1.0)[0]
            out[f"{key}_first_above_1_step"] = int(steps[over[0]]) if over.size else None
    return out
