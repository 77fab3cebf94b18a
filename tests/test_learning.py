"""learning.py: nMSE, per-input LWPR widths, and the on-disk model cache."""

import numpy as np
import pytest

from drake_tactile.config import LwprParams
from drake_tactile.learning import make_lwpr, nmse, train_map


def test_nmse_by_hand():
    y = np.array([[0.0, 1.0], [2.0, 1.0], [4.0, 4.0]])
    y_hat = y + np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    # column 0: mse 2/3, var 8/3 -> 0.25; column 1: mse 1/3, var 2 -> 1/6
    np.testing.assert_allclose(nmse(y, y_hat), [0.25, 1 / 6])


def test_per_input_widths_and_range_normalisation():
    X = np.column_stack([np.linspace(0, 2, 50)] * 14)
    Y = np.column_stack([np.linspace(-1, 3, 50)] * 3)
    m = make_lwpr(LwprParams(init_D=300.0, init_D_acc=30.0, init_D_sensor=5.0), X, Y)
    D = np.asarray(m.get_params()["init_D"])
    np.testing.assert_array_equal(D, [300.0] * 6 + [30.0] * 3 + [5.0] * 5)
    np.testing.assert_allclose(m.get_params()["norm_in"], 2.0)
    np.testing.assert_allclose(m.get_params()["norm_out"], 4.0)


def test_model_cache_round_trip_and_stale_file(tmp_path, capsys):
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(400, 2))
    Y = np.sin(2 * X[:, :1]) + X[:, 1:] ** 2
    params = LwprParams(init_D=20.0, n_epochs=2)
    first = train_map("toy", X, Y, params, "k1", model_dir=tmp_path, progress=False)
    again = train_map("toy", X, Y, params, "k1", model_dir=tmp_path, progress=False)
    assert not first.cached and again.cached
    np.testing.assert_array_equal(first.model.predict(X), again.model.predict(X))
    assert first.nmse_test == again.nmse_test and first.nmse_test[0] < 0.05
    # a cached file that cannot be loaded (e.g. an older format) is retrained, not fatal
    (path,) = tmp_path.glob("toy_k1*.npz")
    path.write_bytes(b"not an npz")
    redo = train_map("toy", X, Y, params, "k1", model_dir=tmp_path, progress=True)
    assert not redo.cached
    assert "retraining" in capsys.readouterr().err
    np.testing.assert_array_equal(redo.model.predict(X), first.model.predict(X))


def test_cached_model_reuses_its_recorded_held_out_nmse(tmp_path, monkeypatch):
    """A cached map's held-out nMSE comes from its record when the held-out data is the one
    it was recorded for (no prediction); other held-out data, or a record without it, is
    predicted once and then recorded."""
    import json

    from drake_tactile.learning import fit_map
    from drake_tactile.lwpr import LWPR

    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, size=(400, 2))
    Y = np.sin(2 * X[:, :1]) + X[:, 1:] ** 2
    params = LwprParams(init_D=20.0, n_epochs=2)
    first = train_map("toy", X, Y, params, "k2", model_dir=tmp_path, progress=False)
    by_hand = nmse(Y[1::2], first.model.predict(X[1::2]).reshape(-1, 1)).tolist()
    assert first.nmse_test == by_hand
    (meta_path,) = tmp_path.glob("toy_k2*.json")
    predict = LWPR.predict
    calls = []

    def counting(self, *a, **k):
        calls.append(1)
        return predict(self, *a, **k)

    monkeypatch.setattr(LWPR, "predict", counting)
    again = train_map("toy", X, Y, params, "k2", model_dir=tmp_path, progress=False)
    assert again.cached and again.nmse_test == by_hand and calls == []
    # different held-out samples under the same key: predicted (and that record kept)
    other = fit_map("toy", X[0::2], Y[0::2], X[1::2][:50], Y[1::2][:50], params, "k2", tmp_path, False)
    assert other.cached and len(calls) == 1
    assert other.nmse_test == nmse(Y[1::2][:50], first.model.predict(X[1::2][:50]).reshape(-1, 1)).tolist()
    # a record written before held-out results were kept: predicted once, then recorded
    meta = json.loads(meta_path.read_text())
    del meta["held_out"]
    meta_path.write_text(json.dumps(meta))
    calls.clear()
    assert train_map("toy", X, Y, params, "k2", model_dir=tmp_path, progress=False).nmse_test == by_hand
    assert train_map("toy", X, Y, params, "k2", model_dir=tmp_path, progress=False).nmse_test == by_hand
    assert len(calls) == 1


