"""LWPR.load against damaged files: targeted cases and a seeded fuzzer.

The fuzzer saves small trained models, then applies random mutations to their arrays
(drop, add, truncate, grow, transpose, reshape, retype, NaN/inf, scale, inflate counts,
replace by noise, swap) and to the file bytes (truncate, flip). Each mutated file must
either be rejected by ``LWPR.load`` with ``ValueError`` or load into a model whose
predictions (``predict``, ``predict_one``, ``predict_J``) are finite and which can go on
training. It runs in a subprocess, so a crash of the interpreter (the numba kernels do
not check bounds) fails the test instead of killing the suite:

    python tests/test_lwpr_load.py --n 500 --seed 0     # last line: JSON summary
"""
import io
import json
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from drake_tactile.lwpr import LWPR  # noqa: E402
from drake_tactile.lwpr import _layout as K  # noqa: E402


# ----------------------------------------------------------------------------- models
def _data(n, n_in, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, n_in))
    y = np.exp(-10 * X[:, 0] ** 2) + 0.5 * X[:, 1] + 0.1 * rng.standard_normal(n)
    return X, y


def trained_models():
    """(name, model, probe X): a diagonal 4-input model with one output trained on 1-D y
    (projection store smaller than N), and a full-metric 3-input 2-output model (meta)."""
    X, y = _data(1500, 4, 0)
    diag = LWPR(init_D=20.0, random_state=0).fit(X, y)
    X3, y3 = _data(1200, 3, 1)
    full = LWPR(init_D=[[20.0, 2.0, 0.0], [2.0, 15.0, 0.0], [0.0, 0.0, 10.0]], diag_only=False,
                meta=True, norm_out=[2.0, 0.5]).partial_fit(X3, np.c_[y3, -y3])
    return [("diag", diag, _data(64, 4, 7)[0]), ("full", full, _data(64, 3, 8)[0])]


