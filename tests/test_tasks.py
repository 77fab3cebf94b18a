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
                             "--strategies", "pid_low_gain,dynamics,tactile,oracle"])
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


# ----------------------------------------------------------------------------- the moving-distribution task

MOVING = "sliding_weight"


def test_the_moving_weights_inertia_is_drakes_own_composition_along_the_schedule():
    # The held body's parameters as set_object_context leaves them in the plant's context,
    # against Drake's own spatial-inertia algebra: a solid sphere for the shell at the body's
    # origin plus a solid sphere for the weight, shifted from its centre to the origin; and
    # the plant's centre of mass of the object against the weight's place on the rod.
    import numpy as np
    from pydrake.multibody.tree import SpatialInertia
    from pydrake.systems.framework import DiagramBuilder

    from drake_tactile.config import SceneConfig
    from drake_tactile.scene import build_scene, set_object_context
    from drake_tactile.trials import shift_schedule
    from drake_tactile.config import ExperimentConfig

    spec = task_spec(MOVING)
    dist = spec.distribution
    scene = build_scene(DiagramBuilder(), SceneConfig(task=MOVING))
    plant, body = scene.plant, scene.object_bodies[0]
    ctx = plant.CreateDefaultContext()
    # the SDF's own inertia is the object at shift 0 with its default mass
    m0 = body.default_mass()
    _, c0, i0 = dist.inertia(m0, 0.0)
    np.testing.assert_allclose(body.default_rotational_inertia().CopyToFullMatrix3(), i0, rtol=1e-12)
    assert np.all(c0 == 0.0) and m0 == spec.m2
    shifts = shift_schedule(ExperimentConfig(task=MOVING), 5000)
    assert shifts[0] == 0.0 and shifts[-1] == 1.0 and np.all(np.diff(shifts) > 0)
    mass = spec.schedule[0]
    for shift in shifts[::1250]:
        set_object_context(scene, ctx, mass, shift)
        got = body.CalcSpatialInertiaInBodyFrame(ctx)
        m_w = dist.weight_fraction * mass
        c = dist.travel * shift * np.asarray(dist.axis)
        want = SpatialInertia.SolidSphereWithMass(mass - m_w, dist.shell_radius)
        want += SpatialInertia.SolidSphereWithMass(m_w, dist.weight_radius).Shift(-c)
        assert got.get_mass() == pytest.approx(want.get_mass(), rel=1e-12)
        np.testing.assert_allclose(got.get_com(), want.get_com(), atol=1e-15)
        np.testing.assert_allclose(got.CalcRotationalInertia().CopyToFullMatrix3(),
                                   want.CalcRotationalInertia().CopyToFullMatrix3(), rtol=1e-10, atol=1e-18)
        # the plant's centre of mass of the object's model instance, in the world
        X_WB = body.EvalPoseInWorld(ctx)
        p = plant.CalcCenterOfMassPositionInWorld(ctx, [scene.object])
        np.testing.assert_allclose(p, X_WB.multiply(m_w * c / mass), atol=1e-12)


def test_the_moving_task_is_named_only_by_its_taskspec_its_sdf_and_its_tests():
    # Everything else reads the TaskSpec (its Distribution): no code, tool, benchmark or model
    # file but the task's own names it.
    import re

    pattern = re.compile(rf"\b{MOVING}\b")
    allowed = {REPO / "drake_tactile" / "tasks.py", REPO / "models" / "sdf" / f"{MOVING}.sdf"}
    files = [p for folder in ("drake_tactile", "experiments", "benchmarks", "models")
             for p in (REPO / folder).rglob("*") if p.is_file() and p.suffix in (".py", ".sdf", ".xml", ".yaml")]
    naming = sorted(str(p.relative_to(REPO)) for p in files if pattern.search(p.read_text()) and p not in allowed)
    assert not naming, naming
    assert all(pattern.search(p.read_text()) for p in allowed)
    assert task_spec(MOVING).object_sdf == f"{MOVING}.sdf"
