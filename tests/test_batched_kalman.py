"""The batched rig's K-lane mass filter against K single filters, bit for bit: the compiled
lanes update (one batched prediction for all K) against the single filter's compiled update,
and the LeafSystem in a diagram against K KalmanMassEstimators fed the same inputs, a lane
with a non-finite input going the single filter's general way."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_tactile.linear_in_mass import LinearInMassModel, StackedInMassModel
from drake_tactile.systems.batched_kalman import BatchedKalmanMassEstimator, lwpr_kalman_update_lanes
from drake_tactile.systems.kalman import KalmanMassEstimator, MassPrior, lwpr_kalman_update
from test_kalman_fused import _fit  # the same small LWPR fits

M1, M2, DT = 0.005, 0.03, 1e-3


@pytest.fixture(scope="module")
def model():
    return LinearInMassModel(_fit(4, 3, 0.0, 1), _fit(4, 3, 0.5, 2), M1, M2, noise_var=np.array([1e-4, 2e-4, 3e-4]))


def test_the_lanes_update_is_each_lanes_single_update(model):
    rng = np.random.default_rng(5)
    K = 6
    X = np.vstack([rng.uniform(-1, 1, size=(K - 1, 4)), [[25.0, -30.0, 28.0, 0.0]]])  # the last: no RF near
    Y = rng.normal(0.3, 0.2, size=(K, 3))
    m = rng.uniform(M1, M2, size=K)
    Q = rng.uniform(1e-6, 1e-4, size=K)
    p1, p2, m1, m2 = model.lwpr_pair()
    m_out, Q_out, status = np.empty(K), np.empty(K), np.empty(K, dtype=np.int64)
    assert lwpr_kalman_update_lanes(p1, p2, X, Y, m, Q, 1e-7, m1, m2, model.noise_var, -np.inf, m_out, Q_out, status)
    out, xn, tmp, qbuf, cbuf = model.work_buffers()
    for i in range(K):
        s, m_i, Q_i = lwpr_kalman_update(p1, p2, X[i], Y[i], m[i], Q[i], 1e-7, m1, m2, model.noise_var, out, xn, tmp,
                                         qbuf, cbuf)
        assert status[i] == s == 0
        assert m_out[i] == m_i and Q_out[i] == Q_i  # bit for bit
    # a non-finite sample fails the batched prediction: every lane then goes its own way
    X[2, 1] = np.nan
    assert not lwpr_kalman_update_lanes(p1, p2, X, Y, m, Q, 1e-7, m1, m2, model.noise_var, -np.inf, m_out, Q_out,
                                        status)
    assert list(status) == [1] * K


@pytest.fixture(scope="module")
def stacked(model):
    pads = LinearInMassModel(_fit(4, 2, 0.1, 3), _fit(4, 2, 0.4, 4), M1, M2, noise_var=np.array([5e-5, 1e-4]))
    return StackedInMassModel([model, pads])


def test_a_stacked_model_takes_the_compiled_lanes_and_matches_k_single_filters(stacked):
    """fused's stacked model: the single filter's general (Python) path per lane against the
    batched filter's compiled one, bit for bit."""
    rng = np.random.default_rng(11)
    xs = list(rng.uniform(-0.8, 0.8, size=(3, 4)))
    ys = list(rng.normal(0.3, 0.1, size=(3, 5)))
    priors = [MassPrior(0.012 + 0.005 * k, 2e-4) for k in range(3)]
    est = BatchedKalmanMassEstimator(3, stacked, time_step=DT)
    est._X[:] = np.array(xs)
    assert est._parts is not None and est._predict_parts()  # the compiled path applies
    assert _run(stacked, xs, ys, 30, True, priors, n_obs=5) == _run(stacked, xs, ys, 30, False, priors, n_obs=5)


def _run(model, xs, ys, steps, batched, priors, n_obs=3):
    builder = DiagramBuilder()
    K = len(xs)
    if batched:
        est = builder.AddSystem(BatchedKalmanMassEstimator(K, model, time_step=DT, m0=0.01, Q0=1e-4, Omega=1e-8))
        x_ports, y_ports = est.x_ports, est.observation_ports
        outs = list(zip(est.mass_ports, est.mass_variance_ports))
    else:
        ests = [builder.AddSystem(KalmanMassEstimator(n_obs, time_step=DT, m0=0.01, Q0=1e-4, Omega=1e-8,
                                                      observation_model=model)) for _ in range(K)]
        x_ports, y_ports = [e.x_port for e in ests], [e.observation_port for e in ests]
        outs = [(e.mass_port, e.mass_variance_port) for e in ests]
    for k in range(K):
        builder.Connect(builder.AddSystem(ConstantVectorSource(xs[k])).get_output_port(), x_ports[k])
        builder.Connect(builder.AddSystem(ConstantVectorSource(ys[k])).get_output_port(), y_ports[k])
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    if batched:
        for k, prior in enumerate(priors):
            est.set_initial(est.GetMyMutableContextFromRoot(ctx), k, prior)
    else:
        for e, prior in zip(ests, priors):
            e.set_initial(e.GetMyMutableContextFromRoot(ctx), prior)
    sim.AdvanceTo(steps * DT)
    return [(p.Eval(diagram.GetSubsystemContext(p.get_system(), ctx))[0],
             v.Eval(diagram.GetSubsystemContext(v.get_system(), ctx))[0]) for p, v in outs]


def test_the_system_is_k_single_filters(model):
    rng = np.random.default_rng(7)
    xs = list(rng.uniform(-0.8, 0.8, size=(4, 4)))
    ys = list(rng.normal(0.3, 0.1, size=(4, 3)))
    priors = [MassPrior(0.01 + 0.004 * k, 1e-4 * (k + 1)) for k in range(4)]
    batched = _run(model, xs, ys, 40, True, priors)
    single = _run(model, xs, ys, 40, False, priors)
    assert batched == single  # every lane's (m, Q), bit for bit
    assert len({m for m, _ in batched}) == 4 and all(m != p.m0 for (m, _), p in zip(batched, priors))


def test_a_lane_with_a_non_finite_input_raises_as_the_single_filter(model):
    xs = [np.zeros(4), np.zeros(4)]
    ys = [np.full(3, 0.3), np.array([0.3, np.inf, 0.3])]
    priors = [MassPrior(0.01, 1e-4)] * 2
    with pytest.raises(RuntimeError, match="non-finite observation"):
        _run(model, xs, ys, 3, False, priors)
    with pytest.raises(RuntimeError, match="non-finite observation"):
        _run(model, xs, ys, 3, True, priors)
