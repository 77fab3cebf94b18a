"""Single-sample prediction into the caller's arrays, for control loops: the public face of
LWPR's compiled prediction pack.

``LWPR.predictor(near_radius)`` returns a :class:`Predictor`. Its
:meth:`Predictor.predict_into` writes one sample's prediction and confidence into arrays
the caller owns and allocates nothing, with ``predict_one``'s numbers bit for bit. With
``near_radius`` > 0 it tests only the receptive fields that can be active within that
radius (in normalised input units) of where it last looked, and rescans all of them when
the query leaves that ball: successive queries of a control loop move little, and the
bound is exact, so the numbers do not depend on the radius or on the query history.

Compiled (numba) callers that combine several models in one call read the pack themselves:
``LWPR.prediction_pack()`` is the argument tuple of :func:`predict_one_packed_into` and
:func:`predict_one_near_into`, both exported here, and :func:`pack_capacity` sizes their
work arrays.
"""

from __future__ import annotations

import numpy as np

from ._packed import near_bounds, predict_one_near_into, predict_one_packed_into

__all__ = ["Predictor", "pack_capacity", "predict_one_near_into", "predict_one_packed_into"]


def pack_capacity(pack) -> int:
    """The receptive-field capacity of a prediction pack: the length of the ``qbuf`` and
    ``cbuf`` work arrays of the pack's kernels."""
    return int(pack[0].shape[1])


class Predictor:
    """One fitted LWPR's single-sample prediction into caller-owned arrays (module doc).
    It follows the model: after further training the next call reads the rebuilt pack."""

    def __init__(self, model, near_radius: float = 0.0):
        near_radius = float(near_radius)
        if not (np.isfinite(near_radius) and near_radius >= 0):
            raise ValueError(f"near_radius must be finite and >= 0, got {near_radius}")
        self.model, self.near_radius = model, near_radius
        self._work = None  # (xn, tmp, qbuf, cbuf)
        self._near = None  # (pack's P, sdmax, anchor, cand, ncand)

    @property
    def available(self) -> bool:
        """True when the model has a prediction pack (fitted, diagonal metric)."""
        return self.model.prediction_pack() is not None

    def predict_into(self, x, y, conf) -> bool:
        """Writes the prediction at the raw input ``x`` (float64, n_features) into ``y`` and
        its confidence bound into ``conf`` (float64, n_outputs each); True if it did. False,
        with ``y`` and ``conf`` unspecified, when there is no pack (:attr:`available`), the
        sizes do not match, or ``x`` is not finite: the caller then uses ``predict_one``,
        which also raises the error a bad ``x`` deserves."""
        pack = self.model.prediction_pack()
        if pack is None or x.shape[0] != pack[3].shape[0] or y.shape[0] != pack[2].shape[0] \
                or conf.shape[0] != y.shape[0]:
            return False
        xn, tmp, qbuf, cbuf = self._buffers(pack)
        if self.near_radius > 0:
            P, sdmax, anchor, cand, ncand = self._near_arrays(pack)
            ok = predict_one_near_into(*pack, x, y, conf, xn, tmp, qbuf, cbuf, sdmax, self.near_radius,
                                       anchor, cand, ncand)
        else:
            ok = predict_one_packed_into(*pack, x, y, conf, xn, tmp, qbuf, cbuf)
        return bool(ok)

    def _buffers(self, pack):
        n, cap = pack[3].shape[0], pack_capacity(pack)
        if self._work is None or self._work[0].shape[0] != n or self._work[2].shape[0] < cap:
            self._work = (np.zeros(n), np.zeros(n), np.zeros(cap), np.zeros(cap, dtype=np.int64))
        return self._work

    def _near_arrays(self, pack):
        """The near-set memo for the model's current pack (rebuilt, empty, after training)."""
        P, A, nrf = pack[0], pack[1], pack[2]
        if self._near is None or self._near[0] is not P:
            sdmax = np.zeros(P.shape[:2])
            near_bounds(A, nrf, sdmax)
            self._near = (P, sdmax, np.zeros(A.shape[2] + 1), np.zeros(P.shape[:2], dtype=np.int64),
                          np.zeros(P.shape[0], dtype=np.int64))
        return self._near
