"""The scene report's physical checks, with the issue's thresholds.

The default run uses a short motion and three masses; the full report (what
``experiments/inspect_scene.py`` prints) runs with ``-m slow``.
"""

import pytest

from drake_tactile.config import SceneConfig
from drake_tactile.inspection import InspectionConfig, inspect_scene

QUICK = InspectionConfig(
    cycles=1,
    masses=[0.005, 0.03, 0.06],
    static_poses=[[0.0, 0.35, 1.5], [-0.5, 0.8, 0.9]],
    test_accelerations=[[0, 0, 0], [20, 0, 0], [0, -20, 0], [0, 0, 20]],
    step_cost_repeats=1,
    step_cost_steps=200,
)


def _check(result):
    assert result["motion_peak_hand_acc_mps2"] > 5.0  # a fast motion: several m/s^2
    assert result["grip_max_displacement_m"] <= 5e-3
    assert result["sensor_linearity_r2_min"] >= 0.999
    assert result["static_force_balance_rel_err"] <= 0.02
    assert result["step_cost_us"] > 0
    if result["task"] == "dumbbell":
        assert result["hinge_swing_rad"] > 0.2


@pytest.mark.parametrize("task", ["ball", "dumbbell"])
def test_physics_checks_quick(task):
    _check(inspect_scene(SceneConfig(task=task), QUICK))


@pytest.mark.slow
@pytest.mark.parametrize("task", ["ball", "dumbbell"])
def test_physics_checks_full(task):
    _check(inspect_scene(SceneConfig(task=task)))