def arrays_of(model):
    with np.load(io.BytesIO(model.to_bytes()), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def npz_bytes(arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


# ----------------------------------------------------------------------------- mutations
FLOAT_FIELDS = ("V", "PR", "A", "Q", "G", "S", "norm_in", "norm_out", "mean_x", "var_x")
INT_FIELDS = ("I", "nrf", "meta")


def _mutate_arrays(a, rng):
    """One random mutation of the dict ``a`` (in place); returns its description."""
    keys = sorted(a)
    k = keys[rng.integers(len(keys))]
    x = a[k]
    kind = rng.integers(17)
    if kind == 0:
        del a[k]
        return f"drop {k}"
    if kind == 1:
        a["extra"] = np.zeros(3)
        return "add member"
    if kind == 2 and x.ndim:
        ax = rng.integers(x.ndim)
        n = int(rng.integers(0, max(1, x.shape[ax])))
        a[k] = np.take(x, np.arange(n), axis=ax)
        return f"truncate {k} axis {ax} to {n}"
    if kind == 3 and x.ndim:
        ax = rng.integers(x.ndim)
        extra = int(rng.integers(1, 4))
        pad = [(0, 0)] * x.ndim
        pad[ax] = (0, extra)
        a[k] = np.pad(x, pad, mode="edge" if x.shape[ax] and rng.random() < 0.5 else "constant")
        return f"grow {k} axis {ax} by {extra}"
    if kind == 4 and x.ndim >= 2:
        perm = rng.permutation(x.ndim)
        a[k] = np.ascontiguousarray(np.transpose(x, perm))
        return f"transpose {k} {perm.tolist()}"
    if kind == 5 and x.ndim >= 2:
        a[k] = x.reshape(-1)
        return f"flatten {k}"
    if kind == 6:
        dt = [np.float32, np.int32, np.int64, np.float64, np.bool_, np.complex128, ">f8", ">i8"][rng.integers(8)]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # complex -> real of an earlier retype
                a[k] = x.astype(dt)
        except (TypeError, ValueError):
            a[k] = np.zeros(x.shape, dtype=dt)
        return f"retype {k} {np.dtype(dt).str}"
    if kind == 7 and k in FLOAT_FIELDS and x.size:
        y = x.copy()
        y.flat[rng.integers(x.size)] = [np.nan, np.inf, -np.inf][rng.integers(3)]
        a[k] = y
        return f"non-finite in {k}"
    if kind == 8 and k in FLOAT_FIELDS:
        f = [1e6, -1.0, 0.0, 1e-6, 1e300][rng.integers(5)]
        a[k] = x * f
        return f"scale {k} by {f}"
    if kind == 9:
        nrf = a.get("nrf")
        if nrf is not None and nrf.dtype.kind == "i" and nrf.size:
            y = nrf.copy()
            i = rng.integers(y.size)
            y[i] = [y[i] * 1000, y[i] + 1, -1, 0, 2**40][rng.integers(5)]
            a["nrf"] = y
            return f"nrf -> {y.tolist()}"
        return "nrf absent"
    if kind == 10:
        I = a.get("I")
        if I is not None and I.dtype.kind == "i" and I.ndim == 3 and I.size:
            y = I.copy()
            m, j = rng.integers(y.shape[0]), rng.integers(y.shape[1])
            f = rng.integers(y.shape[2])
            y[m, j, f] = int(rng.integers(-5, 60))
            a["I"] = y
            return f"I[{m},{j},{f}] -> {y[m, j, f]}"
        return "I absent"
    if kind == 11 and k in ("meta",) and x.size:
        y = x.copy()
        y[rng.integers(y.size)] = int(rng.integers(-3, 4))
        a[k] = y
        return f"meta -> {y.tolist()}"
    if kind == 12 and k in FLOAT_FIELDS and x.size:
        a[k] = rng.standard_normal(x.shape) * np.abs(x).max()
        return f"noise {k}"
    if kind == 13:
        same = [j for j in keys if j != k and a[j].shape == x.shape and a[j].dtype == x.dtype]
        if same:
            j = same[rng.integers(len(same))]
            a[k], a[j] = a[j], a[k]
            return f"swap {k} {j}"
        return "no swap partner"
    if kind == 14:
        p = str(a["params"]) if "params" in a else "{}"
        choice = rng.integers(6)
        if choice == 0:
            a["params"] = np.array(p[: len(p) // 2])
        elif choice == 1:
            a["params"] = np.array("[1, 2]")
        else:
            try:
                d = json.loads(p)
            except ValueError:
                d = None
            if not isinstance(d, dict):
                return "params already damaged"
            d.update([("bogus", 1), ("kernel", "triangle"), ("cutoff", -1.0), ("init_D", "wide")][choice - 2:choice - 1])
            a["params"] = np.array(json.dumps(d))
        return f"params variant {choice}"
    if kind == 15:
        a["format"] = [np.array("drake_tactile.lwpr/0"), np.array(b"drake_tactile.lwpr/1"), np.zeros(1)][rng.integers(3)]
        return "format"
    if kind == 16 and k in ("A", "V", "G") and x.size:
        y = x.copy()
        y.flat[rng.integers(x.size)] *= -3.0
        a[k] = y
        return f"negate one entry of {k}"
    return "no-op"


def mutated_file(arrays, rng):
    """(description, bytes) of one random mutation of a model's arrays or file bytes."""
    r = rng.random()
    if r < 0.12:
        data = npz_bytes(arrays)
        if rng.random() < 0.5:
            n = int(rng.integers(0, len(data)))
            return f"bytes truncated to {n}", data[:n]
        b = bytearray(data)
        for _ in range(int(rng.integers(1, 8))):
            b[rng.integers(len(b))] ^= 1 << int(rng.integers(8))
        return "bytes flipped", bytes(b)
    a = dict(arrays)
    steps = []
    for _ in range(1 + int(rng.random() < 0.3)):
        for _ in range(20):  # draw until a mutation applies to the chosen member
            desc = _mutate_arrays(a, rng)
            if desc not in ("no-op", "no swap partner", "nrf absent", "I absent", "params already damaged"):
                break
        steps.append(desc)
    return "; ".join(steps), npz_bytes(a)


def check_loaded(model, X):
    """Finite predictions (all three paths) and a few training steps without a crash."""
    y, c = model.predict(X, return_conf=True)
    y1, c1 = model.predict_one(X[0])
    _, J = model.predict_J(X[:4])
    for name, v in (("predict", y), ("conf", c), ("predict_one", y1), ("predict_one conf", c1), ("J", J)):
        if not np.isfinite(v).all():
            raise AssertionError(f"non-finite {name}")
    Y = np.zeros((8, model.n_outputs_))
    if model._y1d:
        Y = Y[:, 0]
    try:
        model.partial_fit(X[:8], Y)
    except (ValueError, ZeroDivisionError):
        pass  # e.g. diag_only changed in params; a clear Python exception, not a crash


def fuzz(n, seed):
    """Runs n mutations per model; returns counts {rejected, accepted} and the first
    message of each rejected field, for the summary."""
    rng = np.random.default_rng(seed)
    stats = {"rejected": 0, "accepted": 0, "mutations": n}
    fields = {}
    for name, model, X in trained_models():
        base = arrays_of(model)
        for i in range(n):
            desc, data = mutated_file(base, rng)
            try:
                m = LWPR.from_bytes(data, source=f"{name}#{i}")
            except ValueError as err:
                stats["rejected"] += 1
                msg = str(err)
                if not msg.startswith(f"{name}#{i}: "):
                    raise AssertionError(f"{desc}: message does not name the file: {msg}")
                field = msg.split("field ")[1].split(":")[0].strip("'") if "field " in msg else "<file>"
                fields[field] = fields.get(field, 0) + 1
                continue
            except Exception as err:  # noqa: BLE001 - anything else is a failure
                raise AssertionError(f"{name}#{i} ({desc}): {type(err).__name__}: {err}") from err
            try:
                check_loaded(m, X)
            except Exception as err:  # noqa: BLE001
                raise AssertionError(f"{name}#{i} ({desc}) loaded but: {type(err).__name__}: {err}") from err
            stats["accepted"] += 1
    stats["rejected_by_field"] = dict(sorted(fields.items()))
    return stats


# ----------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def models():
    return trained_models()


def _save(tmp_path, arrays, name="m.npz"):
    p = tmp_path / name
    p.write_bytes(npz_bytes(arrays))
    return p


def _load_error(tmp_path, arrays):
    p = _save(tmp_path, arrays)
    with pytest.raises(ValueError) as info:
        LWPR.load(p)
    assert str(p) in str(info.value)
    return str(info.value)


def test_fuzzer_in_subprocess():
    """300 mutations per model in a fresh interpreter: exit code 0 (no crash, no
    unexpected exception) and both outcomes occur."""
    proc = subprocess.run([sys.executable, __file__, "--n", "300", "--seed", "1"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    stats = json.loads(proc.stdout.strip().splitlines()[-1])
    assert stats["rejected"] + stats["accepted"] == 600
    assert stats["rejected"] > 300 and stats["accepted"] > 10
    for field in ("nrf", "norm_in", "norm_out", "I", "V", "A", "params", "<file>"):
        assert stats["rejected_by_field"].get(field, 0) > 0, stats


def test_round_trip_is_bit_exact(tmp_path, models):
    for _, m, X in models:
        p = tmp_path / "m.npz"
        m.save(p)
        m2 = LWPR.load(p)
        a, b = m.predict(X, return_conf=True), m2.predict(X, return_conf=True)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        assert not list(tmp_path.glob(".*.tmp"))  # save leaves no temporary file


def test_inflated_nrf(tmp_path, models):
    a = arrays_of(models[0][1])
    a["nrf"] = a["nrf"] * 1000
    msg = _load_error(tmp_path, a)
    assert "'nrf'" in msg and f"0..{a['V'].shape[1]}" in msg


def test_short_norm_in_and_bad_norms(tmp_path, models):
    a = arrays_of(models[0][1])
    short = dict(a, norm_in=a["norm_in"][:-1])
    assert "'norm_in'" in _load_error(tmp_path, short) and "shape (3,) (expected (4,))" in _load_error(tmp_path, short)
    for bad in (0.0, -1.0, np.nan):
        msg = _load_error(tmp_path, dict(a, norm_out=a["norm_out"] * 0 + bad))
        assert "'norm_out'" in msg


def test_scaled_norm_out_is_a_valid_file(tmp_path, models):
    """A positive rescaling of norm_out keeps every invariant: it loads, and (predictions
    being linear in norm_out) predicts 1e6 x the original. Only a content digest kept
    outside the file (learning.py's model cache) can tell it from the trained model."""
    _, m, X = models[1]
    a = arrays_of(m)
    p = _save(tmp_path, dict(a, norm_out=a["norm_out"] * 1e6))
    m2 = LWPR.load(p)
    np.testing.assert_allclose(m2.predict(X), m.predict(X) * 1e6, rtol=1e-12)


def test_damaged_bytes_and_members(tmp_path, models):
    _, m, _ = models[0]
    data = m.to_bytes()
    p = tmp_path / "t.npz"
    for cut in (0, 10, len(data) // 2, len(data) - 1):
        p.write_bytes(data[:cut])
        with pytest.raises(ValueError, match="t.npz"):
            LWPR.load(p)
    a = arrays_of(m)
    assert "'PR': missing" in _load_error(tmp_path, {k: v for k, v in a.items() if k != "PR"})
    assert "unexpected member" in _load_error(tmp_path, dict(a, x=np.zeros(2)))
    assert "dtype <f4" in _load_error(tmp_path, dict(a, A=a["A"].astype(np.float32)))
    assert "'A'" in _load_error(tmp_path, dict(a, A=np.ascontiguousarray(a["A"].transpose(0, 1, 3, 2))))
    bad = a["V"].copy()
    bad[0, 0, K.MEANX, 1] = np.nan
    assert "'V': non-finite value nan at index (0, 0, 4, 1)" in _load_error(tmp_path, dict(a, V=bad))
    with pytest.raises(FileNotFoundError):
        LWPR.load(tmp_path / "absent.npz")
    np.save(tmp_path / "single.npy", np.zeros(3))
    with pytest.raises(ValueError, match="single ndarray"):
        LWPR.load(tmp_path / "single.npy")


def test_receptive_field_invariants(tmp_path, models):
    a = arrays_of(models[0][1])
    I = a["I"].copy()
    I[0, 0, K.NREG] = 40  # more projections than inputs: reads past Q, PR
    assert "'I'" in _load_error(tmp_path, dict(a, I=I))
    I = a["I"].copy()
    I[0, 0, K.NREG] = 0  # the kernels read projection nReg - 1
    assert "'I'" in _load_error(tmp_path, dict(a, I=I))
    A = a["A"].copy()
    A[0, K.ADD, 2, 0] = -A[0, K.ADD, 2, 0]
    assert "diagonal of D" in _load_error(tmp_path, dict(a, A=A))
    V = a["V"].copy()
    V[0, 1, K.MD, 0] *= 2.0  # D is then not the square of its factor
    assert "square of the diagonal M" in _load_error(tmp_path, dict(a, V=V))
    f = arrays_of(models[1][1])
    G = f["G"].copy()
    G[0, 0, K.GD, 0, 1] += 1.0
    assert "'G'" in _load_error(tmp_path, dict(f, G=G))
    meta = a["meta"].copy()
    meta[2] = 0  # claims a full metric while G holds none
    assert "'G'" in _load_error(tmp_path, dict(a, meta=meta))


def test_bad_params(tmp_path, models):
    a = arrays_of(models[0][1])
    p = json.loads(str(a["params"]))
    assert "unknown parameters ['colour']" in _load_error(tmp_path, dict(a, params=np.array(json.dumps(dict(p, colour=1)))))
    assert "kernel" in _load_error(tmp_path, dict(a, params=np.array(json.dumps(dict(p, kernel="box")))))
    assert "invalid JSON" in _load_error(tmp_path, dict(a, params=np.array("{")))


def test_predict_one_rejects_non_finite(models):
    _, m, X = models[1]
    y, c = m.predict_one(X[0])
    np.testing.assert_array_equal(y, m.predict(X[:1])[0])
    for bad in (np.nan, np.inf, -np.inf):
        x = X[0].copy()
        x[1] = bad
        with pytest.raises(ValueError, match="NaN or infinity"):
            m.predict_one(x)
        with pytest.raises(ValueError, match="NaN|infinity"):
            m.predict(x)


def test_zip_member_damaged(tmp_path, models):
    """A member whose bytes are damaged inside an intact zip directory (CRC mismatch)."""
    data = bytearray(models[0][1].to_bytes())
    with zipfile.ZipFile(io.BytesIO(bytes(data))) as zf:
        info = zf.getinfo("V.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 200
    data[start] ^= 0xFF
    p = tmp_path / "crc.npz"
    p.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="crc.npz.*'V'"):
        LWPR.load(p)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="LWPR.load fuzzer")
    ap.add_argument("--n", type=int, default=300, help="mutations per model")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(json.dumps(fuzz(args.n, args.seed)))
