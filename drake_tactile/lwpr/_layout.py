"""The layout of LWPR's receptive-field store, shared by its numba kernels.

All receptive-field (RF) state lives in a handful of packed arrays, indexed by
``[output m, rf k, field, ...]`` (see ``model.py`` for the allocation):

* ``A``  float64 (M, 2, N, K): centre and diagonal of D, RF index last, so the
  activation scan over all RFs is a SIMD loop over contiguous memory.
* ``V``  float64 (M, K, NV, N): per-RF vectors of length N (diagonal M, alpha,
  b, h, mean_x, var_x).
* ``PR`` float64 (M, K, Rcap, NPR): per-projection scalars (beta, SSs2, ...).
* ``Q``  float64 (M, K, Rcap, NQ, N): per-projection vectors (U, P, SXresYres,
  SSXres); Rcap (<= N) grows with the largest number of projections in use, so
  an RF's state stays small and contiguous (cache-friendly).
* ``G``  float64 (M, K, NG, N, N) for a full distance metric (M, D, alpha, b, h);
  shape (M, K, NG, 0, 0) when ``diag_only`` (the diagonal versions live in V, so a
  diagonal model touches N, not N*N, numbers per metric array).
* ``S``  float64 (M, K, NS): per-RF scalars (beta0, sum_e2, SSp).
* ``I``  int64   (M, K, NI): nReg and the trustworthy flag.
* ``nrf`` int64 (M,): RFs in use per output.

The kernels: ``_train.py`` (the training update, RF creation and pruning),
``_predict.py`` (prediction on the store itself: any metric, Jacobians) and
``_packed.py`` (prediction on the compact prediction pack: the diagonal metric's fast
paths).
"""
# ---- field indices (compile-time constants for numba) ----------------------
# V fields
MD = 0       # diagonal of M (diag_only)
ALD = 1      # alpha (diag_only)
BD = 2       # log alpha (diag_only, meta)
HD = 3       # IDBD memory trace (diag_only, meta)
MEANX = 4
VARX = 5
NV = 6
# PR fields (per-projection scalars)
BETA = 0
SSY = 1      # SSYres
SSS2 = 2
SUMW = 3
SUMECV2 = 4
NDATA = 5
LAM = 6
HH = 7       # H_r  (metric memory trace)
RR = 8       # r_r
NPR = 9
# A fields (centre and diagonal metric, contiguous per RF for the activation scan)
AC = 0       # centre
ADD = 1      # diagonal of D (kept in sync for the full metric too)
NA = 2
# Q fields
QU = 0
QP = 1
QSXY = 2     # SXresYres
QSSX = 3     # SSXres
NQ = 4
# G fields (full metric)
GM = 0
GD = 1
GA = 2
GB = 3
GH = 4
NG = 5
# S fields
BETA0 = 0
SUME2 = 1
SSP = 2
NS = 3
# I fields
NREG = 0
TRUST = 1
NI = 2

# prm (float parameter vector) indices
P_WGEN = 0
P_WPRUNE = 1
P_PEN = 2        # penalty / N
P_METARATE = 3
P_INITLAM = 4
P_FINALLAM = 5
P_TAULAM = 6
P_INITS2 = 7
P_ADDTHR = 8
P_QSKIP = 9
NPRM = 10
# flg (int parameter vector) indices
F_DIAG = 0
F_UPDD = 1
F_META = 2
F_KERNEL = 3     # 0 gaussian, 1 bisquare
NFLG = 4
