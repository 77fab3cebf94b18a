"""Training the feed-forward maps from PID data (paper 6.5), cached on disk.

Three kinds of maps, one LWPR per map (it keeps one independent sub-model per output):

* torque maps x = (q, v, vdot) -> tau at the labelled masses m1, m2;
* sensor maps x -> s at m1, m2;
* the direct map (x, s) -> tau over the unlabelled contexts.

Every second sample trains, the others test (paper's split); the held-out nMSE
(MSE / variance of the target, per output) of each map is returned with the models.
``norm_in`` / ``norm_out`` default to the training data's per-dimension range (LWPR's
doc: normalise by the expected range). A trained model is saved as a portable LWPR file
under ``.cache/models/`` keyed by :data:`MODEL_CACHE_VERSION`, the LWPR file format, the
kind of map, the sha256 of every data file it was trained on and the LWPR parameters, so a
second run loads it in milliseconds. Its ``.json`` beside it records the sha256 of the
model file's bytes; a cached model is used only if the digest matches, ``LWPR.load``
accepts the file, its input and output sizes are the map's and its held-out predictions
are finite. Otherwise one line on stderr names the file and the reason, and the map is
retrained and both files replaced atomically.
"""

import dataclasses
import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_tactile.artifacts import atomic_write_text
from drake_tactile.cache import MODEL_DIR, Entry, EntryProblem, entry_lock, entry_problem
from drake_tactile.config import LwprParams, dump_config
from drake_tactile.dataset import Dataset, split_alternate
from drake_tactile.errors import DataError
from drake_tactile.linear_in_mass import LinearInMassModel
from drake_tactile.lwpr import LWPR
from drake_tactile.lwpr._fileformat import FORMAT as LWPR_FORMAT
from drake_tactile.progress import Progress

MODEL_CACHE_VERSION = 1
"""Bumped when training changes meaning (a new key for every cached model)."""


def nmse(y_true: np.ndarray, y_pred: np.ndarray) -> np.ndarray:
    """Mean squared error / variance of the target, per output column."""
    y_true, y_pred = np.atleast_2d(y_true.T).T, np.atleast_2d(y_pred.T).T
    return np.mean((y_true - y_pred) ** 2, axis=0) / np.var(y_true, axis=0)


def input_ranges(a: np.ndarray) -> np.ndarray:
    r = np.ptp(a, axis=0)
    return np.where(r > 0, r, 1.0)


def make_lwpr(params: LwprParams, X: np.ndarray, Y: np.ndarray) -> LWPR:
    """An unfitted LWPR with ``params``; norms from the data's ranges unless given."""
    kw = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    norm_in = np.asarray(kw.pop("norm_in") or input_ranges(X), dtype=float)
    norm_out = np.asarray(kw.pop("norm_out") or input_ranges(Y), dtype=float)
    seed = kw.pop("seed")
    d_acc, d_sensor = kw.pop("init_D_acc"), kw.pop("init_D_sensor")
    n = X.shape[1]
    init_D = np.full(n, float(kw.pop("init_D")))
    if n >= 9:  # inputs (q, v, vdot[, s]) of the 3-joint arm
        if d_acc >= 0:
            init_D[6:9] = d_acc
        if d_sensor >= 0:
            init_D[9:] = d_sensor
    return LWPR(init_D=init_D, norm_in=norm_in, norm_out=norm_out, random_state=seed, shuffle=True, **kw)


@dataclass
class TrainedMap:
    model: LWPR
    nmse_test: list[float]
    n_receptive_fields: list[int]
    train_seconds: float
    cached: bool
    nmse_plain: list[float] | None = None
    """Held-out nMSE on the samples of the task's own trajectories only (set when the data
    also hold excited copies; comparable with the paper's figures)."""
    path: Path | None = None
    """The model's file in the model cache."""


def model_key(kind: str, digests, params: LwprParams, extra: str = "") -> str:
    """Model cache key: the cache version, the LWPR format, ``kind``, the sha256 of each
    training data file (``Dataset.file_digests``) in order, the parameters and ``extra``."""
    h = hashlib.sha256()
    h.update(f"model cache v{MODEL_CACHE_VERSION} {LWPR_FORMAT}\n{kind}\n".encode())
    for d in digests:
        if not (isinstance(d, str) and len(d) == 64):
            raise ValueError(f"data file digests must be sha256 hex strings, got {d!r}")
        h.update(d.encode())
    h.update(dump_config(params).encode())
    h.update(extra.encode())
    return h.hexdigest()[:16]


