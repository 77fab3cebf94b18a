"""The data and model caches: damaged entries are reported once and recomputed; model keys
follow the data files' content."""

import hashlib
import json
import shutil

import numpy as np
import pytest

from drake_tactile import learning
from drake_tactile.config import DataConfig, LwprParams
from drake_tactile.data import CollectionConfigs, collect
from drake_tactile.datafile import InvalidDataFile, load_trial, npz_bytes, save_trial
from drake_tactile.dataset import load_dataset
from drake_tactile.learning import train_linear_in_mass, train_map
from drake_tactile.lwpr import LWPR

SHORT = CollectionConfigs(data=DataConfig(max_steps=300, workers=1))
MASSES = [0.005, 0.03]
PARAMS = LwprParams(init_D=50.0, n_epochs=1)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    cache = tmp_path_factory.mktemp("data")
    paths = collect("ball", MASSES, [1.0], SHORT, cache_dir=cache, progress=False)
    return cache, paths, {p.name: p.read_bytes() for p in paths}


@pytest.fixture
def cache(recorded, tmp_path):
    """A private copy of the recorded data: (dir, paths, original bytes by name)."""
    src, paths, original = recorded
    dst = tmp_path / "data"
    shutil.copytree(src, dst)
    return dst, [dst / p.name for p in paths], original


def _rewrite(path, **change):
    """Rewrites the npz with changed arrays, leaving its .json as it was."""
    with np.load(path) as z:
        a = {k: z[k] for k in z.files}
    for k, f in change.items():
        if f is None:
            del a[k]
        else:
            a[k] = f(a[k])
    with open(path, "wb") as fh:
        np.savez(fh, **a)


def _nan_rows(a):
    a = a.copy()
    a[10:20, 0] = np.nan
    return a


def _json_set(path, **kv):
    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    meta.update(kv)
    meta_path.write_text(json.dumps(meta))


def _nan_with_matching_digest(path):
    with np.load(path) as z:
        a = {k: z[k] for k in z.files}
    a["tau"] = _nan_rows(a["tau"])
    data = npz_bytes(a)
    path.write_bytes(data)
    _json_set(path, npz_sha256=hashlib.sha256(data).hexdigest())


DATA_CASES = {
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "unreadable npz (BadZipFile"),
    "empty": (lambda p: p.write_bytes(b""), "empty file"),
    "wrong shape": (lambda p: _rewrite(p, q=lambda q: q[:, :2]), "array 'q': shape (300, 2) (expected (300, 3)"),
    "short rows": (lambda p: _rewrite(p, s=lambda s: s[:-1]), "array 's': shape (299, 5) (expected (300, 5)"),
    "float32": (lambda p: _rewrite(p, v=lambda v: v.astype(np.float32)), "array 'v': dtype float32"),
    "dropped array": (lambda p: _rewrite(p, mass=None), "missing ['mass']"),
    "NaN torques": (lambda p: _rewrite(p, tau=_nan_rows), "array 'tau': non-finite value at sample 10"),
    "NaN torques, digest updated": (_nan_with_matching_digest, "array 'tau': non-finite value at sample 10"),
    "content changed": (lambda p: _rewrite(p, tau=lambda t: t * 1.01), "changed since it was written"),
    "metadata missing": (lambda p: p.with_suffix(".json").unlink(), "unreadable (FileNotFoundError"),
    "metadata garbage": (lambda p: p.with_suffix(".json").write_text("{"), "unreadable (JSONDecodeError"),
    "metadata without digest": (lambda p: _json_set(p, npz_sha256=None), "lacks the npz_sha256 record"),
    "sample count": (lambda p: _json_set(p, n_samples=301), "metadata says 301"),
}


@pytest.mark.parametrize("case", sorted(DATA_CASES))
def test_damaged_data_entry_is_reported_once_and_recorded_again(cache, case, capsys):
    data_dir, paths, original = cache
    damage, reason = DATA_CASES[case]
    bad = paths[1]
    damage(bad)
    with pytest.raises(InvalidDataFile) as info:
        load_trial(bad)
    assert str(bad) in str(info.value) or str(bad.with_suffix(".json")) in str(info.value)
    assert reason in str(info.value)
    capsys.readouterr()
    again = collect("ball", MASSES, [1.0], SHORT, cache_dir=data_dir, progress=False)
    err = capsys.readouterr().err.strip().splitlines()
    assert again == paths and len(err) == 1, err
    assert bad.stem in err[0] and reason in err[0] and "recording it again" in err[0]  # names the npz or its json
    # recorded again: the same physics gives the same arrays, hence the same bytes
    assert bad.read_bytes() == original[bad.name]
    load_trial(bad)
    collect("ball", MASSES, [1.0], SHORT, cache_dir=data_dir, progress=False)
    assert capsys.readouterr().err == ""  # reported once: the entry is good now
    assert not [p.name for p in data_dir.iterdir() if p.name.endswith(".tmp")]


