"""The LWPR model file (``LWPR.save``): its arrays and the checks ``LWPR.load`` applies.

A model file is an uncompressed .npz (no pickle) with exactly these members (M outputs,
N inputs, K stored RF slots per output, Rcap projection slots, ``diag`` = ``meta[2]``):

=========  =======  =====================  ============================================
name       dtype    shape                  values
=========  =======  =====================  ============================================
format     str      ()                     ``drake_tactile.lwpr/1``
params     str      ()                     JSON object of constructor parameters
V          float64  (M, K, NV, N)          finite; alpha (ALD) >= 0, var_x >= 0
PR         float64  (M, K, Rcap, NPR)      finite; ranges of the RFs in use below
A          float64  (M, NA, N, K)          finite; diagonal of D (ADD) >= 0
Q          float64  (M, K, Rcap, NQ, N)    finite
G          float64  (M, K, NG, n, n)       finite; n = 0 if diag else N
S          float64  (M, K, NS)             finite; sum_e2 >= 0, SSp >= 0
I          int64    (M, K, NI)             nReg, trustworthy (0/1)
nrf        int64    (M,)                   0 <= nrf[m] <= K
norm_in    float64  (N,)                   finite, > 0
norm_out   float64  (M,)                   finite, > 0
mean_x     float64  (N,)                   finite
var_x      float64  (N,)                   finite, >= 0
meta       int64    (3,)                   n_data >= 0, y1d in {0, 1}, diag in {0, 1}
=========  =======  =====================  ============================================

Every float is finite and at most MAX_ABS = 1e100 in magnitude; M, K, N >= 1,
min(N, 3) <= Rcap <= N, and M = 1 if y1d. For the RFs in use (k < nrf[m]): min(2, N) <=
nReg <= N, nReg <= Rcap, and nReg < Rcap unless nReg = N (training writes projection
nReg when it adds one); for each projection j < nReg: SSs2 >= 0, sum_w > 0, n_data >= 0,
lambda >= 0, sum_e_cv2 >= 0. The distance metric must be the one its factor implies:
diagonal, ADD = MD^2; full, D = M^T M for the upper-triangular M (G[GM]) and ADD =
diag(D) (relative tolerance 1e-8, the rounding of the initial Cholesky factor).
The shapes and counts keep the numba kernels (which do not check bounds) within their
arrays; the ranges are the ones the update equations maintain.

What the checks cannot see: a file whose values are all in range but differ from the
trained ones (e.g. ``norm_out`` multiplied by a positive constant, or another model's
state of the same shapes) is a valid model; a cache must tie a file to its content
(a digest recorded at save time) to detect that. Nor do in-range values bound every
prediction: the checks keep the kernels within their arrays and the state finite, and
prediction then evaluates finite arithmetic, which can still overflow for extreme
(in-range) values or inputs.
"""
import json
import zipfile
import zlib

import numpy as np

from . import _layout as K

FORMAT = "drake_tactile.lwpr/1"

FIELDS = ("format", "params", "V", "PR", "A", "Q", "G", "S", "I", "nrf", "norm_in",
          "norm_out", "mean_x", "var_x", "meta")
"""The members of a model file, in the order they are checked."""

READ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, KeyError,
                OSError, zlib.error, MemoryError, NotImplementedError, RuntimeError)
_REL_TOL = 1e-8
MAX_ABS = 1e100
"""Bound on every stored float: no trained quantity comes near it (inputs and outputs are
normalised, the sums decay with the forgetting factor), and it rejects a scaled or
overwritten array whose products in the kernels would overflow to inf."""


def _fail(src, field, why):
    raise ValueError(f"{src}: invalid LWPR model file: field {field!r}: {why}")


def _read(z, src, field):
    try:
        return z[field]
    except READ_ERRORS as err:
        _fail(src, field, f"unreadable ({type(err).__name__}: {err})")


def _check_array(src, field, a, dtype, shape):
    if not isinstance(a, np.ndarray):
        _fail(src, field, f"not an array ({type(a).__name__})")
    if a.dtype != np.dtype(dtype):
        _fail(src, field, f"dtype {a.dtype.str} (expected {np.dtype(dtype).str})")
    if a.shape != tuple(shape):
        _fail(src, field, f"shape {a.shape} (expected {tuple(shape)})")


