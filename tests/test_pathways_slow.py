"""The ball task's estimating pathways on the full data (slow: uses/fills the .cache).

The paper's claim (Figs. 7-11): with the mass falling 0.03 -> 0, composite control with the
mass inferred from torques or from tactile sensors tracks close to exact inverse dynamics
and far better than the wrong fixed mass. The bounds are set from physics, not from our
own runs, and shared with the claims report (drake_tactile.claims.THRESHOLDS): the estimate
must be accurate (mass nMSE <= 0.01, counted from the filter's first update on, the prior
excluded) and the hand must stay within 1 mm, where a wrong mass (0.03 throughout) costs
several mm.

And the finding behind the excited training copies: with the paper's data alone
(``*_excited_copies = 0``) the torque map's d tau / d vdot is far below the mass matrix
and the dynamics pathway cannot estimate the mass (nMSE > 1: worse than no estimate).
"""

import dataclasses

import numpy as np
import pytest

from drake_tactile.claims import THRESHOLDS
from drake_tactile.config import ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.trials import run_test_trial
from drake_tactile.map_checks import inertia_identification

pytestmark = pytest.mark.slow


def _config(copies: int) -> ExperimentConfig:
    cfg = ExperimentConfig(task="ball", strategies=["dynamics", "tactile"])
    cfg.learning.torque_excited_copies = cfg.learning.sensor_excited_copies = copies
    return resolve(cfg)


@pytest.fixture(scope="module")
def default_models():
    cfg = _config(2)
    return cfg, prepare_models(cfg, progress=False, evaluate=False)[0]


@pytest.mark.parametrize("strategy", ["dynamics", "tactile"])
def test_estimated_mass_and_tracking_on_the_middle_eight(default_models, strategy):
    cfg, models = default_models
    rec, traces = run_test_trial(cfg, models, strategy, 0.95, 0)
    m_hat, m = traces["m_hat"], traces["m_true"]
    # the corrected figure: the prior m0 (m_hat[0]) is left out
    assert m_hat[0] == cfg.control.kalman.m0
    assert rec["mass_nmse"] == pytest.approx(np.mean((m_hat[1:] - m[1:]) ** 2) / np.var(m), rel=1e-9)
    assert rec["mass_nmse"] <= THRESHOLDS["accurate_mass_nmse"].value
    assert rec["mass_nmse_first2000"] <= THRESHOLDS["accurate_mass_nmse"].value
    assert rec["mass_settle_s"] is not None
    assert rec["ee_tracking_rmse_m"] <= THRESHOLDS["tracks_rmse_m"].value


def test_excited_data_identify_the_inertia(default_models):
    cfg, models = default_models
    r = inertia_identification(cfg, models.torque.reg2, 0.03, 0.95, n_points=12)
    assert np.all(np.abs(np.median(r, axis=0) - 1.0) < 0.15)


def test_paper_data_alone_fail_the_dynamics_pathway():
    cfg = dataclasses.replace(_config(0), strategies=["dynamics"])
    models = prepare_models(cfg, progress=False, evaluate=False)[0]
    r = inertia_identification(cfg, models.torque.reg2, 0.03, 0.95, n_points=12)
    assert np.all(np.median(r, axis=0) < 0.5)
    rec, _ = run_test_trial(cfg, models, "dynamics", 0.95, 0)
    assert rec["mass_nmse"] > 1.0