def _model_parser(n_in: int, n_out: int, path: Path):
    """``parse(content, sidecar)`` of a cached model for :func:`drake_tactile.cache.entry_problem`:
    the sidecar of this cache version with a training time, a model file LWPR accepts, of
    the map's input and output sizes."""
    def parse(data: bytes, meta: dict) -> LWPR:
        if meta.get("version") != MODEL_CACHE_VERSION:
            raise EntryProblem(f"{path.with_suffix('.json')}: lacks the version {MODEL_CACHE_VERSION} record")
        seconds = meta.get("train_seconds")
        if not isinstance(seconds, (int, float)) or not math.isfinite(seconds) or seconds < 0:
            raise EntryProblem(f"{path.with_suffix('.json')}: train_seconds {seconds!r} is not a duration")
        model = LWPR.from_bytes(data, source=str(path))
        if model.n_features_in_ != n_in or model.n_outputs_ != n_out or model._y1d:
            raise EntryProblem(f"{path}: model maps {model.n_features_in_} -> {model.n_outputs_}, the map needs "
                               f"{n_in} -> {n_out}")
        return model

    return parse


def _model_sidecar(model: LWPR, kind: str, params: LwprParams, seconds: float, held_out: dict) -> dict:
    return {"kind": kind, "version": MODEL_CACHE_VERSION, "n_in": model.n_features_in_, "n_out": model.n_outputs_,
            "train_seconds": seconds, "params": dump_config(params), "held_out": held_out}


def _held_out_digest(X_test: np.ndarray, Y_test: np.ndarray, plain) -> str:
    h = hashlib.sha256()
    for a in (X_test, Y_test) + (() if plain is None else (np.asarray(plain, dtype=np.float64),)):
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _nmse_list(value, n_out: int) -> list[float] | None:
    if not (isinstance(value, list) and len(value) == n_out
            and all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)):
        return None
    return [float(v) for v in value]


def _recorded_nmse(meta: dict, digest: str, n_out: int, plain) -> tuple | None:
    """(nmse, nmse_plain) recorded with a cached model for exactly this held-out data (and
    subset ``plain``), else None."""
    rec = meta.get("held_out")
    if not (isinstance(rec, dict) and rec.get("sha256") == digest):
        return None
    err = _nmse_list(rec.get("nmse"), n_out)
    err_plain = None if plain is None else _nmse_list(rec.get("nmse_plain"), n_out)
    if err is None or (plain is not None and err_plain is None):
        return None
    return err, err_plain


def _held_out_nmse(Y_test, y_hat, plain) -> tuple:
    y_hat = np.asarray(y_hat).reshape(Y_test.shape)
    err = nmse(Y_test, y_hat).tolist()
    return err, (None if plain is None else nmse(Y_test[plain], y_hat[plain]).tolist())


def train_map(kind: str, X: np.ndarray, Y: np.ndarray, params: LwprParams, key: str,
              model_dir: Path = MODEL_DIR, progress: bool = True, plain=None) -> TrainedMap:
    """Fits (or loads the cached) LWPR on the even samples of (X, Y), tests on the odd
    (``plain``: a mask of the rows of X from the task's own trajectories, for ``nmse_plain``)."""
    return fit_map(kind, X[0::2], Y[0::2], X[1::2], Y[1::2], params, key, model_dir, progress,
                      None if plain is None else np.asarray(plain, dtype=bool)[1::2])


def fit_map(kind, X_train, Y_train, X_test, Y_test, params, key, model_dir, progress, plain=None,
               fit=None) -> TrainedMap:
    """``plain``: optional boolean mask of the held-out rows from the task's own trajectories
    (their nMSE becomes ``nmse_plain``). ``fit(model, X, Y, on_epoch)``: how an uncached
    model is fitted (default ``model.fit``)."""
    path = Path(model_dir) / f"{kind}_{key}.lwpr.npz"
    with entry_lock(path):  # a process sharing the cache may be training it: wait, then load it
        return _fit_map(kind, X_train, Y_train, X_test, Y_test, params, key, path, progress, plain, fit)


