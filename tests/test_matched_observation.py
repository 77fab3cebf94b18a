"""The lag-matched Kalman observation (systems/matched_observation.py) and the fused
estimator's stacked observation (strategy ``fused``), each against a hand derivation."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_tactile.linear_in_mass import LinearInMassModel, StackedInMassModel
from drake_tactile.sensing import lowpass_coefficient
from drake_tactile.systems.kalman import KalmanMassEstimator
from drake_tactile.systems.matched_observation import (make_matched_observation, matched_filter_matrices,
                                                       rest_state)

DT = 1e-3


def _run(A, B, C, D, state, inputs):
    """The filter's outputs for the input rows u_1, u_2, ... from ``state`` (row k: y_k)."""
    out = []
    for u in inputs:
        out.append(C @ state + D @ u)
        state = A @ state + B @ u
    return np.array(out)


def test_one_step_from_rest_by_hand():
    """From rest on (q0, y0), one position step delta: the two stages pass (1 - a1)(1 - a2) of it,
    the position and velocity outputs are still those of step k-1 (q0, 0), the acceleration is
    the filtered step over dt^2, and the observation moves by the same fraction of its step."""
    f1, f2 = 7.0, 13.0
    a1, a2 = lowpass_coefficient(f1, DT), lowpass_coefficient(f2, DT)
    A, B, C, D = matched_filter_matrices(1, 1, f1, f2, DT)
    q0, y0, dq, dy = 0.4, -2.0, 1e-3, 0.5
    y = _run(A, B, C, D, rest_state([q0], [y0]), [np.array([q0 + dq, y0 + dy])])[0]
    frac = (1 - a1) * (1 - a2)
    assert y[0] == pytest.approx(q0, abs=1e-15)
    assert y[1] == pytest.approx(0.0, abs=1e-9)
    assert y[2] == pytest.approx(frac * dq / DT ** 2, rel=1e-9)
    assert y[3] == pytest.approx(y0 + frac * dy, rel=1e-12)
    # at rest the outputs hold: [q0, 0, 0, y0]
    still = _run(A, B, C, D, rest_state([q0], [y0]), [np.array([q0, y0])] * 5)
    np.testing.assert_allclose(still, np.tile([q0, 0.0, 0.0, y0], (5, 1)), atol=1e-9)


def test_a_linear_observation_of_the_sample_stays_exact_through_the_filter():
    """The lags cancel: with a semi-implicit plant's positions (q_k - q_{k-1} = dt v_k) and an
    observation that is a linear function of the step's state, y_{k-1} = K [q, v, a]_{k-1}
    (e.g. tau = M a + B v + K_q q with constant matrices), the matched observation is the
    same function of the matched sample, y^m = K x^m, to rounding; the station's pairing (the
    positions unfiltered, the velocity through one low-pass, the acceleration through both,
    against the unfiltered observation) is off by the lag."""
    f1, f2 = 20.0, 20.0
    n = 3000
    t = np.arange(n) * DT
    q = np.stack([np.sin(2 * np.pi * 1.3 * t), 0.4 * np.cos(2 * np.pi * 0.7 * t) + 0.1 * t], axis=1)
    v = np.vstack([np.zeros(2), np.diff(q, axis=0) / DT])          # v_k = D q_k
    a = np.vstack([np.diff(v, axis=0) / DT, np.zeros(2)])          # a_k = (v_{k+1} - v_k) / dt
    K = np.array([[0.3, -1.2, 0.05, 0.02, 0.7, 0.1], [2.0, 0.4, -0.3, 0.01, 0.2, 0.9]])
    X = np.hstack([q, v, a])
    y = X @ K.T                                                   # y_k of step k
    A, B, C, D = matched_filter_matrices(2, 2, f1, f2, DT)
    # at t_k the filter reads q_k and the observation of step k-1
    inputs = [np.concatenate([q[k], y[k - 1]]) for k in range(2, n - 1)]
    x0 = np.concatenate([q[1], y[0], q[1], y[0], q[0]])
    out = _run(A, B, C, D, x0, inputs)[300:]
    xm, ym = out[:, :6], out[:, 6:]
    # position and velocity are the sample of step k-1, so the first rows start one step later
    scale = np.abs(ym).max()
    np.testing.assert_allclose(xm @ K.T, ym, atol=1e-7 * scale)
    # the station's pairing, for contrast: q^ unfiltered, v^ through F_1, a^ through both
    b1, b2 = lowpass_coefficient(f1, DT), lowpass_coefficient(f2, DT)
    vh, ah = np.zeros_like(q), np.zeros_like(q)
    for k in range(1, n):
        vh[k] = b1 * vh[k - 1] + (1 - b1) * (q[k] - q[k - 1]) / DT
        ah[k] = b2 * ah[k - 1] + (1 - b2) * (vh[k] - vh[k - 1]) / DT
    station = np.hstack([q[:-1], vh[:-1], ah[1:]])[1000:2500] @ K.T
    assert np.abs(station - y[1000:2500]).max() > 1e-3 * scale