def _quick_config(init_D):
    from drake_tactile.config import ExperimentConfig
    from drake_tactile.resolve import resolve

    cfg = ExperimentConfig(task="ball", strategies=["dynamics", "direct"], test_steps=400)
    # the recordings of --quick (cli.QUICK), which the end-to-end ball run shares
    cfg.data.max_steps = 400
    cfg.learning.direct_masses = [0.005, 0.02, 0.04, 0.06]
    for params in (cfg.learning.torque, cfg.learning.sensor, cfg.learning.direct):
        params.n_epochs = 1
    cfg.learning.direct.init_D = init_D  # a key of its own: trained here, not found cached
    return resolve(cfg)


def _helper_that_fails(config, columns):
    raise RuntimeError("the helper broke")


@pytest.mark.parametrize("helper_fails", [False, True])
def test_direct_map_fitted_with_a_helper_is_the_single_process_fit(tmp_path, monkeypatch, capsys, helper_fails):
    # On a parallel pool prepare_models fits the direct map's outputs 0-1 on a pool worker and
    # output 2 here; a helper that fails leaves its outputs to this process. Either way the
    # map must be the file a single process fits.
    import drake_tactile.models as models_module
    from drake_tactile.dataset import load_dataset
    from drake_tactile.learning import direct_model_path, train_direct
    from drake_tactile.pool import Pool
    from drake_tactile.resolve import collection_configs

    cfg = _quick_config(41.5 if helper_fails else 41.25)
    base = load_dataset(cfg.task, cfg.learning.direct_masses, cfg.training_trajectories,
                        collection_configs(cfg), copies=cfg.learning.excited_copies("direct"), progress=False)
    path = direct_model_path(base, cfg.learning.direct)
    for p in (path, path.with_suffix(".json")):
        p.unlink(missing_ok=True)
    started = []
    real_start = models_module._start_direct_training

    def start(pool, config, columns):
        started.append(list(columns))
        if helper_fails:
            return pool.submit(_helper_that_fails, config, columns)
        return real_start(pool, config, columns)

    monkeypatch.setattr(models_module, "_start_direct_training", start)
    try:
        with Pool(2) as pool:
            models, _ = models_module.prepare_models(cfg, progress=False, pool=pool)
        assert started == [[0, 1]]
        # the helper's part was joined, or (it failed) its outputs were fitted here, said so
        said = "the training task failed (RuntimeError: the helper broke); fitting its outputs here"
        assert (said in capsys.readouterr().err) == helper_fails
        single = train_direct(base, cfg.learning.direct, model_dir=tmp_path, progress=False)
        assert path.read_bytes() == single.path.read_bytes()
        assert models.direct.to_bytes() == single.model.to_bytes()
        assert not list(path.parent.glob(path.name.replace(".lwpr.npz", ".part*")))
    finally:
        for p in (path, path.with_suffix(".json")):
            p.unlink(missing_ok=True)


def test_lwpr_params_are_lwpr_parameters():
    # Every LwprParams field reaches LWPR under its own name (make_lwpr passes them as
    # keywords), except the per-input widths it folds into init_D and the seed.
    import dataclasses

    from drake_tactile.lwpr import LWPR

    fields = {f.name for f in dataclasses.fields(LwprParams)}
    lwpr = set(LWPR().get_params())
    assert fields - {"init_D_acc", "init_D_sensor", "seed"} <= lwpr
    assert {"init_D_acc", "init_D_sensor", "seed"} & lwpr == set()
    X = np.random.default_rng(0).uniform(size=(50, 14))
    m = make_lwpr(LwprParams(init_D=7.0, init_D_acc=3.0, init_D_sensor=2.0, w_gen=0.3, seed=5), X, X[:, :3])
    assert m.w_gen == 0.3 and m.random_state == 5
    assert np.array_equal(m.init_D, [7.0] * 6 + [3.0] * 3 + [2.0] * 5)