def test_digest_is_the_content_hash(cache):
    _, paths, original = cache
    arrays, meta = load_trial(paths[0])
    assert meta["npz_sha256"] == hashlib.sha256(original[paths[0].name]).hexdigest()
    assert npz_bytes(arrays) == original[paths[0].name]  # deterministic bytes
    with np.load(paths[0]) as z:  # and still an ordinary npz
        np.testing.assert_array_equal(z["tau"], arrays["tau"])
    bad = dict(arrays, tau=_nan_rows(arrays["tau"]))
    with pytest.raises(InvalidDataFile, match="recorded data.*tau"):
        save_trial(paths[0].with_name("new.npz"), bad, {})
    assert not paths[0].with_name("new.npz").exists()


def _maps(dataset, model_dir):
    _, maps = train_linear_in_mass("torque", dataset, "tau", PARAMS, MASSES[0], MASSES[1], model_dir=model_dir,
                                   progress=False)
    return maps


def test_model_key_follows_data_content(cache, tmp_path, capsys):
    data_dir, paths, _ = cache
    models = tmp_path / "models"
    ds = load_dataset("ball", MASSES, [1.0], SHORT, cache_dir=data_dir, progress=False)
    assert ds.file_digests() == [hashlib.sha256(p.read_bytes()).hexdigest() for p in paths]
    first = _maps(ds, models)
    assert [m.cached for m in first] == [False, False]
    assert [m.cached for m in _maps(ds, models)] == [True, True]
    # a valid change of the heavy context's data (as a new recording would make): its map
    # is retrained, the other one is reused
    arrays, meta = load_trial(paths[1])
    save_trial(paths[1], dict(arrays, tau=arrays["tau"] * 1.01), meta)
    ds2 = load_dataset("ball", MASSES, [1.0], SHORT, cache_dir=data_dir, progress=False)
    assert ds2.file_digests()[0] == ds.file_digests()[0] and ds2.file_digests()[1] != ds.file_digests()[1]
    second = _maps(ds2, models)
    assert [m.cached for m in second] == [True, False]
    assert capsys.readouterr().err == ""  # a new key, not a damaged entry
    d = ds.context_digests(0)
    assert learning.model_key("torque", d, PARAMS) == learning.model_key("torque", list(d), PARAMS)
    assert learning.model_key("torque", d, PARAMS) != learning.model_key("sensor", d, PARAMS)


def test_model_key_has_a_version(monkeypatch):
    d = ["0" * 64]
    k = learning.model_key("torque", d, PARAMS)
    monkeypatch.setattr(learning, "MODEL_CACHE_VERSION", learning.MODEL_CACHE_VERSION + 1)
    assert learning.model_key("torque", d, PARAMS) != k
    with pytest.raises(ValueError, match="sha256"):
        learning.model_key("torque", ["file.npz"], PARAMS)


def test_nan_data_does_not_reuse_a_stale_model(cache, tmp_path, capsys):
    """NaN torques written into a cached data file: the entry is recorded again (the same
    bytes), so the model trained on the original data is the right one and is reused."""
    data_dir, paths, original = cache
    models = tmp_path / "models"
    first = _maps(load_dataset("ball", MASSES, [1.0], SHORT, cache_dir=data_dir, progress=False), models)
    _rewrite(paths[0], tau=_nan_rows)
    capsys.readouterr()
    ds = load_dataset("ball", MASSES, [1.0], SHORT, cache_dir=data_dir, progress=False)
    assert "non-finite" in capsys.readouterr().err
    assert np.isfinite(ds.contexts[0]["tau"]).all() and paths[0].read_bytes() == original[paths[0].name]
    again = _maps(ds, models)
    assert [m.cached for m in again] == [True, True] and again[0].nmse_test == first[0].nmse_test


# ----------------------------------------------------------------------------- models
@pytest.fixture
def toy():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(400, 2))
    Y = np.c_[np.sin(2 * X[:, 0]), X[:, 1] ** 2]
    return X, Y


def _resave(path, **change):
    with np.load(path) as z:
        a = {k: z[k] for k in z.files}
    for k, f in change.items():
        a[k] = f(a[k])
    with open(path, "wb") as fh:
        np.savez(fh, **a)