def test_the_diagram_and_its_rest_state_in_a_simulation():
    """The Diagram's ports, and the outputs at rest on constant readings after a Simulator run."""
    matched = make_matched_observation(3, 5, 10.0, 10.0, DT)
    assert [matched.get_input_port(i).get_name() for i in range(2)] == ["position", "observation"]
    assert [matched.get_output_port(i).get_name() for i in range(2)] == ["x", "observation"]
    builder = DiagramBuilder()
    m = builder.AddSystem(matched)
    q0, s0 = np.array([0.1, -0.2, 0.3]), np.linspace(1e-4, 5e-4, 5)
    qs = builder.AddSystem(ConstantVectorSource(q0))
    ss = builder.AddSystem(ConstantVectorSource(s0))
    builder.Connect(qs.get_output_port(), m.GetInputPort("position"))
    builder.Connect(ss.get_output_port(), m.GetInputPort("observation"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = m.GetMyMutableContextFromRoot(sim.get_mutable_context())
    m.GetSubsystemByName("filter").GetMyMutableContextFromRoot(sim.get_mutable_context()) \
        .get_mutable_discrete_state(0).SetFromVector(rest_state(q0, s0))
    sim.AdvanceTo(0.05)
    np.testing.assert_allclose(m.GetOutputPort("x").Eval(ctx), np.concatenate([q0, np.zeros(6)]), atol=1e-9)
    np.testing.assert_allclose(m.GetOutputPort("observation").Eval(ctx), s0, rtol=1e-12)


def test_matched_filter_refuses_bad_arguments():
    with pytest.raises(ValueError, match="cutoffs"):
        matched_filter_matrices(3, 3, 0.0, 10.0, DT)
    with pytest.raises(ValueError, match="n_q, n_obs"):
        matched_filter_matrices(0, 3, 10.0, 10.0, DT)


class _Affine:
    """y = A x + b with a constant confidence c (LWPR's predict API)."""

    def __init__(self, A, b, c):
        self.A, self.b, self.c, self.n_in = np.asarray(A, float), np.asarray(b, float), np.asarray(c, float), 2

    def predict(self, X, return_conf=False):
        Y = np.atleast_2d(X) @ self.A.T + self.b
        return (Y, np.tile(self.c, (len(Y), 1))) if return_conf else Y


def _model(gA, gb, hA, hb, c1, c2, noise, m1=0.005, m2=0.03):
    r1 = _Affine(np.add(gA, np.multiply(m1, hA)), np.add(gb, np.multiply(m1, hb)), c1)
    r2 = _Affine(np.add(gA, np.multiply(m2, hA)), np.add(gb, np.multiply(m2, hb)), c2)
    return LinearInMassModel(r1, r2, m1, m2, noise_var=noise)


def test_fused_update_is_the_closed_form_two_observation_kalman_update():
    """One update of the fused filter (a torque part of 1 output and a pad part of 1 output)
    against the closed form of a scalar state observed twice:
    m+ = (h1 r1 / S1 + h2 r2 / S2 + m / P) / (1/P + h1^2 / S1 + h2^2 / S2),
    which is also the precision-weighted mean of the two single-observation updates' information."""
    torque = _model([[1.0, 0.5]], [0.2], [[3.0, -1.0]], [4.0], [0.02], [0.03], 1e-4)
    pads = _model([[0.01, 0.0]], [1e-3], [[0.0, 0.02]], [0.05], [1e-4], [2e-4], 1e-6)
    fused = StackedInMassModel([torque, pads])
    assert (fused.n_in, fused.n_out) == (2, 2)
    m0, Q0, Omega = 0.012, 1e-2, 1e-6
    system = KalmanMassEstimator(2, m0=m0, Q0=Q0, Omega=Omega, observation_model=fused)
    context = system.CreateDefaultContext()
    x = np.array([0.3, -0.4])
    y = np.array([0.9, 2.6e-3])
    system.x_port.FixValue(context, x)
    system.observation_port.FixValue(context, y)
    context.SetTime(system.time_step)
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    m_next, Q_next = update.get_vector(0).GetAtIndex(0), update.get_vector(1).GetAtIndex(0)
    # by hand: g = gA x + gb, h = hA x + hb; Sigma at m0 (lambda = 0.28)
    lam = (m0 - 0.005) / 0.025
    g1, h1 = 1.0 * 0.3 + 0.5 * -0.4 + 0.2, 3.0 * 0.3 - 1.0 * -0.4 + 4.0
    g2, h2 = 0.01 * 0.3 + 1e-3, 0.02 * -0.4 + 0.05
    S1 = ((1 - lam) * 0.02) ** 2 + (lam * 0.03) ** 2 + 1e-4
    S2 = ((1 - lam) * 1e-4) ** 2 + (lam * 2e-4) ** 2 + 1e-6
    P = Q0 + Omega
    info = 1 / P + h1 ** 2 / S1 + h2 ** 2 / S2
    m_hand = (h1 * (y[0] - g1) / S1 + h2 * (y[1] - g2) / S2 + m0 / P) / info
    assert m_next == pytest.approx(m_hand, rel=1e-12)
    assert Q_next == pytest.approx(1 / info, rel=1e-12)
    # and its information is the sum of the two single-observation filters' (each from the prior)
    infos = []
    for part, j in ((torque, 0), (pads, 1)):
        single = KalmanMassEstimator(1, m0=m0, Q0=Q0, Omega=Omega, observation_model=part)
        c = single.CreateDefaultContext()
        single.x_port.FixValue(c, x)
        single.observation_port.FixValue(c, y[j:j + 1])
        c.SetTime(single.time_step)
        u = single.EvalUniquePeriodicDiscreteUpdate(c)
        infos.append(1 / u.get_vector(1).GetAtIndex(0) - 1 / P)
    assert 1 / Q_next - 1 / P == pytest.approx(sum(infos), rel=1e-10)


def test_stacked_model_refuses_parts_that_do_not_share_x_or_masses():
    a = _model([[1.0, 0.5]], [0.2], [[3.0, -1.0]], [4.0], [0.02], [0.03], 1e-4)
    b = _model([[1.0, 0.5]], [0.2], [[3.0, -1.0]], [4.0], [0.02], [0.03], 1e-4, m2=0.06)
    with pytest.raises(ValueError, match="labelled masses"):
        StackedInMassModel([a, b])
    with pytest.raises(ValueError, match="at least 2"):
        StackedInMassModel([a])
    s = StackedInMassModel([a, a])
    np.testing.assert_allclose(s.noise_var, [1e-4, 1e-4])
    g, h, c1, c2 = s.components(np.array([0.1, 0.2]))
    np.testing.assert_allclose(g, np.repeat(a.components(np.array([0.1, 0.2]))[0], 2))


def test_estimate_series_aligns_every_estimate_with_the_step_it_describes():
    """A trace of exact signals in the trials' alignment (row i logged at t_{i+1}: v_arm = v_{i+1},
    sample and observed_x = step i, position_measured = q_{i+1}) gives causal = kalman = truth
    exactly. The offline estimate (central differences of the filtered positions,
    dataset.offline_estimates) describes the motion half a step later than the plant's
    semi-implicit v_k = (q_k - q_{k-1}) / dt and a_k = (v_{k+1} - v_k) / dt: it equals their
    means over steps k and k + 1 to the 20 Hz filter's gain at 1-2 Hz (1 - 1e-4)."""
    from drake_tactile.figures import estimate_series

    n = 3000
    t = np.arange(n + 2) * DT
    v = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), 0.5 * np.sin(4 * np.pi * t)], axis=1)
    q = np.cumsum(v, axis=0) * DT                              # q_k = q_{k-1} + dt v_k
    a = np.vstack([np.diff(v, axis=0) / DT, np.zeros(3)])      # a_k of step k
    x = np.hstack([q, v, a])
    trace = {"v_arm": v[1:n + 1], "sample": x[:n], "observed_x": x[:n], "position_measured": q[1:n + 1]}
    series = estimate_series(trace, DT, 20.0)
    for name in ("causal", "kalman"):
        np.testing.assert_array_equal(series[name][0], series["truth"][0])
        np.testing.assert_array_equal(series[name][1], series["truth"][1])
    inner = slice(200, -200)
    for i in (0, 1):
        truth = series["truth"][i]
        half_step_later = 0.5 * (truth[:-1] + truth[1:])
        off = series["offline"][i][:-1]
        assert np.abs(off[inner] - half_step_later[inner]).max() < 2e-4 * np.abs(truth).max()
        # and against the truth itself the half step shows: omega dt / 2 of the amplitude
        assert np.abs(off[inner] - truth[:-1][inner]).max() > 2e-3 * np.abs(truth).max()
    with pytest.raises(ValueError, match="position_measured"):
        estimate_series({"v_arm": v}, DT, 20.0)


