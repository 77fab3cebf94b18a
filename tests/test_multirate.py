"""Multi-rate estimation (``control.estimator_period_steps``): the C++ sample buffer, the
batched updates against the per-step filters and a closed form, and the whole rig's
estimate against the per-step filter replayed on the rig's own logged samples."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem

from drake_tactile.config import ExperimentConfig, check_config, ConfigError
from drake_tactile.linear_in_mass import LinearInMassModel
from drake_tactile.lwpr import LWPR
from drake_tactile.resolve import resolve
from drake_tactile.rig import build_rig, reset_rig
from drake_tactile.simulation import run_trial
from drake_tactile.strategies import Models
from drake_tactile.systems.inertial_estimator import InertialParameterEstimator, InertialPrior, DEFAULT_THETA_STD
from drake_tactile.systems.kalman import KalmanMassEstimator, MassPrior
from drake_tactile.systems.sample_buffer import START_STEPS, SampleLayout, check_grid, make_sample_buffer
from drake_tactile.systems.tactile_mass import TactilePhysicsMassEstimator
from drake_tactile.inertial import sphere_pi, theta_from_pi
from drake_tactile.trajectories import joint_trajectory
from drake_tactile.trials import mass_schedule

DT = 1e-3


def _counter(builder, n):
    """A discrete counter (period DT): its output during step k (before the update at t_k)
    is k in every one of its n entries, offset by the entry's index times 1000."""
    counter = builder.AddSystem(LinearSystem(np.eye(n), np.ones((n, 1)), np.eye(n), np.zeros((n, 1)), DT))
    one = builder.AddSystem(ConstantVectorSource([1.0]))
    builder.Connect(one.get_output_port(), counter.get_input_port())
    return counter


def test_buffer_holds_the_last_n_samples_newest_first():
    N, layout = 4, SampleLayout((("a", 2), ("b", 1)), 4)
    builder = DiagramBuilder()
    counter = _counter(builder, 3)
    buffer = builder.AddSystem(make_sample_buffer(layout, DT))
    from pydrake.systems.primitives import Demultiplexer
    split = builder.AddSystem(Demultiplexer([2, 1]))
    builder.Connect(counter.get_output_port(), split.get_input_port())
    builder.Connect(split.get_output_port(0), buffer.GetInputPort("a"))
    builder.Connect(split.get_output_port(1), buffer.GetInputPort("b"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    counter_context = counter.GetMyMutableContextFromRoot(context)
    counter_context.SetDiscreteState(np.array([0.0, 1000.0, 2000.0]))
    sim.Initialize()
    for k in range(1, 12):
        # AdvanceTo(t) stops at t before its events (AdvanceTo(0) would run those at 0): the
        # update at t_k is the next thing to happen, the inputs show sample k
        sim.AdvanceTo(k * DT)
        parts = layout.unpack(buffer.GetOutputPort("samples").Eval(buffer.GetMyContextFromRoot(context)))
        # oldest first: samples k - N + 1 .. k; before t = 0 the register holds zeros
        expect = np.array([[j, 1000.0 + j, 2000.0 + j] if j >= 0 else [0.0, 0.0, 0.0]
                           for j in range(k - N + 1, k + 1)])
        assert np.array_equal(parts["a"], expect[:, :2]) and np.array_equal(parts["b"], expect[:, 2:])


def test_check_grid_rejects_periods_off_the_plant_grid():
    check_grid(10, DT, 5000)
    check_grid(1, DT, 5000)
    with pytest.raises(ValueError, match="off the plant's"):
        check_grid(25, DT, 5000)  # 25 * 0.001 * m != (25 m) * 0.001 for some m (by hand: m = 3)
    assert 3 * (25 * DT) != 75 * DT


def test_period_steps_is_checked():
    cfg = ExperimentConfig(task="ball")
    cfg.control.estimator_period_steps = 0
    with pytest.raises(ConfigError, match="estimator_period_steps"):
        check_config(cfg)
    with pytest.raises(ValueError, match="period_steps"):
        KalmanMassEstimator(3, period_steps=2)  # the g, h, variance inputs cannot be batched


class _ConstantModel:
    """y = g + m h + noise, g, h, Sigma constant: N updates have a closed form."""

    n_in, n_out = 2, 3

    def __init__(self):
        self.g, self.h, self.var = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -0.5]), np.array([1e-2, 2e-2, 4e-2])

    def components(self, x):
        return self.g, self.h, np.zeros(3), np.zeros(3)

    def variance_from_conf(self, c1, c2, m):
        return self.var


