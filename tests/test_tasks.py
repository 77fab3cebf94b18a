"""The task registry (drake_tactile/tasks.py): a third task, registered here alone (one
TaskSpec and its SDF), runs end to end; the two paper tasks' specs hold the paper's values."""

import json
import sys
from pathlib import Path

import pytest

from drake_tactile.paths import eight_path
from drake_tactile.tasks import TaskSpec, register_task, task_names, task_spec, unregister_task

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "experiments"))

SHELL_SDF = """<?xml version="1.0"?>
<sdf version="1.9">
<model name="shell">
  <link name="shell">
    <inertial><mass>0.03</mass>
      <inertia><ixx>1.8e-5</ixx><iyy>1.8e-5</iyy><izz>1.8e-5</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
    <visual name="v"><geometry><sphere><radius>0.03</radius></sphere></geometry></visual>
    <collision name="c"><geometry><sphere><radius>0.03</radius></sphere></geometry>
      <drake:proximity_properties>
        <drake:point_contact_stiffness>1.0e5</drake:point_contact_stiffness>
        <drake:hunt_crossley_dissipation>1.0</drake:hunt_crossley_dissipation>
        <drake:relaxation_time>0.002</drake:relaxation_time>
        <drake:mu_dynamic>0.0</drake:mu_dynamic>
        <drake:mu_static>0.0</drake:mu_static>
      </drake:proximity_properties>
    </collision>
  </link>
</model>
</sdf>
"""


@pytest.fixture
def shell_task(tmp_path):
    """A hollow ball (a thin shell's inertia, 2/3 m r^2) held like the ball and filled during
    the eight (0 -> 0.03): one TaskSpec and its SDF, nothing else."""
    sdf = tmp_path / "shell.sdf"
    sdf.write_text(SHELL_SDF)
    spec = register_task(TaskSpec(
        name="shell", summary="a hollow ball filled during the eight", object_sdf=str(sdf),
        object_bodies=("shell",),
        path=lambda name, c: eight_path(name, c, 0, task="shell"),
        trajectories=lambda c: [0.9, 1.0], validation=(0.95,), name_meaning="size scale of the big eight",
        label=lambda name: f"eight x{float(name):g}", schedule=(0.0, 0.03), m2=0.03, feedback_fraction=0.01,
        excited_copies={"torque": 0, "sensor": 0, "direct": 0, "direct_structured": 0}, positive_names=True))
    yield spec
    unregister_task("shell")


def test_a_third_task_runs_end_to_end(shell_task, tmp_path):
    import run_diagram

    from drake_tactile.strategies import strategies_for

    assert "shell" in task_names()
    assert "fixed_mass" not in strategies_for("shell") and "fixed_mass" in strategies_for("ball")
    out = tmp_path / "out"
    code = run_diagram.main(["--task", "shell", "--quick", "--set", "data.workers=1", "--out", str(out),
                             "--strategies", "pid_low_gain,dynamics,tactile,direct,direct_structured,oracle"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["task"] == "shell" and metrics["task_info"]["hinge"] is False
    assert {r["status"] for r in metrics["trials"]} == {"ok"}
    assert {r["trajectory_label"] for r in metrics["trials"]} == {"eight x1"}
    config = (out / "config.yaml").read_text()
    assert "# schedule.end = 0.03 (default)" in config and "# learning.m2 = 0.03 (default)" in config
    rmse = {r["strategy"]: r["ee_tracking_rmse_m"] for r in metrics["trials"]}
    assert rmse["oracle"] < 0.1 * rmse["pid_low_gain"]


def test_the_paper_tasks_specs():
    ball, dumbbell = task_spec("ball"), task_spec("dumbbell")
    assert (ball.schedule, ball.m2, ball.feedback_fraction) == ((0.03, 0.0), 0.03, 0.01)  # paper 6.3, 6.4
    assert (dumbbell.schedule, dumbbell.m2, dumbbell.feedback_fraction) == ((0.0, 0.06), 0.06, 0.04)
    assert ball.hinge is None and dumbbell.hinge == "hinge" and dumbbell.tail_scored
    with pytest.raises(ValueError, match="unknown task 'cube'; valid tasks: ball, dumbbell"):
        task_spec("cube")
    with pytest.raises(ValueError, match="registered already"):
        register_task(ball)