def _fit_map(kind, X_train, Y_train, X_test, Y_test, params, key, path, progress, plain, fit) -> TrainedMap:
    entry = Entry(path)
    t0 = time.perf_counter()
    model = meta = problem = None
    if entry.exists():
        model, meta, problem = entry_problem(entry, _model_parser(X_train.shape[1], Y_train.shape[1], path))
    digest = _held_out_digest(X_test, Y_test, plain)
    err = err_plain = None
    train_seconds = None if meta is None else float(meta["train_seconds"])
    if model is not None:
        # The file's digest matched: the model is the one saved, whose held-out nMSE (finite
        # predictions) was recorded with it for this held-out data; otherwise predict once.
        recorded = _recorded_nmse(meta, digest, Y_test.shape[1], plain)
        if recorded is not None:
            err, err_plain = recorded
        else:
            y_hat = model.predict(X_test)
            if not np.isfinite(y_hat).all():
                model, problem = None, f"{path}: non-finite predictions on the held-out data"
            else:
                err, err_plain = _held_out_nmse(Y_test, y_hat, plain)
                entry.update_sidecar(dict(meta, held_out={"sha256": digest, "nmse": err, "nmse_plain": err_plain}))
    cached = model is not None
    if problem is not None:
        print(f"  {kind}: cached model unusable: {problem}; retraining", file=sys.stderr, flush=True)
    if not cached:
        model = make_lwpr(params, X_train, Y_train)
        with Progress(model.n_epochs, f"train {kind} ({X_train.shape[0]} samples, {X_train.shape[1]} -> "
                      f"{Y_train.shape[1]})", "epoch", enabled=progress) as bar:
            if fit is None:
                model.fit(X_train, Y_train, on_epoch=lambda k: bar.update(1))
            else:
                fit(model, X_train, Y_train, lambda k: bar.update(1))
        train_seconds = time.perf_counter() - t0
        err, err_plain = _held_out_nmse(Y_test, model.predict(X_test), plain)
        if not np.all(np.isfinite(err)):
            raise DataError(f"{kind}: the freshly trained map's held-out nMSE is not finite ({err}); its training "
                            f"data (inputs up to {np.max(np.abs(X_train)):.3g}, targets up to "
                            f"{np.max(np.abs(Y_train)):.3g}) hold values the fit overflows on; it is not saved")
        entry.write(model.to_bytes(), _model_sidecar(model, kind, params, train_seconds,
                                                     {"sha256": digest, "nmse": err, "nmse_plain": err_plain}))
    rfs = [int(n) for n in np.atleast_1d(model.n_receptive_fields_)]
    if progress:
        how = "loaded" if cached else f"trained in {train_seconds:.1f} s"
        print(f"  {kind}: {how}; held-out nMSE {np.round(err, 6).tolist()}, RFs {rfs}", file=sys.stderr, flush=True)
    return TrainedMap(model, err, rfs, train_seconds, cached, nmse_plain=err_plain, path=path)