def _step_per_step(kalman, context, x, y, k):
    kalman.observation_port.FixValue(context, y)
    kalman.x_port.FixValue(context, x)
    context.SetTime(k * DT)
    update = kalman.EvalUniquePeriodicDiscreteUpdate(context)
    for i in range(update.num_groups()):
        context.SetDiscreteState(i, update.get_vector(i).value())


def _step_batched(est, context, samples_oldest_first, k):
    """One update of a batched estimator at t_k on samples k-N+1 .. k (rows, oldest first)."""
    est.samples_port.FixValue(context, np.asarray(samples_oldest_first)[::-1].ravel())
    context.SetTime(k * DT)
    update = est.AllocateDiscreteVariables()
    est.CalcForcedDiscreteVariableUpdate(context, update)
    for i in range(update.num_groups()):
        context.SetDiscreteState(i, update.get_vector(i).value())


def test_batched_kalman_equals_the_closed_form():
    # Omega = 0: N updates add N h' Sigma^-1 h of information, 1/Q_N = 1/Q_0 + sum_i h'S^-1 h,
    # m_N = Q_N (m_0 / Q_0 + sum_i h' S^-1 (y_i - g)).
    model, N = _ConstantModel(), 5
    rng = np.random.default_rng(3)
    ys = model.g + 0.02 * model.h + 0.1 * rng.normal(size=(N, 3))
    m0, Q0 = 0.01, 1e-2
    kalman = KalmanMassEstimator(3, m0=m0, Q0=Q0, Omega=0.0, observation_model=model, period_steps=N)
    context = kalman.CreateDefaultContext()
    # an update at step 2N after one at step N: it takes the N samples since
    context.SetDiscreteState(2, [float(N)])
    _step_batched(kalman, context, np.hstack([np.zeros((N, 2)), ys]), 2 * N)
    w = model.h / model.var
    info = 1 / Q0 + N * float(w @ model.h)
    m_expected = (m0 / Q0 + sum(float(w @ (y - model.g)) for y in ys)) / info
    assert math.isclose(kalman.mass_port.Eval(context)[0], m_expected, rel_tol=1e-12)
    assert math.isclose(kalman.mass_variance_port.Eval(context)[0], 1 / info, rel_tol=1e-12)


def _lwpr_model():
    def fit(offset, seed):
        rng = np.random.default_rng(seed)
        X = rng.uniform(-1.0, 1.0, size=(1500, 4))
        W = rng.normal(size=(4, 3))
        Y = np.sin(X @ W) + offset + 0.01 * rng.normal(size=(1500, 3))
        return LWPR(init_D=2.0, n_epochs=2, random_state=seed).fit(X, Y)

    return LinearInMassModel(fit(0.0, 1), fit(0.5, 2), 0.005, 0.03, noise_var=np.array([1e-4, 2e-4, 3e-4]))