def test_estimates_figure_cli_draws_a_saved_trace_and_refuses_bad_input(tmp_path):
    """experiments/estimates_figure.py on a run folder of one synthetic trace: 0 and a PNG;
    a joint, window or folder it cannot draw: exit 2 (drake_tactile/cli.py)."""
    import importlib.util
    from pathlib import Path

    import yaml

    spec = importlib.util.spec_from_file_location(
        "estimates_figure", Path(__file__).resolve().parent.parent / "experiments" / "estimates_figure.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    n = 2000
    t = np.arange(n + 2) * DT
    v = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), 0.5 * np.sin(4 * np.pi * t)], axis=1)
    q = np.cumsum(v, axis=0) * DT
    a = np.vstack([np.diff(v, axis=0) / DT, np.zeros(3)])
    x = np.hstack([q, v, a])
    run = tmp_path / "run"
    (run / "traces").mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump({
        "learning": {"torque_input_filter_hz": 20.0, "sensor_input_filter_hz": 10.0},
        "scene": {"plant": {"time_step": DT}}, "control": {"observation_filter_hz": 10.0}}))
    np.savez(run / "traces" / "dynamics_traj0.95_trial0.npz", v_arm=v[1:n + 1], sample=x[:n], observed_x=x[:n],
             position_measured=q[1:n + 1])
    out = tmp_path / "fig.png"
    assert tool.main([str(run), "--out", str(out)]) == 0 and out.stat().st_size > 1000
    for bad in (["--joint", "4"], ["--window", "1.5,1.0"], ["--window", "10,20"], ["--trajectory", "0.9"]):
        assert tool.main([str(run), "--out", str(out)] + bad) == 2
    assert tool.main([str(tmp_path / "missing")]) == 2
