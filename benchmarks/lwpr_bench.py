#!/usr/bin/env python
"""LWPR benchmark: accuracy and speed on cross2d and an arm14-like data set.

Data sets (LWPR_SPEC.md §7, generated here with numpy):

* cross2d: y = max(exp(-10 x1^2), exp(-50 x2^2), 1.25 exp(-5 (x1^2 + x2^2)))
  + N(0, 0.1^2), x ~ U[-1, 1]^2; test on the clean 41 x 41 grid.
* arm14: a 3-DOF spatial arm (base yaw, shoulder and elbow pitch; gravity,
  viscous + smooth Coulomb friction), rigid-body inverse dynamics (Newton-Euler)
  along one smooth, continuous, quasi-periodic figure-8 joint trajectory (yaw at
  0.35 Hz, pitches at 0.7 Hz, slow incommensurate amplitude modulation and centre
  drift, so it never repeats exactly), carrying an object of one of five masses
  (0, 0.5, 1, 1.5, 2 kg, cycling every 24 s).  Input (q, qd, qdd, s) with 5
  'sensor' channels linear in mass x the end effector's proper acceleration seen
  in the hand frame (+1 % of std noise); output the 3 joint torques (+1 % of std
  noise, i.e. a 1e-4 nMSE floor).  120k samples at 100 Hz.  Split 'interleaved'
  (even samples train, odd test) or 'blocks' (alternating 2 s chunks).
  Normalisation: norm_in = training range (max - min) of each input, norm_out =
  range of each output (the LWPR doc's advice: norm_in from the input ranges).
  The reference's exact trajectories are not recorded; the free parameters were
  chosen so that the data's fingerprints match LWPR_SPEC.md section 7: the
  w_gen cover of the normalised inputs at init_D = 30 (which fixes the RF count
  when D hardly moves: ~184 RFs/output vs the reference's 647/3 = 216), 5-NN
  'blocks' nMSE (0.013 vs 0.0145) and linear nMSE (0.027 vs 0.035).  Not matched:
  5-NN interleaved (0.0013 vs 0.00046) and the growth of the cover with init_D
  (ours 102 / 552 / 2034 RFs at D10 / D30 / D60 vs the reference's 260 / 647 /
  1020: its data are 'lower-dimensional' at fine scales than this stand-in).
  ``--arm-data segments`` gives the earlier stand-in (an independent random
  figure 8 every 24 s, with jumps at the borders): its inputs cover ~2.5x more
  normalised volume, hence ~2.2x the reference's RFs at the same settings.

Reported: nMSE per output, #RFs, training samples/s (all outputs; passes x
n_train / time; and with one sample a partial_fit call, the first 2000 samples
into a fresh model: the per-call cost), predictions/s with and without confidence (batch ``predict``),
single-sample latency of ``predict_one`` and of ``predict(x, return_conf=True)``
in µs, model size.  The LAST stdout line is one JSON object.

Examples::

    python benchmarks/lwpr_bench.py --preset example
    python benchmarks/lwpr_bench.py                     # arm14, D30, 3 passes
    python benchmarks/lwpr_bench.py --preset D60_wg01 --split blocks
    python benchmarks/lwpr_bench.py --n-train 20000 --passes 1   # quick
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from drake_tactile.lwpr import LWPR  # noqa: E402
from drake_tactile.lwpr.datasets import cross2d

# Presets.  The arm14 ones use the library defaults (init_alpha=50, w_gen=0.1)
# except what the name says (the spec does not record the reference's exact preset
# arguments; the defaults reproduce its RF counts best).
PRESETS = {
    "example": dict(data="cross2d", passes=1,
                    params=dict(init_D=50.0, init_alpha=250.0, w_gen=0.2)),
    "D10_a1000": dict(data="arm14", passes=3,
                      params=dict(init_D=10.0, init_alpha=1000.0)),
    "D30": dict(data="arm14", passes=3,
                params=dict(init_D=30.0)),
    "D60_wg01": dict(data="arm14", passes=3,
                     params=dict(init_D=60.0, w_gen=0.1)),
    "D100": dict(data="arm14", passes=3,
                 params=dict(init_D=100.0)),
}

REFERENCE = {  # LWPR_SPEC.md §7 (C library, this VM)
    ("example", "interleaved"): dict(nmse=[0.0220], rfs=56, train=(330e3, 600e3),
                                     pred=(490e3, 1e6), mb=0.03),
    ("D10_a1000", "interleaved"): dict(nmse=[0.0148, 0.0070, 0.0051], rfs=260,
                                       train=(21e3, 26e3), pred=(35e3, 39e3), mb=2.4),
    ("D30", "interleaved"): dict(nmse=[0.0068, 0.0033, 0.0016], rfs=647,
                                 train=(9.7e3, 15.7e3), pred=(11e3, 17e3), mb=5.9),
    ("D60_wg01", "interleaved"): dict(nmse=[0.0039, 0.0016, 0.0011], rfs=1020,
                                      train=(4.5e3, 10.7e3), pred=(4.5e3, 11e3), mb=9.4),
    ("D100", "interleaved"): dict(nmse=[0.0024, 0.0010, 0.0007], rfs=4075,
                                  train=(1.1e3, 1.1e3), pred=(1.1e3, 1.1e3), mb=37),
    ("D30", "blocks"): dict(nmse=[0.0089, 0.0059, 0.0030], rfs=651, train=(10e3, 10e3),
                            pred=(12e3, 12e3), mb=6.0),
    ("D60_wg01", "blocks"): dict(nmse=[0.0054, 0.0050, 0.0024], rfs=984,
                                 train=(4.6e3, 4.6e3), pred=(5.2e3, 5.2e3), mb=9.0),
}


# ----------------------------------------------------------------------------- data
def make_cross2d(n_train=20000, seed=0):
    X, y, Xt, yt = cross2d(n_train, seed)
    return X, y[:, None], Xt, yt[:, None]


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    R[..., 2, 2] = 1
    return R


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = c, s, -s, c
    R[..., 1, 1] = 1
    return R


def arm3_inverse_dynamics(q, qd, qdd, m_obj):
    """Newton-Euler inverse dynamics of the 3-DOF arm, vectorised over samples.

    Returns torques (n, 3) and the object's proper acceleration in the hand frame
    (n, 3) (a_tip - g, rotated into link 3's frame)."""
    L2, L3 = 0.5, 0.4
    m2, m3 = 2.0, 1.5
    I1zz = 0.05
    g = np.array([0.0, 0.0, -9.81])
    ez = np.array([0.0, 0.0, 1.0])
    cr = np.cross
    R1 = _rot_z(q[:, 0])
    R2 = R1 @ _rot_y(q[:, 1])
    R3 = R1 @ _rot_y(q[:, 1] + q[:, 2])
    y1 = R1[:, :, 1]                      # pitch axis (world)
    x2, x3 = R2[:, :, 0], R3[:, :, 0]     # link directions
    w1 = qd[:, 0:1] * ez
    w2 = w1 + qd[:, 1:2] * y1
    w3 = w2 + qd[:, 2:3] * y1
    a1 = qdd[:, 0:1] * ez
    a2 = a1 + qdd[:, 1:2] * y1 + cr(w1, qd[:, 1:2] * y1)
    a3 = a2 + qdd[:, 2:3] * y1 + cr(w2, qd[:, 2:3] * y1)

    def acc(a0, al, w, r):
        return a0 + cr(al, r) + cr(w, cr(w, r))

    r2c, r2e = 0.5 * L2 * x2, L2 * x2
    r3c, r3e = 0.5 * L3 * x3, L3 * x3
    ac2 = acc(0.0, a2, w2, r2c)
    ap3 = acc(0.0, a2, w2, r2e)
    ac3 = acc(ap3, a3, w3, r3c)
    ae = acc(ap3, a3, w3, r3e)

    def inertia(R, m, L):
        Ib = np.diag([1e-3 * m, m * L * L / 12, m * L * L / 12])
        return R @ Ib @ np.swapaxes(R, 1, 2)

    I2, I3 = inertia(R2, m2, L2), inertia(R3, m3, L3)

    def euler(I, al, w):
        return np.einsum("nij,nj->ni", I, al) + cr(w, np.einsum("nij,nj->ni", I, w))

    Fo = m_obj[:, None] * (ae - g)
    F3c = m3 * (ac3 - g)
    N3 = euler(I3, a3, w3) + cr(r3c, F3c) + cr(r3e, Fo)
    F3 = F3c + Fo
    F2c = m2 * (ac2 - g)
    N2 = euler(I2, a2, w2) + cr(r2c, F2c) + cr(r2e, F3) + N3
    N1 = I1zz * a1 + N2
    tau = np.stack([N1[:, 2], (N2 * y1).sum(1), (N3 * y1).sum(1)], axis=1)
    # friction: viscous + smooth Coulomb
    visc = np.array([0.3, 0.5, 0.3])
    coul = np.array([0.4, 0.6, 0.3])
    tau = tau + visc * qd + coul * np.tanh(qd / 0.05)
    proper_hand = np.einsum("nji,nj->ni", R3, ae - g)
    return tau, proper_hand


def _figure8_trajectory(n, dt, rng, f0=0.35, amp=(0.9, 0.5, 0.5), centre=(0.0, -0.2, 0.9),
                       eps=0.3, drift=0.3, f_slow=(1 / 80, 1 / 30)):
    """Smooth, continuous, quasi-periodic figure-8-like joint trajectory.

    Base yaw at f0, shoulder and elbow pitch at 2 f0 (the figure 8), each with a
    slow amplitude modulation (depth ``eps``) and a slow drift of its centre
    (``drift`` x amplitude), at random incommensurate frequencies in ``f_slow``
    -- so the motion never repeats exactly (the 'blocks' split is a real
    generalisation test) yet stays on a narrow tube around one figure 8.  A sum of
    sinusoids, so q, qd, qdd are exact and continuous.  f0 = 0.35 Hz is chosen
    incommensurate with the 4 s train/test cycle of the 'blocks' split (f0 = 0.25
    would alias: every training block would see the same half of the yaw cycle).
    """
    t = np.arange(n) * dt
    q = np.tile(np.asarray(centre, dtype=float), (n, 1))
    qd = np.zeros((n, 3))
    qdd = np.zeros((n, 3))

    def add(i, a, w, p):
        arg = w * t + p
        q[:, i] += a * np.sin(arg)
        qd[:, i] += a * w * np.cos(arg)
        qdd[:, i] -= a * w * w * np.sin(arg)

    w0 = 2 * np.pi * f0
    for i, mult in enumerate((1.0, 2.0, 2.0)):
        ph = rng.uniform(0, 2 * np.pi)
        add(i, amp[i], mult * w0, ph)
        for _ in range(2):   # amplitude modulation = two sidebands
            om, pm = 2 * np.pi * rng.uniform(*f_slow), rng.uniform(0, 2 * np.pi)
            a = amp[i] * eps / 2
            add(i, a, mult * w0 - om, ph - pm + np.pi / 2)
            add(i, a, mult * w0 + om, ph + pm - np.pi / 2)
        for _ in range(2):   # slow drift of the centre
            add(i, drift * amp[i] / 2, 2 * np.pi * rng.uniform(*f_slow),
                rng.uniform(0, 2 * np.pi))
    return q, qd, qdd


def _segment_trajectories(n, dt, rng, seg):
    """Old stand-in (kept for comparison, ``--arm-data segments``): an independent
    random figure 8 every ``seg`` samples (jumps in q at the segment borders)."""
    q = np.empty((n, 3))
    qd = np.empty((n, 3))
    qdd = np.empty((n, 3))
    for s0 in range(0, n, seg):
        idx = np.arange(s0, min(n, s0 + seg))
        t = (idx - s0) * dt
        om = 2 * np.pi * rng.uniform(0.15, 0.4)
        c = rng.uniform([-0.5, -0.6, 0.4], [0.5, 0.2, 1.4])
        A = rng.uniform([0.4, 0.2, 0.2], [0.9, 0.5, 0.5])
        ph = rng.uniform(0, 2 * np.pi, 3)
        f = np.array([1.0, 2.0, 2.0])
        arg = f * om * t[:, None] + ph
        q[idx] = c + A * np.sin(arg)
        qd[idx] = A * f * om * np.cos(arg)
        qdd[idx] = -A * (f * om) ** 2 * np.sin(arg)
    return q, qd, qdd


def make_arm14(n=120000, seed=0, split="interleaved", dt=0.01, seg_s=24.0,
               variant="figure8"):
    """arm14 stand-in (LWPR_SPEC.md section 7).  ``variant``: "figure8" (default:
    one continuous quasi-periodic figure 8, see ``_figure8_trajectory``) or
    "segments" (the earlier stand-in: a new random figure 8 every 24 s).  The
    object mass cycles through 0, 0.5, 1, 1.5, 2 kg every ``seg_s`` seconds."""
    rng = np.random.default_rng(seed)
    masses = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    seg = int(round(seg_s / dt))
    if variant == "figure8":
        q, qd, qdd = _figure8_trajectory(n, dt, rng)
    elif variant == "segments":
        q, qd, qdd = _segment_trajectories(n, dt, rng, seg)
    else:
        raise ValueError(variant)
    m_obj = masses[(np.arange(n) // seg) % 5]
    tau, prop = arm3_inverse_dynamics(q, qd, qdd, m_obj)
    Smap = rng.normal(size=(5, 3))
    sens = (m_obj[:, None] * prop) @ Smap.T * 1e-4   # 'meters'-like scale
    sens += 0.01 * sens.std(0) * rng.normal(size=sens.shape)   # 1 % noise
    tau += 0.01 * tau.std(0) * rng.normal(size=tau.shape)      # 1 % noise
    X = np.hstack([q, qd, qdd, sens])
    if split == "interleaved":
        tr = np.arange(n) % 2 == 0
    elif split == "blocks":
        tr = (np.arange(n) // int(round(2.0 / dt))) % 2 == 0
    else:
        raise ValueError(split)
    return X[tr], tau[tr], X[~tr], tau[~tr]


# ----------------------------------------------------------------------------- bench
def nmse(Y, P):
    return ((Y - P) ** 2).mean(0) / Y.var(0)


def baselines(X, Y, Xt, Yt, norm_in):
    """Linear least squares and (if scikit-learn is installed) 5-NN nMSE."""
    A = np.c_[X, np.ones(len(X))]
    coef = np.linalg.lstsq(A, Y, rcond=None)[0]
    out = dict(linear=[round(float(v), 6) for v in nmse(Yt, np.c_[Xt, np.ones(len(Xt))] @ coef)])
    try:
        from sklearn.neighbors import KNeighborsRegressor
    except ImportError:
        return out
    s = np.ones(X.shape[1]) if norm_in is None else norm_in
    knn = KNeighborsRegressor(5).fit(X / s, Y)
    out["knn5"] = [round(float(v), 6) for v in nmse(Yt, knn.predict(Xt / s))]
    return out


def run(preset, split="interleaved", n_train=None, passes=None, seed=0, n_latency=2000,
        overrides=None, with_baselines=False, arm_data="figure8"):
    cfg = PRESETS[preset]
    passes = cfg["passes"] if passes is None else passes
    if cfg["data"] == "cross2d":
        X, Y, Xt, Yt = make_cross2d(20000 if n_train is None else n_train, seed)
        norm_in, norm_out = None, None
    else:
        X, Y, Xt, Yt = make_arm14(seed=seed, split=split, variant=arm_data)
        if n_train is not None:
            X, Y = X[:n_train], Y[:n_train]
        norm_in = X.max(0) - X.min(0)
        norm_out = Y.max(0) - Y.min(0)
    params = dict(cfg["params"], norm_in=norm_in, norm_out=norm_out, cutoff=0.001,
                  n_epochs=1, shuffle=False)
    params.update(overrides or {})
    rng = np.random.default_rng(seed)
    # warm-up / compile (cached by numba after the first run on this machine)
    t0 = time.perf_counter()
    w = LWPR(**params).partial_fit(X[:50], Y[:50])
    w.predict(Xt[:5], return_conf=True)
    w.predict(Xt[:5])
    w.predict_one(Xt[0])
    warm = time.perf_counter() - t0

    model = LWPR(**params)
    t_train = 0.0
    for _ in range(passes):
        idx = rng.permutation(X.shape[0])
        Xs, Ys = X[idx], Y[idx]
        t0 = time.perf_counter()
        model.partial_fit(Xs, Ys)
        t_train += time.perf_counter() - t0
    n_upd = passes * X.shape[0]
    # the per-call cost: a fresh model given one sample a call (an online learner's use)
    n_one = min(2000, X.shape[0])
    one = LWPR(**params)
    t0 = time.perf_counter()
    for i in range(n_one):
        one.partial_fit(X[i:i + 1], Y[i:i + 1])
    t_one = time.perf_counter() - t0

    t0 = time.perf_counter()
    P = model.predict(Xt)
    t_pred = time.perf_counter() - t0
    t0 = time.perf_counter()
    P2, Cf = model.predict(Xt, return_conf=True)
    t_conf = time.perf_counter() - t0
    assert np.array_equal(P, P2)

    nl = min(n_latency, Xt.shape[0])
    rows = [np.ascontiguousarray(Xt[i]) for i in range(nl)]
    lat1 = np.empty(nl)
    for i, x in enumerate(rows):
        t0 = time.perf_counter()
        model.predict_one(x)
        lat1[i] = time.perf_counter() - t0
    lat2 = np.empty(min(nl, 500))
    for i in range(lat2.shape[0]):
        x = rows[i]
        t0 = time.perf_counter()
        model.predict(x, return_conf=True)
        lat2[i] = time.perf_counter() - t0

    e = nmse(Yt, P)
    inside = float(np.mean(np.abs(Yt - P) <= 1.96 * Cf))
    res = dict(
        preset=preset, data=cfg["data"], split=split if cfg["data"] == "arm14" else None,
        arm_data=arm_data if cfg["data"] == "arm14" else None,
        normalisation=("norm_in = training range (max-min) per input, norm_out = range "
                       "per output" if cfg["data"] == "arm14" else "none (1)"),
        n_train=int(X.shape[0]), n_test=int(Xt.shape[0]), passes=passes,
        params={k: v for k, v in cfg["params"].items()}, overrides=overrides or {},
        nmse=[round(float(v), 6) for v in e], nmse_mean=round(float(e.mean()), 6),
        n_rfs=[int(v) for v in model.n_receptive_fields_],
        n_rfs_total=int(model.n_receptive_fields_.sum()),
        train_samples_per_s=round(n_upd / t_train, 1),
        train_one_per_call_samples_per_s=round(n_one / t_one, 1),
        pred_per_s=round(Xt.shape[0] / t_pred, 1),
        pred_conf_per_s=round(Xt.shape[0] / t_conf, 1),
        predict_one_us_median=round(float(np.median(lat1)) * 1e6, 2),
        predict_one_us_p99=round(float(np.percentile(lat1, 99)) * 1e6, 2),
        predict_row_conf_us_median=round(float(np.median(lat2)) * 1e6, 2),
        model_mb=round(model.model_nbytes() / 1e6, 3),
        frac_err_within_1p96conf=round(inside, 4),
        warmup_s=round(warm, 2),
    )
    if with_baselines:
        res["baselines"] = baselines(X, Y, Xt, Yt, norm_in)
    ref = REFERENCE.get((preset, split if cfg["data"] == "arm14" else "interleaved"))
    if ref is not None:
        res["reference"] = ref
        res["train_ratio_vs_ref"] = [round(res["train_samples_per_s"] / r, 2)
                                     for r in ref["train"]]
        res["pred_conf_ratio_vs_ref"] = [round(res["pred_conf_per_s"] / r, 2)
                                         for r in ref["pred"]]
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="D30", choices=sorted(PRESETS))
    ap.add_argument("--split", default="interleaved", choices=["interleaved", "blocks"])
    ap.add_argument("--n-train", type=int, default=None,
                    help="use only the first n training samples")
    ap.add_argument("--passes", type=int, default=None, help="passes over the train set")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-latency", type=int, default=2000)
    ap.add_argument("--arm-data", default="figure8", choices=["figure8", "segments"],
                    help="arm14 stand-in: one quasi-periodic figure 8 (default) or the "
                         "older independent random figure 8 per 24 s segment")
    ap.add_argument("--baselines", action="store_true",
                    help="also report linear least squares and 5-NN nMSE")
    ap.add_argument("--set", action="append", default=[], metavar="PARAM=VALUE",
                    help="override an LWPR parameter, e.g. --set update_D=False")
    a = ap.parse_args(argv)
    ov = {}
    for s in a.set:
        k, v = s.split("=", 1)
        ov[k] = json.loads(v.lower()) if v.lower() in ("true", "false") else \
            json.loads(v)
    res = run(a.preset, a.split, a.n_train, a.passes, a.seed, a.n_latency, ov,
              a.baselines, a.arm_data)
    print(f"# LWPR bench: {res['preset']} data={res['data']} split={res['split']} "
          f"n_train={res['n_train']} passes={res['passes']}")
    print(f"nMSE per output     : {res['nmse']}  (mean {res['nmse_mean']})")
    print(f"#RFs per output     : {res['n_rfs']}  (total {res['n_rfs_total']})")
    print(f"train samples/s     : {res['train_samples_per_s']:.0f}")
    print(f"  one sample a call : {res['train_one_per_call_samples_per_s']:.0f}")
    print(f"pred/s (no conf)    : {res['pred_per_s']:.0f}")
    print(f"pred/s (with conf)  : {res['pred_conf_per_s']:.0f}")
    print(f"predict_one latency : {res['predict_one_us_median']} us median, "
          f"{res['predict_one_us_p99']} us p99")
    print(f"predict(x, conf)    : {res['predict_row_conf_us_median']} us median")
    print(f"model size          : {res['model_mb']} MB")
    print(f"|err| <= 1.96 conf  : {res['frac_err_within_1p96conf']}")
    if "baselines" in res:
        print(f"baselines nMSE      : {res['baselines']}")
    if "reference" in res:
        r = res["reference"]
        print(f"reference (C lib)   : nMSE {r['nmse']}, RFs {r['rfs']}, train/s "
              f"{r['train']}, pred/s {r['pred']}, {r['mb']} MB")
        print(f"ratios vs reference : train {res['train_ratio_vs_ref']}, pred+conf "
              f"{res['pred_conf_ratio_vs_ref']}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