def _check_finite(src, field, a):
    if a.size and not (np.abs(a) <= MAX_ABS).all():
        bad = tuple(int(i) for i in np.argwhere(~(np.abs(a) <= MAX_ABS))[0])
        v = a[bad]
        what = "non-finite value" if not np.isfinite(v) else f"magnitude above {MAX_ABS:g}:"
        _fail(src, field, f"{what} {v} at index {bad}")


def _check_min(src, field, values, lo, strict=False, what=None):
    """values (already restricted to the slots in use) >= lo (> lo if strict)."""
    if values.size == 0:
        return
    bad = values <= lo if strict else values < lo
    if bad.any():
        v = values[bad].min()
        op = ">" if strict else ">="
        _fail(src, field, f"{what or 'value'} {v!r} violates {op} {lo}")


def _close(a, b, scale):
    return np.abs(a - b) <= _REL_TOL * scale + 1e-300


def read_state(z, src):
    """Validated state of an open model file ``z`` (an ``NpzFile``): a dict of the arrays
    (C-contiguous copies), plus ``params`` (dict), ``n_data``, ``y1d``, ``diag``, ``N``,
    ``M``. Raises ``ValueError`` naming ``src`` and the first invalid field."""
    files = set(z.files)
    missing = [f for f in FIELDS if f not in files]
    if missing:
        _fail(src, missing[0], "missing" + (f" (also missing: {missing[1:]})" if missing[1:] else ""))
    extra = sorted(files - set(FIELDS))
    if extra:
        _fail(src, extra[0], f"unexpected member (the format has exactly {list(FIELDS)})")

    fmt = _read(z, src, "format")
    if fmt.dtype.kind != "U" or fmt.shape != () or str(fmt) != FORMAT:
        _fail(src, "format", f"not an LWPR model file of format {FORMAT} (got {fmt!r:.80})")
    praw = _read(z, src, "params")
    if praw.dtype.kind != "U" or praw.shape != ():
        _fail(src, "params", f"must be a JSON string, got dtype {praw.dtype.str} shape {praw.shape}")
    try:
        params = json.loads(str(praw))
    except ValueError as err:
        _fail(src, "params", f"invalid JSON ({err})")
    if not isinstance(params, dict):
        _fail(src, "params", f"must be a JSON object, got {type(params).__name__}")

    meta = _read(z, src, "meta")
    _check_array(src, "meta", meta, np.int64, (3,))
    n_data, y1d, diag = (int(v) for v in meta)
    if n_data < 0:
        _fail(src, "meta", f"n_data {n_data} < 0")
    if y1d not in (0, 1) or diag not in (0, 1):
        _fail(src, "meta", f"y1d and diag flags must be 0 or 1, got {y1d}, {diag}")

    V = _read(z, src, "V")
    if not isinstance(V, np.ndarray) or V.ndim != 4 or V.shape[2] != K.NV:
        _fail(src, "V", f"shape {getattr(V, 'shape', None)} (expected (M, K, {K.NV}, N))")
    M, Kc, _, N = V.shape
    if M < 1 or Kc < 1 or N < 1:
        _fail(src, "V", f"shape {V.shape}: outputs, RF slots and inputs must be >= 1")
    if y1d and M != 1:
        _fail(src, "meta", f"y1d set but the model has {M} outputs")
    _check_array(src, "V", V, np.float64, V.shape)
    PR = _read(z, src, "PR")
    if not isinstance(PR, np.ndarray) or PR.ndim != 4:
        _fail(src, "PR", f"shape {getattr(PR, 'shape', None)} (expected (M, K, Rcap, {K.NPR}))")
    rcap = PR.shape[2]
    if not min(N, 3) <= rcap <= N:
        _fail(src, "PR", f"{rcap} projection slots (expected {min(N, 3)}..{N} for {N} inputs)")
    n = 0 if diag else N
    shapes = {
        "PR": (np.float64, (M, Kc, rcap, K.NPR)),
        "A": (np.float64, (M, K.NA, N, Kc)),
        "Q": (np.float64, (M, Kc, rcap, K.NQ, N)),
        "G": (np.float64, (M, Kc, K.NG, n, n)),
        "S": (np.float64, (M, Kc, K.NS)),
        "I": (np.int64, (M, Kc, K.NI)),
        "nrf": (np.int64, (M,)),
        "norm_in": (np.float64, (N,)),
        "norm_out": (np.float64, (M,)),
        "mean_x": (np.float64, (N,)),
        "var_x": (np.float64, (N,)),
    }
    st = {"V": V, "PR": PR}
    for field, (dtype, shape) in shapes.items():
        a = PR if field == "PR" else _read(z, src, field)
        _check_array(src, field, a, dtype, shape)
        st[field] = a
    for field in ("V", "PR", "A", "Q", "G", "S", "norm_in", "norm_out", "mean_x", "var_x"):
        _check_finite(src, field, st[field])

    nrf = st["nrf"]
    if (nrf < 0).any() or (nrf > Kc).any():
        _fail(src, "nrf", f"RF counts {nrf.tolist()} outside 0..{Kc} (the stored RF slots)")
    _check_min(src, "norm_in", st["norm_in"], 0.0, strict=True)
    _check_min(src, "norm_out", st["norm_out"], 0.0, strict=True)
    _check_min(src, "var_x", st["var_x"], 0.0)

    used = np.arange(Kc)[None, :] < nrf[:, None]  # (M, K): RF slots in use
    I = st["I"][used]  # (n_used, NI)
    nreg = I[:, K.NREG]
    if nreg.size:
        lo = min(2, N)
        if (nreg < lo).any() or (nreg > N).any():
            _fail(src, "I", f"nReg {int(nreg[(nreg < lo) | (nreg > N)][0])} outside {lo}..{N}")
        if (nreg > rcap).any() or ((nreg == rcap) & (nreg < N)).any():
            _fail(src, "I", f"nReg {int(nreg.max())} leaves no free projection slot of {rcap}")
        trust = I[:, K.TRUST]
        if not np.isin(trust, (0, 1)).all():
            _fail(src, "I", "trustworthy flags must be 0 or 1")

    Vu = st["V"][used]  # (n_used, NV, N)
    _check_min(src, "V", Vu[:, K.ALD], 0.0, what="alpha")
    _check_min(src, "V", Vu[:, K.VARX], 0.0, what="var_x of an RF")
    Au = np.moveaxis(st["A"], 3, 1)[used]  # (n_used, NA, N)
    add = Au[:, K.ADD]
    _check_min(src, "A", add, 0.0, what="diagonal of D")
    if diag:
        md2 = Vu[:, K.MD] ** 2
        if not _close(add, md2, np.maximum(add, md2)).all():
            _fail(src, "A", "diagonal of D is not the square of the diagonal M (V) of its RF")
    elif nreg.size:
        Gu = st["G"][used]  # (n_used, NG, N, N)
        Mu = np.triu(Gu[:, K.GM])
        Du = Gu[:, K.GD]
        scale = np.abs(Du).max(axis=(1, 2), keepdims=True)
        if not _close(Du, np.swapaxes(Du, 1, 2), scale).all():
            _fail(src, "G", "distance metric D is not symmetric")
        if not _close(Du, np.swapaxes(Mu, 1, 2) @ Mu, scale).all():
            _fail(src, "G", "distance metric D is not M^T M for its upper-triangular factor M")
        if not _close(add, np.diagonal(Du, axis1=1, axis2=2), scale[:, :, 0]).all():
            _fail(src, "A", "diagonal of D differs from the full metric D (G)")
    PRu = st["PR"][used]  # (n_used, Rcap, NPR)
    proj = np.arange(rcap)[None, :] < nreg[:, None]  # projections in use
    P = PRu[proj]  # (n_proj, NPR)
    for f, what, strict in ((K.SSS2, "SSs2", False), (K.SUMW, "sum_w", True),
                            (K.NDATA, "n_data", False), (K.LAM, "lambda", False),
                            (K.SUMECV2, "sum_e_cv2", False)):
        _check_min(src, "PR", P[:, f], 0.0, strict=strict, what=what)
    Su = st["S"][used]
    _check_min(src, "S", Su[:, K.SUME2], 0.0, what="sum_e2")
    _check_min(src, "S", Su[:, K.SSP], 0.0, what="SSp")

    out = {k: np.ascontiguousarray(v) for k, v in st.items()}
    out.update(params=params, n_data=n_data, y1d=bool(y1d), diag=bool(diag), N=N, M=M)
    return out