def _meta(path):
    return path.with_suffix(".json")


def _other_shape_consistent(path):
    other = LWPR(init_D=20.0).fit(np.random.default_rng(1).uniform(size=(50, 3)), np.zeros((50, 2)))
    data = other.to_bytes()
    path.write_bytes(data)
    meta = json.loads(_meta(path).read_text())
    _meta(path).write_text(json.dumps(dict(meta, sha256=hashlib.sha256(data).hexdigest())))


def _inflated_nrf_consistent(path):
    _resave(path, nrf=lambda n: n * 1000)
    meta = json.loads(_meta(path).read_text())
    _meta(path).write_text(json.dumps(dict(meta, sha256=hashlib.sha256(path.read_bytes()).hexdigest())))


MODEL_CASES = {  # damage, the reason printed, the file it names (the model's or its metadata's)
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "content sha256", "npz"),
    "empty": (lambda p: p.write_bytes(b""), "content sha256", "npz"),
    "norm_out x 1e6": (lambda p: _resave(p, norm_out=lambda n: n * 1e6), "content sha256", "npz"),
    "inflated nrf": (lambda p: _resave(p, nrf=lambda n: n * 1000), "content sha256", "npz"),
    "metadata garbage": (lambda p: _meta(p).write_text("[1"), "unreadable", "json"),
    "metadata empty": (lambda p: _meta(p).write_text(""), "unreadable (JSONDecodeError", "json"),
    "metadata missing": (lambda p: _meta(p).unlink(), "unreadable (FileNotFoundError", "json"),
    "model file missing": (lambda p: p.unlink(), "unreadable (FileNotFoundError", "npz"),
    "metadata without digest": (lambda p: _meta(p).write_text(json.dumps({"train_seconds": 1.0})), "lacks", "json"),
    "other model, digest matches": (_other_shape_consistent, "model maps 3 -> 2, the map needs 2 -> 2", "npz"),
    "inflated nrf, digest matches": (_inflated_nrf_consistent, "invalid LWPR model file: field 'nrf'", "npz"),
}


@pytest.mark.parametrize("case", sorted(MODEL_CASES))
def test_damaged_model_is_reported_once_and_retrained(tmp_path, toy, case, capsys):
    X, Y = toy
    first = train_map("toy", X, Y, PARAMS, "k1", model_dir=tmp_path, progress=False)
    (path,) = tmp_path.glob("toy_k1*.npz")
    good = path.read_bytes()
    damage, reason, named = MODEL_CASES[case]
    damage(path)
    capsys.readouterr()
    redo = train_map("toy", X, Y, PARAMS, "k1", model_dir=tmp_path, progress=False)
    err = capsys.readouterr().err.strip().splitlines()
    faulty = path if named == "npz" else _meta(path)
    assert not redo.cached and len(err) == 1 and reason in err[0] and "retraining" in err[0]
    assert f"{faulty}:" in err[0]  # the message names the damaged file, not its sibling
    np.testing.assert_array_equal(redo.model.predict(X), first.model.predict(X))
    assert LWPR.from_bytes(path.read_bytes()).predict(X).tolist() == LWPR.from_bytes(good).predict(X).tolist()
    again = train_map("toy", X, Y, PARAMS, "k1", model_dir=tmp_path, progress=False)
    assert again.cached and capsys.readouterr().err == ""
    # nothing left behind but the entry and its lock (drake_tactile.cache.entry_lock)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.with_suffix(".json").name, path.name,
                                                          path.name + ".lock"]


def test_concurrent_makers_make_an_entry_once(tmp_path):
    # Two makers of one entry (two runs or test workers sharing a cache): the second waits
    # on the entry's lock while the first makes it, then reads what the first wrote.
    import threading
    import time

    from drake_tactile.cache import Entry, load_or_make

    entry, made, results = Entry(tmp_path / "thing.bin"), [], []

    def make():
        made.append(threading.current_thread().name)
        time.sleep(0.5)
        return b"made", b"made", {}

    def worker():
        results.append(load_or_make(entry, lambda data, meta: data, make, label="thing", log=lambda m: None))

    threads = [threading.Thread(target=worker, name=f"maker{i}") for i in range(2)]
    threads[0].start()
    time.sleep(0.1)
    threads[1].start()
    for t in threads:
        t.join(10)
    assert made == ["maker0"]
    assert sorted(cached for _, _, cached in results) == [False, True]
    assert all(obj == b"made" for obj, _, _ in results)
