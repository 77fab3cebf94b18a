"""scene.py: building, the mass setter, settling, and the sensors' physics at rest."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import SceneConfig
from drake_tactile.inspection import pad_forces_world, predicted_sensor_slope, r2_linear
from drake_tactile.scene import build_scene, object_mass, set_object_mass, settled_state


@pytest.fixture(scope="module", params=["ball", "dumbbell"])
def scene(request):
    return build_scene(DiagramBuilder(), SceneConfig(task=request.param))


def test_handles(scene):
    assert [j.name() for j in scene.arm_joints] == ["lwr_joint_1", "lwr_joint_2", "lwr_joint_4"]
    assert len(scene.pad_joints) == 5 and len(scene.mount_joints) == 3
    assert (scene.hinge is not None) == (scene.task == "dumbbell")
    assert scene.plant.get_actuation_input_port(scene.arm).size() == 3
    # preloads balance: sum_i F_i e_i = 0 with F = k_eff * rest
    # (to the 1e-6 rad precision of the poses in the SDF)
    assert np.allclose((scene.pad_rest[:, None] * scene.pad_axes_G).sum(axis=0), 0.0, atol=1e-6 * scene.pad_rest.max())


def test_unknown_task_names_the_valid_ones():
    with pytest.raises(ValueError, match="ball, dumbbell"):
        build_scene(DiagramBuilder(), SceneConfig(task="teapot"))


def test_mass_setter(scene):
    ctx = scene.plant.CreateDefaultContext()
    assert set_object_mass(scene, ctx, 0.02) == pytest.approx(0.02)
    assert object_mass(scene, ctx) == pytest.approx(0.02)
    # split equally between a dumbbell's balls
    assert {round(b.get_mass(ctx), 12) for b in scene.object_bodies} == {round(0.02 / len(scene.object_bodies), 12)}
    # zero is floored to the documented tiny mass
    assert set_object_mass(scene, ctx, 0.0) == pytest.approx(scene.config.mass_floor)
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="finite and >= 0"):
            set_object_mass(scene, ctx, bad)
    assert object_mass(scene, ctx) == pytest.approx(scene.config.mass_floor)  # unchanged by the bad calls


def test_settle_reaches_rest_with_object_caged(scene):
    x = settled_state(scene.config, [0.2, 0.4, 1.3], 0.06)
    ctx = scene.plant.CreateDefaultContext()
    scene.plant.SetPositionsAndVelocities(ctx, x)
    assert np.max(np.abs(x[scene.plant.num_positions():])) < 1e-2
    assert np.linalg.norm(scene.object_displacement(ctx)) < 1e-3
    # every pad still presses on the object: its spring is compressed, kappa (rest - q) > 0,
    # by at least half the preload
    pressing = scene.config.pad_stiffness * (scene.pad_rest - scene.pad_positions(ctx))
    assert np.all(pressing > 0.5 * scene.config.finger_preload)


def test_static_sensor_slope_matches_eq13(scene):
    """ds/dm at rest equals e_i^T (E^T E)^-1 g / kappa (paper eq. 12-13, derived by hand)."""
    ctx = scene.plant.CreateDefaultContext()
    q = [0.4, 0.5, 1.2]
    readings = []
    masses = np.array([0.01, 0.03, 0.05])
    for m in masses:
        scene.plant.SetPositionsAndVelocities(ctx, settled_state(scene.config, q, m))
        readings.append(scene.pad_positions(ctx) - scene.pad_rest)
    readings = np.array(readings)
    slope = (readings[-1] - readings[0]) / (masses[-1] - masses[0])
    np.testing.assert_allclose(slope, predicted_sensor_slope(scene, ctx), rtol=1e-3, atol=1e-7)
    assert r2_linear(masses, readings).min() > 0.9999


def test_static_force_balance_within_2_percent(scene):
    ctx = scene.plant.CreateDefaultContext()
    applied = set_object_mass(scene, ctx, 0.06)
    scene.plant.SetPositionsAndVelocities(ctx, settled_state(scene.config, [0.0, 0.35, 1.5], applied))
    g = scene.plant.gravity_field().gravity_vector()
    total = pad_forces_world(scene, ctx).sum(axis=0)
    assert np.linalg.norm(total + applied * g) / (applied * 9.81) < 0.02


def test_the_scene_parsed_from_memory_is_the_scene_parsed_from_its_files(scene):
    # build_scene parses the SDF text (Parser.AddModels of a file costs ~20x more): the same
    # bodies with the same inertias, joints and default state as Drake's file parser gives.
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from drake_tactile.scene import MODELS_DIR, model_url
    from drake_tactile.tasks import task_spec

    plant = MultibodyPlant(1e-3)
    parser = Parser(plant)
    parser.package_map().Add("drake_tactile", str(MODELS_DIR))
    for f in ("lwr3.sdf", "tactile_gripper.sdf", task_spec(scene.task).object_sdf):
        parser.AddModels(url=model_url(f))
    ours = scene.plant
    for i in range(1, plant.num_bodies()):  # the world body (0) has no inertia
        body = plant.get_body(type(plant.world_body().index())(i))
        mine = ours.GetBodyByName(body.name(), ours.GetModelInstanceByName(plant.GetModelInstanceName(body.model_instance())))
        a, b = body.default_spatial_inertia(), mine.default_spatial_inertia()
        assert a.get_mass() == b.get_mass() and np.array_equal(a.get_com(), b.get_com())
        assert np.array_equal(a.CalcRotationalInertia().CopyToFullMatrix3(), b.CalcRotationalInertia().CopyToFullMatrix3())
    assert {plant.get_joint(j).name() for j in plant.GetJointIndices()} <= {
        ours.get_joint(j).name() for j in ours.GetJointIndices()}


def test_settled_states_are_remembered_and_handed_out_as_copies(scene):
    q = [0.1, 0.5, 1.2]
    first = settled_state(scene.config, q, 0.02)
    first[:] = np.nan  # the caller's copy: the remembered state is not touched
    again = settled_state(scene.config, q, 0.02)
    assert np.all(np.isfinite(again))
    from drake_tactile.scene import _settled_state  # the settle itself, run afresh
    assert np.array_equal(again, _settled_state(scene.config, np.asarray(q, float), 0.02, 1e-6, None))