def _read_evaluation(path: Path) -> tuple[list[float] | None, str | None]:
    """(nMSE per output, None) of a cached evaluation file, or (None, why it is unusable):
    a JSON object whose ``nmse`` is a non-empty list of finite numbers."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        return None, f"unreadable ({type(err).__name__})"
    values = doc.get("nmse") if isinstance(doc, dict) else None
    if not isinstance(values, list) or not values or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in values):
        return None, "not an object with a list of finite nMSE values"
    return [float(v) for v in values], None


def evaluate_map(tm: TrainedMap, data_paths, load_xy, progress: bool = True, label: str = "") -> list[float]:
    """nMSE per output of ``tm.model`` on the data ``(X, Y) = load_xy()``, cached next to
    the model file (keyed by the model file and the names of ``data_paths``, the data files
    ``load_xy`` reads, whose names hold the hash of what made them)."""
    h = hashlib.sha256()
    for p in data_paths:
        h.update(Path(p).name.encode())
    cache = None
    if tm.path is not None:
        cache = Path(tm.path).with_name(Path(tm.path).name.replace(".lwpr.npz", "") + f".eval_{h.hexdigest()[:16]}.json")
        if cache.exists():
            recorded, problem = _read_evaluation(cache)
            if problem is None:
                return recorded
            print(f"  {label or 'map'}: cached evaluation unusable: {cache}: {problem}; evaluating again",
                  file=sys.stderr, flush=True)
    X, Y = load_xy()
    y_hat = np.asarray(tm.model.predict(X)).reshape(Y.shape)
    err = nmse(Y, y_hat).tolist()
    if not np.all(np.isfinite(err)):
        raise DataError(f"the {label or 'map'} map's nMSE on its data is not finite ({err}): the recordings "
                        f"{', '.join(Path(p).name for p in data_paths)} hold values its predictions overflow on")
    if cache is not None:
        atomic_write_text(cache, json.dumps({"nmse": err, "data": [Path(p).name for p in data_paths]}))
    if progress:
        print(f"  {label or 'map'}: whole-trajectory nMSE {np.round(err, 6).tolist()}", file=sys.stderr, flush=True)
    return err


def train_linear_in_mass(kind: str, dataset: Dataset, target: str, params: LwprParams, m1: float, m2: float,
                         noise_var: float = 0.0, model_dir: Path = MODEL_DIR, progress: bool = True):
    """Two maps x -> ``target`` ('tau' or 's') at the labelled masses m1, m2, combined into a
    :class:`LinearInMassModel` (g, h = eq. 9, or s0, phi = eq. 14)."""
    maps = []
    for m in (m1, m2):
        i = dataset.masses.index(m)
        X, Y = dataset.x(i), dataset.contexts[i][target]
        tm = train_map(f"{kind}_m{m:g}", X, Y, params, model_key(kind, dataset.context_digests(i), params, dataset.input_key),
                       model_dir,
                       progress, plain=dataset.plain[i] if dataset.copies else None)
        if dataset.copies:
            if progress:
                print(f"    on the task's own trajectories: held-out nMSE {np.round(tm.nmse_plain, 6).tolist()}",
                      file=sys.stderr, flush=True)
        maps.append(tm)
    model = LinearInMassModel(maps[0].model, maps[1].model, m1, m2, noise_var=noise_var)
    return model, maps


def _direct_key(dataset: Dataset, params: LwprParams) -> str:
    return model_key("direct", dataset.file_digests(), params, dataset.input_key)


def direct_model_path(dataset: Dataset, params: LwprParams, model_dir: Path = MODEL_DIR) -> Path:
    """Where :func:`train_direct` caches the direct map of ``dataset`` and ``params``."""
    return Path(model_dir) / f"direct_{_direct_key(dataset, params)}.lwpr.npz"


def _direct_xy(dataset: Dataset):
    """(X_train, Y_train, X_test, Y_test, plain) of the direct map: the paper's split per
    context (even samples of every context train)."""
    halves = [split_alternate({"X": dataset.xs(i), "Y": dataset.contexts[i]["tau"]}) for i in range(len(dataset.masses))]
    X_train, Y_train = (np.vstack([h[0][k] for h in halves]) for k in ("X", "Y"))
    X_test, Y_test = (np.vstack([h[1][k] for h in halves]) for k in ("X", "Y"))
    plain = np.concatenate([np.asarray(dataset.plain[i], dtype=bool)[1::2] for i in range(len(dataset.masses))]) \
        if dataset.copies else None
    return X_train, Y_train, X_test, Y_test, plain


def direct_part_path(dataset: Dataset, params: LwprParams, columns, model_dir: Path = MODEL_DIR) -> Path:
    """Where :func:`train_direct_part` leaves the direct map's outputs ``columns``."""
    return Path(model_dir) / f"direct_{_direct_key(dataset, params)}.part{'-'.join(str(c) for c in columns)}.lwpr.npz"


