"""C7 on the task whose mass distribution moves, the middle eight (slow: uses/fills the .cache).

Where a weight slides out along the held ball's rod (the object's mass held, its centre of
mass moving 6 cm: drake_tactile/tasks.py), the claims code (drake_tactile.claims: C7, C7s, with
their thresholds) is applied to one trial of every strategy the claim reads. What it finds,
and what this test holds it to:

* the tactile pathway infers the mass accurately (nMSE at or below the claims' 0.01) and yet
  tracks worse than the 10-parameter estimate by far: the pads read the object's force, not
  the moment its off-centre mass puts on the hand (drake_tactile/pad_wrench.py: their wrench
  map has rank 3);
* the structured direct map, which reads the same pads, tracks within C3's 1 mm but not 3x
  better than the single-mass pathways, so C7s fails by its ratio, as does C7 for the paper's
  direct map, which does not track at all here;
* ``inertial`` tracks within 1 mm.

Its structured map learns from 4 of the 12 unlabelled contexts (its learned part is the arm's
own dynamics; the object enters through the pads), the rest at the defaults.
"""

import pytest

from drake_tactile.claims import FAIL, THRESHOLDS, evaluate_claims
from drake_tactile.config import ExperimentConfig
from drake_tactile.models import prepare_models
from drake_tactile.resolve import resolve
from drake_tactile.tasks import task_spec
from drake_tactile.trials import run_guarded_trial

pytestmark = pytest.mark.slow

TASK = "sliding_weight"
STRATEGIES = ["dynamics", "tactile", "fused", "direct_structured", "inertial"]


@pytest.fixture(scope="module")
def records():
    cfg = ExperimentConfig(task=TASK, strategies=list(STRATEGIES), test_trajectories=[0.95], trials=1)
    cfg.learning.direct_masses = [0.005, 0.02, 0.04, 0.06]
    cfg = resolve(cfg)
    models = prepare_models(cfg, progress=False, evaluate=False)[0]
    rigs = {}
    return [run_guarded_trial(cfg, models, s, 0.95, 0, rigs) for s in STRATEGIES]


def test_c7_fails_where_touch_reads_no_moment(records):
    assert all(r["status"] == "ok" for r in records), [r["reason"] for r in records]
    metrics = {"task": TASK, "task_info": task_spec(TASK).info(), "trials": records}
    c7s = next(e for e in evaluate_claims(metrics)["claims"] if e["id"] == "C7s")
    by = {r["strategy"]: r for r in records}
    tracks = THRESHOLDS["tracks_rmse_m"].value
    ratio = THRESHOLDS["distribution_failure_ratio"].value
    last = {s: by[s]["ee_tracking_rmse_last2000_m"] for s in STRATEGIES}
    assert c7s["verdict"] == FAIL, c7s["reason"]
    assert last["direct_structured"] <= tracks and last["inertial"] <= tracks
    # the single-mass pathways are not 3x worse than the touch map: the ratio is what fails
    assert min(last[s] / last["direct_structured"] for s in ("dynamics", "tactile", "fused")) < ratio
    # the pads weigh the object right and miss its moment
    assert by["tactile"]["mass_nmse"] <= THRESHOLDS["accurate_mass_nmse"].value
    assert last["tactile"] > 5 * last["inertial"]
