"""The paper's claim C5 on the dumbbell (slow: uses/fills the .cache).

"During the last part of the movement, tracking was better with the direct mapping" (sec.
7.2): over the last 2000 steps of every test line the structured direct map's hand RMSE is
below the dynamics pathway's, with the claims' own threshold (drake_tactile.claims:
direct_better_ratio), evaluated by the claims code on the trials' records. (The paper's
literal map fails C5, docs/direct_map.md; its 14-input map is left out
here to keep the suite short.) The maps are the defaults' but for the structured map's
contexts: 4 of the 12 unlabelled ones (0.005, 0.02, 0.04, 0.06 kg), as in tests/test_moving_slow.py
(its learned part is the arm's own dynamics; the object enters through the pads).
"""

import pytest

from drake_tactile.claims import THRESHOLDS, evaluate_claims
from drake_tactile.config import ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.pool import Pool
from drake_tactile.resolve import resolve
from drake_tactile.experiment import run_combo, combos

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def dumbbell_records(tmp_path_factory):
    # The suite's longest fixture: its recordings and trials on a pool of two workers, which
    # use a core whenever the other test worker leaves one idle (experiment.run_experiment's
    # own stages, its traces into a scratch folder).
    cfg = ExperimentConfig(task="dumbbell", strategies=["dynamics", "direct_structured"])
    cfg.learning.direct_masses = [0.005, 0.02, 0.04, 0.06]
    cfg = resolve(cfg)
    out = tmp_path_factory.mktemp("dumbbell_c5")
    (out / "traces").mkdir()
    jobs = [(s, tr, 0) for s in cfg.strategies for tr in cfg.test_trajectories]
    with Pool(2) as pool:
        models = prepare_models(cfg, progress=False, pool=pool, evaluate=False)[0]
        records = [r for part in pool.map_unordered(run_combo, combos(jobs), cfg, models, str(out)) for r in part]
    return sorted(records, key=lambda r: (r["strategy"], r["trajectory"]))


def test_c5_holds_for_the_structured_direct_map(dumbbell_records):
    assert all(r["status"] == "ok" for r in dumbbell_records), [r["reason"] for r in dumbbell_records]
    report = evaluate_claims({"task": "dumbbell", "trials": dumbbell_records})
    c5s = next(e for e in report["claims"] if e["id"] == "C5s")
    assert c5s["verdict"] == "pass", c5s["reason"]
    ratios = c5s["measured"]["direct_structured_over_dynamics"]
    assert set(ratios) == {"0.45", "0.55", "0.65"}
    assert max(ratios.values()) < THRESHOLDS["direct_better_ratio"].value