def train_direct_part(dataset: Dataset, params: LwprParams, columns, model_dir: Path = MODEL_DIR) -> Path:
    """Fits the direct map's outputs ``columns`` alone (``LWPR.output_model``) and saves them
    to :func:`direct_part_path`, for a :func:`train_direct` in another process to join
    (``helper_columns``). Returns the path."""
    X_train, Y_train, _, _, _ = _direct_xy(dataset)
    columns = [int(c) for c in columns]
    part = make_lwpr(params, X_train, Y_train).output_model(columns).fit(X_train, Y_train[:, columns])
    path = direct_part_path(dataset, params, columns, model_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    part.save(path)
    return path


def train_direct(dataset: Dataset, params: LwprParams, model_dir: Path = MODEL_DIR, progress: bool = True,
                 helper_columns=(), wait_helper=None):
    """The direct map (x, s) -> tau on all contexts of ``dataset``, unlabelled. The paper's
    split is applied per context (even samples of every context train).

    ``helper_columns``: outputs another process is fitting meanwhile (:func:`train_direct_part`);
    if the map is not cached, this call fits the other outputs, then ``wait_helper()``
    (True: the helper succeeded) and joins its part (``LWPR.join_outputs``: the same model
    as fitting all outputs here, bit for bit); a failed helper's outputs are fitted here."""
    X_train, Y_train, X_test, Y_test, plain = _direct_xy(dataset)
    key = _direct_key(dataset, params)
    helper_columns = [int(c) for c in helper_columns]

    def fit_with_helper(model, X, Y, on_epoch):
        mine = [c for c in range(Y.shape[1]) if c not in helper_columns]
        here = model.output_model(mine).fit(X, Y[:, mine], on_epoch=on_epoch)
        path = direct_part_path(dataset, params, helper_columns, model_dir)
        other = None
        if (wait_helper is None or wait_helper()) and path.is_file():
            try:
                other = LWPR.load(path)
            except ValueError as err:
                print(f"  direct: the helper's part {path} is unusable ({err}); fitting it here", file=sys.stderr,
                      flush=True)
        if other is None:
            other = model.output_model(helper_columns).fit(X, Y[:, helper_columns])
        try:
            model.join_outputs([(mine, here), (helper_columns, other)])
        except ValueError as err:
            print(f"  direct: the helper's part does not fit this map ({err}); fitting it here", file=sys.stderr,
                  flush=True)
            other = model.output_model(helper_columns).fit(X, Y[:, helper_columns])
            model.join_outputs([(mine, here), (helper_columns, other)])
        path.unlink(missing_ok=True)
    return fit_map("direct", X_train, Y_train, X_test, Y_test, params, key, model_dir, progress, plain,
                   fit_with_helper if helper_columns else None)


def structured_labels(model, dataset: Dataset, i: int) -> np.ndarray:
    """The structured direct map's training targets of context ``i`` of ``dataset``."""
    c = dataset.contexts[i]
    return model.labels(dataset.x(i), c["s"], model.reading_rates(c["s"], c["t"]), c["tau"])


def train_direct_structured(dataset: Dataset, params: LwprParams, scene_config, pad_damping: bool = True,
                            rate_cutoff_hz: float = 0.0, model_dir: Path = MODEL_DIR, progress: bool = True):
    """The structured direct map (drake_tactile/structured_direct.py) on all contexts of
    ``dataset``, unlabelled: its learned part mu_0 x -> tau - T(q) s, the paper's split per
    context. Returns (:class:`~drake_tactile.structured_direct.StructuredDirectModel`,
    :class:`TrainedMap` of mu_0; its held-out error is the whole map's torque error, as
    tau - (mu_0 + T s) = labels - mu_0)."""
    from drake_tactile.structured_direct import StructuredDirectModel

    model = StructuredDirectModel(None, scene_config, pad_damping=pad_damping, rate_cutoff_hz=rate_cutoff_hz)
    halves = []
    for i in range(len(dataset.masses)):
        x = dataset.x(i)
        halves.append(split_alternate({"X": x, "Y": structured_labels(model, dataset, i)}))
    X_train, Y_train = (np.vstack([h[0][k] for h in halves]) for k in ("X", "Y"))
    X_test, Y_test = (np.vstack([h[1][k] for h in halves]) for k in ("X", "Y"))
    plain = np.concatenate([np.asarray(dataset.plain[i], dtype=bool)[1::2] for i in range(len(dataset.masses))]) \
        if dataset.copies else None
    # The key: the data, the parameters and what T depends on (the pads and the arm's kinematics).
    key = model_key("direct_structured", dataset.file_digests(), params,
               extra=f"T: {dump_config(dataclasses.replace(scene_config, initial_mass=0.0))}; r: {model.rate_weight!r}; "
                     f"a: {model.rate_pole!r}{dataset.input_key}")
    tm = fit_map("direct_structured", X_train, Y_train, X_test, Y_test, params, key, model_dir, progress, plain)
    model.arm = tm.model
    return model, tm
