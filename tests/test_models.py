"""The SDF models parse into the expected joints, actuators and masses."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_tactile.scene import MODELS_DIR, model_url


def _load(*files):
    plant = MultibodyPlant(1e-3)
    parser = Parser(plant)
    parser.package_map().Add("drake_tactile", str(MODELS_DIR))
    instances = [parser.AddModels(url=model_url(f))[0] for f in files]
    return plant, instances


def test_arm_has_three_active_revolute_joints_and_four_fixed():
    plant, (arm,) = _load("lwr3.sdf")
    plant.Finalize()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(arm)]
    kinds = {j.name(): j.type_name() for j in joints}
    assert [n for n, k in kinds.items() if k == "revolute"] == ["lwr_joint_1", "lwr_joint_2", "lwr_joint_4"]
    assert sorted(n for n, k in kinds.items() if k == "weld") == ["lwr_joint_3", "lwr_joint_5", "lwr_joint_6", "lwr_joint_7"]
    actuated = [plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices(arm)]
    assert actuated == ["lwr_joint_1", "lwr_joint_2", "lwr_joint_4"]
    # yaw about z, two pitches about y (parallel axes)
    axes = {j.name(): tuple(j.revolute_axis()) for j in joints if j.type_name() == "revolute"}
    assert axes == {"lwr_joint_1": (0, 0, 1), "lwr_joint_2": (0, 1, 0), "lwr_joint_4": (0, 1, 0)}


def test_mass_ratios_match_the_paper():
    """Largest ball 0.03 is ~1/7 of the arm and ~1/3 of the end-effector link."""
    plant, (arm, gripper) = _load("lwr3.sdf", "tactile_gripper.sdf")
    plant.Finalize()
    def mass(instance, names=None):
        return sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(instance)
                   if names is None or plant.get_body(b).name() in names)
    moving_arm = mass(arm) - plant.GetBodyByName("lwr_link_0").default_mass()  # base is bolted down
    total = moving_arm + mass(gripper)
    ee = mass(arm, {"lwr_link_4", "lwr_link_5", "lwr_link_6", "lwr_link_7"}) + mass(gripper)
    assert total / 0.03 == pytest.approx(7, abs=0.5)
    assert ee / 0.03 == pytest.approx(3, abs=0.3)


def test_gripper_has_five_prismatic_pads_spanning_3d():
    plant, (gripper,) = _load("tactile_gripper.sdf")
    plant.Finalize()
    pads = [plant.get_joint(j) for j in plant.GetJointIndices(gripper) if plant.get_joint(j).type_name() == "prismatic"]
    assert len(pads) == 5
    assert plant.num_actuators() == 5  # each pad's spring is its actuator (PD)
    axes = np.array([j.frame_on_parent().GetFixedPoseInBodyFrame().rotation().multiply(j.translation_axis()) for j in pads])
    assert np.linalg.matrix_rank(axes, tol=1e-6) == 3
    # every axis points at the grasp centre
    c = plant.GetFrameByName("grasp_center").GetFixedPoseInBodyFrame().translation()
    for j, e in zip(pads, axes):
        p = j.frame_on_parent().GetFixedPoseInBodyFrame().translation()
        to_c = (c - p) / np.linalg.norm(c - p)
        assert np.allclose(to_c, e, atol=1e-6)


def test_dumbbell_hinge_is_passive_and_balls_equal():
    plant, (db,) = _load("dumbbell.sdf")
    plant.Finalize()
    hinge = plant.GetJointByName("hinge")
    assert hinge.type_name() == "revolute" and plant.num_actuators() == 0
    held, swing = plant.GetBodyByName("held_ball"), plant.GetBodyByName("swing_ball")
    assert held.default_mass() == swing.default_mass()


def test_missing_model_file_names_its_path():
    with pytest.raises(FileNotFoundError, match="no_such_model.sdf"):
        model_url("no_such_model.sdf")