@pytest.mark.parametrize("N", [2, 8])
def test_batched_lwpr_kalman_equals_n_sequential_updates_bit_for_bit(N):
    model = _lwpr_model()
    rng = np.random.default_rng(7)
    n = START_STEPS + 6 * N
    xs = rng.uniform(-1.0, 1.0, size=(n + 1, 4))
    xs[START_STEPS + N + 1] = 50.0  # one sample far outside the data (no RF: conf 1e20) inside a batch
    ys = np.array([model.predict(x, 0.02) for x in xs]) + 1e-2 * rng.normal(size=(n + 1, 3))
    per_step = KalmanMassEstimator(3, observation_model=model, m0=0.01, Q0=1e-2, Omega=1e-9, m_floor=0.0)
    batched = KalmanMassEstimator(3, observation_model=model, m0=0.01, Q0=1e-2, Omega=1e-9, m_floor=0.0,
                                  period_steps=N)
    assert batched._fused
    c1, c2 = per_step.CreateDefaultContext(), batched.CreateDefaultContext()
    updates = [k for k in range(1, n + 1) if k < batched._rate.start_steps or k % N == 0]
    for k in range(1, n + 1):
        _step_per_step(per_step, c1, xs[k], ys[k], k)
        if k in updates:
            # the buffer's N samples, oldest first (zeros before the trial's start)
            window = np.array([np.concatenate([xs[j], ys[j]]) if j >= 0 else np.zeros(7) for j in range(k - N + 1, k + 1)])
            _step_batched(batched, c2, window, k)
            for port in ("mass", "mass_variance"):
                assert per_step.GetOutputPort(port).Eval(c1)[0] == batched.GetOutputPort(port).Eval(c2)[0]
    assert batched._rate.start_steps == START_STEPS and len(updates) == START_STEPS - 1 + (n // N - (START_STEPS - 1) // N)


def test_a_window_falls_back_to_the_general_path_like_the_per_step_filter():
    # Sigma <= 0 (a negative noise floor) makes the compiled update stop at a sample; the
    # general path clips Sigma at var_floor and the window goes on, as the per-step filter does.
    model = _lwpr_model()
    model.noise_var = np.array([-1.0, 1e-4, 1e-4])
    N = 6
    rng = np.random.default_rng(11)
    n = START_STEPS + 4 * N
    xs = rng.uniform(-1.0, 1.0, size=(n + 1, 4))
    xs[START_STEPS + 2::7] = 50.0  # far from the data: conf 1e20, Sigma > 0 there, the compiled path
    ys = np.array([model.predict(x, 0.02) for x in xs]) + 1e-2 * rng.normal(size=(n + 1, 3))
    kw = dict(observation_model=model, m0=0.01, Q0=1e-2, Omega=1e-9, var_floor=1e-3)
    per_step, batched = KalmanMassEstimator(3, **kw), KalmanMassEstimator(3, period_steps=N, **kw)
    calls = {"n": 0}
    general = batched._general_update

    def counted(*args):
        calls["n"] += 1
        return general(*args)

    batched._general_update = counted
    c1, c2 = per_step.CreateDefaultContext(), batched.CreateDefaultContext()
    for k in range(1, n + 1):
        _step_per_step(per_step, c1, xs[k], ys[k], k)
        if k < batched._rate.start_steps or k % N == 0:
            window = np.array([np.concatenate([xs[j], ys[j]]) if j >= 0 else np.zeros(7) for j in range(k - N + 1, k + 1)])
            _step_batched(batched, c2, window, k)
            assert per_step.mass_port.Eval(c1)[0] == batched.mass_port.Eval(c2)[0]
    # both paths ran: the samples far from the data the compiled one, most others the general one
    far = sum(1 for k in range(1, n + 1) if xs[k][0] == 50.0)
    assert far > 0 and n // 2 < calls["n"] <= n - far


def test_a_non_finite_sample_in_a_window_raises_with_its_time():
    model = _lwpr_model()
    N = 4
    kalman = KalmanMassEstimator(3, observation_model=model, period_steps=N)
    context = kalman.CreateDefaultContext()
    k = 2 * START_STEPS
    context.SetDiscreteState(2, [float(k - N)])
    window = np.hstack([np.zeros((N, 4)), np.ones((N, 3))])
    window[2, 4] = np.nan  # the third of the four samples: step k - 1
    with pytest.raises(RuntimeError, match=rf"t={(k - 1) * DT}: non-finite observation"):
        _step_batched(kalman, context, window, k)


def _replay_rig(strategy, task, N, sensing="ideal", steps=240):
    """The rig of ``strategy`` at N, run ``steps`` steps with its samples logged, and the
    per-step filter replayed on those samples: (rig's logged estimate, replayed estimate)
    at the rig's update instants."""
    cfg = ExperimentConfig(task=task)
    cfg.sensing.model = sensing
    # No noise: a RandomSource draws its sample at t_k in an unrestricted update, before the
    # discrete updates that read it but after the loggers' publish at t_k, so a logged noisy
    # reading is the previous draw. Quantisation, filters and the torque bias stay.
    cfg.sensing.joint_noise_scale = cfg.sensing.tactile_noise_scale = 0.0
    cfg.control.model_based.force_model_std = 1e-3
    cfg.control.estimator_period_steps = N
    cfg = resolve(cfg)
    jt = joint_trajectory(cfg.task, cfg.test_trajectories[0], cfg.trajectory)
    masses = mass_schedule(cfg, jt.n_steps)
    obs = "arm.torque_measured" if strategy == "inertial" else "tactile.s"
    rig = build_rig(strategy, cfg, jt, Models(), log_ports=("arm.sample", obs))
    reset_rig(rig, cfg, masses[0], seed=0)
    run_trial(rig.simulator, rig.station, steps, lambda k, t: masses[k])
    est = rig.diagram.GetSubsystemByName("inertial_ekf" if strategy == "inertial" else "tactile_physics_kalman")
    assert est.period_steps == N
    logs = {name: logger.FindLog(rig.simulator.get_context()).data().T for name, logger in rig.loggers.items()}
    # The logger's publish at t_j sees the station's outputs between the updates at t_{j-1}
    # and t_j: row j is the sample the estimator's update at t_j reads.
    X, Y = logs["arm.sample"], logs[obs]
    # The buffer itself, now (t = steps dt, before that step's update): the last N logged rows.
    buffer = rig.diagram.GetSubsystemByName(f"{est.get_name()}_samples")
    parts = est.layout.unpack(buffer.GetOutputPort("samples").Eval(buffer.GetMyContextFromRoot(rig.simulator.get_context())))
    assert np.array_equal(parts["x"], X[steps - N + 1:steps + 1])
    assert np.array_equal(parts["tau" if strategy == "inertial" else "s"], Y[steps - N + 1:steps + 1])
    est = est._rate
    c, mb = cfg.control, cfg.control.model_based
    if strategy == "inertial":
        from drake_tactile.payload_regressor import PayloadRegressor
        s = rig.station.sensing
        tau_var = s.torque_noise_std**2 + s.torque_bias_std**2 + mb.tau_model_std**2
        ref = InertialParameterEstimator(PayloadRegressor(cfg.scene), time_step=DT, tau_var=tau_var,
                                         Omega=np.array([mb.omega_mass] + [mb.omega_shape] * 9),
                                         iterations=mb.iterations, outlier_nis=mb.outlier_nis,
                                         prefilter_hz=mb.prefilter_hz)
        context = ref.CreateDefaultContext()
        pi0 = sphere_pi(c.kalman.m0)
        ref.set_initial(context, InertialPrior(theta_from_pi(pi0), DEFAULT_THETA_STD**2, pi0))
        ports = (ref.x_port, ref.tau_port)
    else:
        ref = rig.diagram.GetSubsystemByName("tactile_physics_kalman")
        ref = TactilePhysicsMassEstimator(ref.physics, time_step=DT, m0=c.kalman.m0, Q0=c.kalman.Q0,
                                          Omega=c.kalman.Omega, prefilter_hz=mb.prefilter_hz)
        assert ref.physics.force_cov.min() >= 0 and mb.prefilter_hz > 0
        context = ref.CreateDefaultContext()
        ref.set_initial(context, MassPrior.of(c.kalman))
        ports = (ref.x_port, ref.s_port)
    replayed, logged = [], []
    m_log = logs["mass_estimate"][:, 0]
    for k in range(1, steps):
        ports[0].FixValue(context, X[k])
        ports[1].FixValue(context, Y[k])
        context.SetTime(k * DT)
        update = ref.EvalUniquePeriodicDiscreteUpdate(context)
        for i in range(update.num_groups()):
            context.SetDiscreteState(i, update.get_vector(i).value())
        if k < est.start_steps or k % N == 0:  # the rig's updates: one by one at the start, then every N
            replayed.append(ref.mass_port.Eval(context)[0])
            logged.append(m_log[k + 1])  # the estimate after the update at t_k, logged at t_{k+1}
        else:
            assert m_log[k + 1] == m_log[k]  # held between updates
    return np.array(logged), np.array(replayed)


@pytest.mark.parametrize("strategy,sensing", [("inertial", "realistic"), ("tactile_physics", "realistic")])
def test_rig_estimate_is_the_per_step_filter_on_the_buffered_samples(strategy, sensing):
    # The buffer inside the rig hands the batched update exactly the samples the station
    # produced (as logged), in order, on the plant's grid: the estimate at every update
    # instant is the per-step filter's on those samples, bit for bit.
    logged, replayed = _replay_rig(strategy, "ball", 8, sensing)
    # 10 Hz prefilter: a warm-up of ceil(3 / (2 pi 10 Hz 1 ms)) = 48 samples, then START_STEPS one by one
    first = 48 + START_STEPS - 1
    assert len(logged) == first + (239 // 8 - first // 8)
    assert np.array_equal(logged, replayed)
    assert np.ptp(logged) > 0  # the estimate moved (past the prefilter's warm-up)


def test_an_estimator_period_off_the_plant_grid_is_a_config_error():
    cfg = ExperimentConfig(task="ball")
    cfg.control.estimator_period_steps = 25
    with pytest.raises(ConfigError, match="control.estimator_period_steps: estimator_period_steps 25 puts"):
        resolve(cfg)
    cfg.control.estimator_period_steps = 20
    assert resolve(cfg).control.estimator_period_steps == 20


def test_the_loop_analysis_refuses_a_multi_rate_estimator():
    from drake_tactile.loop_gain import analyse_trial

    cfg = ExperimentConfig(task="ball")
    cfg.control.estimator_period_steps = 2
    cfg = resolve(cfg)
    with pytest.raises(ValueError, match="updates every N steps"):
        analyse_trial(cfg, Models(), "inertial", cfg.test_trajectories[0])
