"""C1 and C3 under realistic sensing, on the ball's middle eight (slow: uses/fills the .cache).

Under ``sensing.model=realistic`` (quantised, noisy encoders; velocity and acceleration by
causal filtered differences; biased, noisy torque sensors; drifting pads) the learned
pathways train on the recordings prepared offline without phase lag
(``learning.<map>_input_filter_hz``) and their Kalman filters read a lag-matched observation
(``control.observation_filter_hz``), both at the realistic defaults. The claims' own
thresholds (drake_tactile.claims.THRESHOLDS) and evaluation are applied to one trial of each
strategy C1 and C3 need: both pathways' mass nMSE at or below 0.01 and hands within 1 mm,
low-gain PID at 5 mm or more, the wrong fixed mass at least 3x the worse pathway.
"""

import pytest

from drake_tactile.claims import PASS, THRESHOLDS, evaluate_claims
from drake_tactile.config import OBSERVATION_FILTER_HZ, ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.trials import run_test_trial

pytestmark = pytest.mark.slow

STRATEGIES = ["dynamics", "tactile", "fixed_mass", "pid_low_gain"]


@pytest.fixture(scope="module")
def realistic_trials():
    cfg = ExperimentConfig(task="ball", strategies=list(STRATEGIES))
    cfg.sensing.model = "realistic"
    cfg = resolve(cfg)
    models = prepare_models(cfg, progress=False, evaluate=False)[0]
    return cfg, [run_test_trial(cfg, models, s, 0.95, 0)[0] for s in STRATEGIES]


def test_realistic_defaults_are_the_lag_free_pipeline(realistic_trials):
    cfg, _ = realistic_trials
    assert cfg.control.observation_filter_hz == OBSERVATION_FILTER_HZ["realistic"] > 0
    assert cfg.learning.input_filter("torque") > 0 and cfg.learning.input_filter("sensor") > 0


@pytest.mark.parametrize("claim", ["C1", "C3"])
def test_claim_holds_under_realistic_sensing(realistic_trials, claim):
    _, records = realistic_trials
    report = evaluate_claims({"task": "ball", "split": "test", "trials": records})
    entry = next(e for e in report["claims"] if e["id"] == claim)
    assert entry["verdict"] == PASS, entry["reason"]
    by = {r["strategy"]: r for r in records}
    for s in ("dynamics", "tactile"):   # the same thresholds, read directly
        assert by[s]["mass_nmse"] <= THRESHOLDS["accurate_mass_nmse"].value
        assert by[s]["ee_tracking_rmse_m"] <= THRESHOLDS["tracks_rmse_m"].value
