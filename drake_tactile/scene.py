"""The one place that builds the plant and scene graph.

``build_scene(builder, config)`` adds to a ``DiagramBuilder``: the LWR-III-like arm
(models/sdf/lwr3.sdf, three torque-actuated joints), the five-pad tactile gripper welded
to its flange (models/sdf/tactile_gripper.sdf) and the held object (ball.sdf or
dumbbell.sdf), and returns a :class:`Scene` of named handles.

Physics choices (measured on Drake 1.51, see shared DESIGN.md):

* ``config.plant`` (a ``MultibodyPlantConfig``): discrete SAP plant at 1 ms, point
  contact, ``sap_near_rigid_threshold`` = 0 (the default 1.0 softens contact for light
  objects), output ports not sampled (so the state port at t_k reports x_k to every
  discrete update at t_k);
* frictionless pad-object contact, so the load goes into the pads' normal forces and the
  readings are linear in mass;
* each pad's spring is its joint actuator run as a PD controller (implicit in SAP, stable
  when stiff); the desired pad positions (the springs' rest positions) are pushed past the
  object's surface so every pad is preloaded;
* the object is held by an orientation-locked, translation-free mount: three passive
  prismatic joints (x, y, z of the grasp frame) between the gripper and the object. A
  frictionless cage transmits no torque to a sphere, so a free ball would spin without
  bound under the dumbbell's hinge torques; the mount keeps the object's orientation that
  of the hand while leaving its translation to the pads alone (the pads carry all of the
  object's force; the mount carries only torque). For the ball this adds the sphere's tiny
  rotational inertia (1e-5 of a kg m^2 scale) to the hand, as a ball gripped with friction
  would. The mount's joint coordinates are the object's displacement from the grasp centre.

Mass: ``set_object_mass`` is the only place a parameter changes; a mass below
``config.mass_floor`` (1e-6 by default; zero is singular) is raised to it.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    RigidBody,
    SpatialInertia,
    UnitInertia,
)
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_tactile.config import SceneConfig, dump_config
from drake_tactile.tasks import Distribution, task_spec

MODELS_DIR = Path(__file__).resolve().parent.parent / "models" / "sdf"
"""Where the SDF models live (``package://drake_tactile/...``)."""

ARM_JOINTS = ("lwr_joint_1", "lwr_joint_2", "lwr_joint_4")
"""The three active joints: base yaw, shoulder pitch, elbow pitch."""
PAD_NAMES = ("pad_palm", "pad_finger_1", "pad_finger_2", "pad_finger_3", "pad_finger_4")
MOUNT_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
GRASP_FRAME = "grasp_center"

def model_url(filename: str) -> str:
    """``package://drake_tactile/<filename>``, after checking that the file exists."""
    path = MODELS_DIR / filename
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    return f"package://drake_tactile/{filename}"


def _model_text(path: Path) -> str:
    """The SDF file's text, parsed from memory: the models reference no other file, and
    ``Parser.AddModels`` of a file or URL costs ~65 ms a call (measured on Drake 1.51 and
    1.58) against ~3 ms for the same text, and every rig builds a scene."""
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    return path.read_text()


def plant_config(config: SceneConfig) -> MultibodyPlantConfig:
    """``config.plant``, checked: the settings that keep the pads linear in mass (module
    docstring). With sampled output ports (Drake's default) a system that reads the state
    port in its discrete update at t_k already sees x_{k+1} (measured on 1.51.1), so a
    latched measurement would pair the wrong states."""
    p = config.plant
    if not (p.time_step > 0):
        raise ValueError(f"scene.plant.time_step must be > 0 (a discrete plant), got {p.time_step}")
    if p.use_sampled_output_ports:
        raise ValueError("scene.plant.use_sampled_output_ports must be false (the sensors latch x_k at t_k)")
    return p


@dataclass
class Scene:
    """Handles into the plant built by :func:`build_scene`."""

    config: SceneConfig
    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ModelInstanceIndex
    gripper: ModelInstanceIndex
    object: ModelInstanceIndex
    arm_joints: list[RevoluteJoint]
    pad_joints: list[PrismaticJoint]
    mount_joints: list[PrismaticJoint]
    object_bodies: list[RigidBody]
    """Bodies that carry the context mass: (ball,) or (held_ball, swing_ball)."""
    hinge: RevoluteJoint | None
    ee_body: RigidBody
    """The arm's end-effector link (the flange link the gripper is welded to)."""
    pad_rest: np.ndarray
    """Each pad's spring rest position (the PD target) [m]; reading s = q_pad - pad_rest."""
    pad_axes_G: np.ndarray
    """Unit pushing direction of each pad in the grasp frame G, rows (5, 3)."""
    distribution: Distribution | None = None
    """The task's moving mass distribution (:class:`~drake_tactile.tasks.Distribution`), or None."""

    @property
    def task(self) -> str:
        return self.config.task

    @functools.cached_property
    def grasp_frame(self):
        """The grasp frame G (looked up once: a frame lookup by name costs microseconds and
        the estimators ask for it every step)."""
        return self.plant.GetFrameByName(GRASP_FRAME, self.gripper)

    def pad_positions(self, plant_context: Context) -> np.ndarray:
        return np.array([j.get_translation(plant_context) for j in self.pad_joints])

    def object_displacement(self, plant_context: Context) -> np.ndarray:
        """The held object's displacement from the grasp centre, in the grasp frame [m]."""
        return np.array([j.get_translation(plant_context) for j in self.mount_joints])

    def pad_state_indices(self) -> np.ndarray:
        """Indices of the pads' positions in the gripper instance's state vector."""
        return np.array([j.position_start() for j in self.pad_joints]) - self.plant.GetJointByName(
            PAD_NAMES[0] + "_joint", self.gripper
        ).position_start()


def _add_object_mount(plant: MultibodyPlant, gripper, obj, held_body: RigidBody) -> list[PrismaticJoint]:
    """Three passive prismatic joints grasp frame -> x -> y -> z -> the held body."""
    parent = plant.GetFrameByName(GRASP_FRAME, gripper)
    joints = []
    axes = list(MOUNT_AXES.items())
    for i, (name, axis) in enumerate(axes):
        if i < len(axes) - 1:
            child_body = plant.AddRigidBody(f"object_mount_{name}", obj, SpatialInertia.Zero())
            child = child_body.body_frame()
        else:
            child = held_body.body_frame()
        joint = plant.AddJoint(
            PrismaticJoint(f"object_mount_{name}", parent, child, np.array(axis), damping=0.0)
        )
        joints.append(joint)
        parent = child
    return joints


COPY_SPACING_M = 3.0
"""Distance between the bases of the copies of a batched scene (:func:`build_scenes`) along
world x: the arm reaches ~1 m, so no geometry of one copy comes near another's."""


def build_scene(builder: DiagramBuilder, config: SceneConfig | None = None) -> Scene:
    """Adds the plant and scene graph to ``builder`` and returns the scene's handles.

    The pads' desired-state input is connected to a constant source holding the springs'
    rest positions (an actuator whose desired state is unconnected is silently disarmed).
    The arm's actuation input port is left for the caller to connect.
    """
    return build_scenes(builder, config, 1)[0]


def build_scenes(builder: DiagramBuilder, config: SceneConfig | None = None, copies: int = 1) -> list[Scene]:
    """:func:`build_scene` with ``copies`` copies of the robot and its object in one plant (a
    batch of trials stepped together): copy k's models are scoped ``trial<k>::`` (k >= 1; copy
    0's names are the single scene's), its base :data:`COPY_SPACING_M` k along world x, and
    collisions between copies are filtered out. Returns one :class:`Scene` per copy, all
    sharing the plant; copy 0's state indices are those of a single scene (checked), so a
    copy's state, gathered in copy 0's order (:func:`copy_state_indices`), has the single
    scene's layout."""
    config = config or SceneConfig()
    copies = int(copies)
    if copies < 1:
        raise ValueError(f"a scene needs at least one copy, got {copies}")
    spec = task_spec(config.task)
    if not (config.pad_stiffness > 0 and config.pad_damping >= 0 and config.finger_preload > 0):
        raise ValueError("pad_stiffness and finger_preload must be > 0, pad_damping >= 0")
    plant, scene_graph = AddMultibodyPlant(plant_config(config), builder)
    texts = [_model_text(MODELS_DIR / "lwr3.sdf"), _model_text(MODELS_DIR / "tactile_gripper.sdf")]
    object_file = Path(spec.object_sdf) if Path(spec.object_sdf).is_absolute() else MODELS_DIR / spec.object_sdf
    texts.append(_model_text(object_file))
    parts = []
    for k in range(copies):
        parser = Parser(plant) if k == 0 else Parser(plant, f"trial{k}")
        (arm,), (gripper,), (obj,) = (parser.AddModelsFromString(t, "sdf") for t in texts)
        base = RigidTransform() if k == 0 else RigidTransform([COPY_SPACING_M * k, 0.0, 0.0])
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("lwr_link_0", arm), base)
        plant.WeldFrames(
            plant.GetFrameByName("flange", arm), plant.GetFrameByName("gripper_palm", gripper), RigidTransform()
        )
        object_bodies = [plant.GetBodyByName(n, obj) for n in spec.object_bodies]
        mount_joints = _add_object_mount(plant, gripper, obj, object_bodies[0])
        parts.append((arm, gripper, obj, object_bodies, mount_joints))

    scenes = []
    for arm, gripper, obj, object_bodies, mount_joints in parts:
        pad_joints = [plant.GetJointByName(n + "_joint", gripper) for n in PAD_NAMES]
        # Pad pushing directions: translation_axis() is expressed in the joint frames, which
        # coincide with the pad link frames at q = 0; the parent-side frame's fixed pose in the
        # palm takes the axis into the palm frame, and the grasp frame's pose into G.
        R_PG = plant.GetFrameByName(GRASP_FRAME, gripper).GetFixedPoseInBodyFrame().rotation()
        pad_axes_G = np.array(
            [
                R_PG.inverse().multiply(
                    j.frame_on_parent().GetFixedPoseInBodyFrame().rotation().multiply(j.translation_axis()))
                for j in pad_joints
            ]
        )

        # Springs: PD actuators. Preload F_i is reached when the pad is pushed in by F_i/k_eff,
        # k_eff = springs in series of the pad (kappa) and the point contact (k_c).
        k_c = _combined_contact_stiffness(plant, scene_graph, pad_joints[0].child_body(), object_bodies[0])
        k_eff = 1.0 / (1.0 / config.pad_stiffness + 1.0 / k_c)
        preloads = np.array([2.0 * config.finger_preload] + [config.finger_preload] * 4)
        pad_rest = preloads / k_eff
        for j in pad_joints:
            actuator = plant.GetJointActuatorByName(j.name(), gripper)
            actuator.set_controller_gains(PdControllerGains(p=config.pad_stiffness, d=config.pad_damping))
        hinge = plant.GetJointByName(spec.hinge, obj) if spec.hinge is not None else None
        if config.hinge_damping != -1.0:
            if hinge is None:
                raise ValueError(f"scene.hinge_damping: the {config.task} task's object has no hinge")
            hinge.set_default_damping(config.hinge_damping)
        scenes.append(dict(arm=arm, gripper=gripper, obj=obj, object_bodies=object_bodies, mount_joints=mount_joints,
                           pad_joints=pad_joints, pad_axes_G=pad_axes_G, pad_rest=pad_rest, hinge=hinge))
    if copies > 1:
        _filter_collisions_between_copies(plant, scene_graph, [(p[0], p[1], p[2]) for p in parts])
    plant.Finalize()

    out = []
    for k, c in enumerate(scenes):
        rest = builder.AddNamedSystem(
            "pad_spring_rest" if k == 0 else f"trial{k}/pad_spring_rest",
            ConstantVectorSource(np.concatenate([c["pad_rest"], np.zeros(len(PAD_NAMES))]))
        )
        builder.Connect(rest.get_output_port(), plant.get_desired_state_input_port(c["gripper"]))
        out.append(Scene(
            config=config,
            plant=plant,
            scene_graph=scene_graph,
            arm=c["arm"],
            gripper=c["gripper"],
            object=c["obj"],
            arm_joints=[plant.GetJointByName(n, c["arm"]) for n in ARM_JOINTS],
            pad_joints=c["pad_joints"],
            mount_joints=c["mount_joints"],
            object_bodies=c["object_bodies"],
            hinge=c["hinge"],
            ee_body=plant.GetBodyByName("lwr_link_7", c["arm"]),
            pad_rest=c["pad_rest"],
            pad_axes_G=c["pad_axes_G"],
            distribution=spec.distribution,
        ))
    if copies > 1:
        _check_copy_layout(out)
    return out


def _filter_collisions_between_copies(plant: MultibodyPlant, scene_graph: SceneGraph, instances) -> None:
    """No contact between the geometries of different copies (their bases are far apart as
    well: the broad phase finds no pair between them)."""
    from pydrake.geometry import CollisionFilterDeclaration

    sets = [plant.CollectRegisteredGeometries([plant.get_body(b) for mi in group for b in plant.GetBodyIndices(mi)])
            for group in instances]
    manager = scene_graph.collision_filter_manager()
    for i in range(len(sets)):
        for j in range(i + 1, len(sets)):
            manager.Apply(CollisionFilterDeclaration().ExcludeBetween(sets[i], sets[j]))


def _joints_of(scene: Scene) -> list:
    plant = scene.plant
    return [plant.get_joint(j) for mi in (scene.arm, scene.gripper, scene.object) for j in plant.GetJointIndices(mi)]


def _check_copy_layout(scenes: list[Scene]) -> None:
    """Copy 0 of a batched plant must hold the first num_positions / num_velocities of the
    plant in a single scene's order: its joints' indices are then those of a single scene."""
    plant = scenes[0].plant
    nq, nv = plant.num_positions() // len(scenes), plant.num_velocities() // len(scenes)
    if nq * len(scenes) != plant.num_positions() or nv * len(scenes) != plant.num_velocities():
        raise RuntimeError("the copies of a batched scene do not have equal state sizes")
    if sorted(_range_q(scenes[0])) != list(range(nq)) or sorted(_range_v(scenes[0])) != list(range(nv)):
        raise RuntimeError("copy 0 of a batched plant does not occupy the plant's first state indices")


def copy_state_indices(scene: Scene, reference: Scene) -> np.ndarray:
    """For each entry of ``reference``'s (copy 0's) plant state [q; v], the index of the same
    joint coordinate of ``scene``'s copy in the plant state: ``x[idx]`` is that copy's state
    in a single scene's layout."""
    plant = scene.plant
    nq = plant.num_positions()
    by_name = {j.name(): j for j in _joints_of(scene)}
    n_ref_q, n_ref_v = len(_range_q(reference)), len(_range_v(reference))
    idx = np.empty(n_ref_q + n_ref_v, dtype=int)
    for j_ref in _joints_of(reference):
        j = by_name[j_ref.name()]
        for i in range(j_ref.num_positions()):
            idx[j_ref.position_start() + i] = j.position_start() + i
        for i in range(j_ref.num_velocities()):
            idx[n_ref_q + j_ref.velocity_start() + i] = nq + j.velocity_start() + i
    return idx


def _range_q(scene: Scene) -> list:
    return [i for j in _joints_of(scene) for i in range(j.position_start(), j.position_start() + j.num_positions())]


def _range_v(scene: Scene) -> list:
    return [i for j in _joints_of(scene) for i in range(j.velocity_start(), j.velocity_start() + j.num_velocities())]


def _combined_contact_stiffness(plant: MultibodyPlant, scene_graph: SceneGraph, body_a, body_b) -> float:
    """Point-contact stiffness between two bodies' collision geometries (in series, as Drake
    combines them), read from their proximity properties."""
    inspector = scene_graph.model_inspector()

    def stiffness(body) -> float:
        (gid,) = plant.GetCollisionGeometriesForBody(body)
        return inspector.GetProximityProperties(gid).GetProperty("material", "point_contact_stiffness")

    k_a, k_b = stiffness(body_a), stiffness(body_b)
    return k_a * k_b / (k_a + k_b)


def object_mass(scene: Scene, plant_context: Context) -> float:
    """The object's total mass in ``plant_context``."""
    return float(sum(b.get_mass(plant_context) for b in scene.object_bodies))


def set_object_mass(scene: Scene, plant_context: Context, mass: float) -> float:
    """:func:`set_object_context` at shift 0 (the object's own distribution)."""
    return set_object_context(scene, plant_context, mass, 0.0)


def set_object_context(scene: Scene, plant_context: Context, mass: float, shift: float = 0.0) -> float:
    """Sets the held object's hidden context in ``plant_context``: its total mass and, for a
    task whose mass distribution moves (``scene.distribution``), the weight's ``shift`` in
    [0, 1] (:meth:`~drake_tactile.tasks.Distribution.inertia`: the held body's mass, centre of
    mass and rotational inertia).

    The only place a parameter changes during a trial. Otherwise a dumbbell's mass is split
    equally between its balls and each ball's rotational inertia scales with its mass, and
    ``shift`` must be 0. Masses below ``scene.config.mass_floor`` are raised to it (a zero mass
    is singular in Drake). Returns the total mass actually set. A negative or non-finite mass
    or a shift outside [0, 1] raises ``ValueError``.
    """
    total, values = object_inertias(scene, mass, shift)
    for body, value in values:
        if isinstance(value, SpatialInertia):
            body.SetSpatialInertiaInBodyFrame(plant_context, value)
        else:
            body.SetMass(plant_context, value)
    return total


def object_inertias(scene: Scene, mass: float, shift: float = 0.0) -> tuple[float, list]:
    """What :func:`set_object_context` sets: (the total mass, [(body, its mass, or its
    ``SpatialInertia`` where the distribution moves)]), checked as documented there."""
    mass = float(mass)
    if not np.isfinite(mass) or mass < 0.0:
        raise ValueError(f"object mass must be finite and >= 0, got {mass!r}")
    mass = max(mass, scene.config.mass_floor)
    dist = scene.distribution
    if dist is None:
        if shift != 0.0:
            raise ValueError(f"the {scene.task} task's object has no moving mass distribution (shift {shift!r})")
        per_body = mass / len(scene.object_bodies)
        return per_body * len(scene.object_bodies), [(body, per_body) for body in scene.object_bodies]
    shift = float(shift)
    if not 0.0 <= shift <= 1.0:
        raise ValueError(f"the weight's shift must be in [0, 1], got {shift!r}")
    m, com, inertia = dist.inertia(mass, shift)
    g = inertia / m
    return m, [(scene.object_bodies[0],
                SpatialInertia(m, com, UnitInertia(g[0, 0], g[1, 1], g[2, 2], g[0, 1], g[0, 2], g[1, 2])))]


def set_objects_context(scenes: list, plant_context: Context, masses, shifts, groups=None) -> list:
    """:func:`set_object_context` for the copies of a batched plant at once: one change
    notification (``Context.get_mutable_parameters``), then each object body's spatial-inertia
    parameter group written with the values its own setters write (``SetMass`` changes the
    group's mass entry alone). A notification per body would sweep all K copies' dependents K
    times a step. ``groups``: each scene's :func:`inertia_parameter_groups` (found if None).
    Returns the total masses set."""
    if groups is None:
        groups = [inertia_parameter_groups(s.plant, s.object_bodies) for s in scenes]
    parameters = plant_context.get_mutable_parameters()
    out = []
    for scene, mass, shift, group_of in zip(scenes, masses, shifts, groups):
        total, values = object_inertias(scene, mass, shift)
        for body, value in values:
            group = parameters.get_mutable_numeric_parameter(group_of[int(body.index())])
            if isinstance(value, SpatialInertia):
                group.SetFromVector(inertia_parameter_vector(value))
            else:
                group.SetAtIndex(0, value)
        out.append(total)
    return out


def inertia_parameter_groups(plant: MultibodyPlant, bodies) -> dict:
    """{body index: the plant context's numeric parameter group holding that body's spatial
    inertia}, found by setting each body's mass in a scratch context; the group's layout is
    checked against :func:`inertia_parameter_vector` (a Drake whose layout differs raises
    ``RuntimeError``, so a caller can fall back to the bodies' own setters)."""
    ctx = plant.CreateDefaultContext()
    groups = {}
    for body in bodies:
        before = [ctx.get_numeric_parameter(i).CopyToVector() for i in range(ctx.num_numeric_parameter_groups())]
        probe = SpatialInertia(0.123, [1e-3, -2e-3, 3e-3], UnitInertia(2e-3, 3e-3, 4e-3, 1e-4, -2e-4, 3e-4))
        body.SetSpatialInertiaInBodyFrame(ctx, probe)
        changed = [i for i, b in enumerate(before) if not np.array_equal(
            ctx.get_numeric_parameter(i).CopyToVector(), b, equal_nan=True)]
        if len(changed) != 1 or not np.array_equal(ctx.get_numeric_parameter(changed[0]).CopyToVector(),
                                                   inertia_parameter_vector(probe)):
            raise RuntimeError(f"body {body.name()}'s spatial inertia is not one parameter group of the expected "
                               f"layout (groups changed: {changed})")
        groups[int(body.index())] = changed[0]
    return groups


def inertia_parameter_vector(M: SpatialInertia) -> np.ndarray:
    """A body's spatial-inertia parameter group as Drake lays it out: [mass, p_BoBcm (3),
    G_BBo moments (3), products (3)]."""
    G = M.get_unit_inertia()
    return np.concatenate([[M.get_mass()], M.get_com(), G.get_moments(), G.get_products()])


def place_object(scene: Scene, plant_context: Context) -> None:
    """Puts the object at the grasp centre at rest, each pad touching it at its preload
    penetration (a good start for :func:`settle`); a dumbbell's hinge at 0."""
    plant = scene.plant
    k_c = _combined_contact_stiffness(plant, scene.scene_graph, scene.pad_joints[0].child_body(), scene.object_bodies[0])
    preload = scene.pad_rest / (1.0 / scene.config.pad_stiffness + 1.0 / k_c)
    for joint, f in zip(scene.pad_joints, preload):
        joint.set_translation(plant_context, f / k_c)
        joint.set_translation_rate(plant_context, 0.0)
    for joint in scene.mount_joints:
        joint.set_translation(plant_context, 0.0)
        joint.set_translation_rate(plant_context, 0.0)
    if scene.hinge is not None:
        scene.hinge.set_angle(plant_context, 0.0)
        scene.hinge.set_angular_rate(plant_context, 0.0)


def hanging_hinge_angle(scene: Scene, plant_context: Context) -> float:
    """The dumbbell hinge angle at which the bar hangs along gravity, for the hand's pose
    in ``plant_context`` and the plant's gravity vector (angle 0 puts the bar along the grasp frame's +x; the hinge turns
    about the grasp frame's +y, taking +x towards -z)."""
    R_WG = scene.grasp_frame.CalcPoseInWorld(plant_context).rotation()
    d = R_WG.inverse().multiply(scene.plant.gravity_field().gravity_vector())
    return float(np.arctan2(-d[2], d[0]))


_SETTLE_RIGS: dict[str, tuple] = {}


def _settle_rig(config: SceneConfig):
    """A private scene + simulator per distinct config (built once, ~50 ms)."""
    key = dump_config(config)
    if key not in _SETTLE_RIGS:
        builder = DiagramBuilder()
        scene = build_scene(builder, dataclasses.replace(config))
        diagram = builder.Build()
        _SETTLE_RIGS[key] = (scene, diagram, Simulator(diagram))
    return _SETTLE_RIGS[key]


def settled_state(
    config: SceneConfig, q_arm, mass: float, *, tol: float = 1e-6, gravity_W=None, shift: float = 0.0
) -> np.ndarray:
    """The plant state with the arm held still at ``q_arm`` and the pads, the object (and a
    dumbbell's swinging ball) come to rest under gravity at ``mass``.

    Runs a private copy of the scene (arm joints locked) in 10 ms chunks until every speed
    is below ``tol`` (m/s, rad/s) or ``config.settle_time`` has passed. ``gravity_W``
    (default Drake's -9.81 z) replaces gravity in that private copy: g - a gives the
    quasi-static state of a hand accelerating at a (the equivalence principle).
    """
    q_arm = np.asarray(q_arm, dtype=float)
    key = (dump_config(config), q_arm.tobytes(), float(mass), float(tol),
           None if gravity_W is None else np.asarray(gravity_W, dtype=float).tobytes(), float(shift))
    x = _SETTLED.get(key)
    if x is None:
        x = _settled_state(config, q_arm, mass, tol, gravity_W, shift)
        x.flags.writeable = False
        if len(_SETTLED) >= _SETTLED_MAX:
            _SETTLED.pop(next(iter(_SETTLED)))
        _SETTLED[key] = x
    return x.copy()


_SETTLED: dict = {}
_SETTLED_MAX = 512
"""Settled states by (config, pose, mass, tol, gravity): a settle is deterministic, and every
trial of a (strategy, trajectory) and every strategy on it starts from the same one."""


def _settled_state(config: SceneConfig, q_arm, mass: float, tol: float, gravity_W, shift: float = 0.0) -> np.ndarray:
    scene, diagram, simulator = _settle_rig(config)
    plant = scene.plant
    default_gravity = plant.gravity_field().gravity_vector().copy()
    if gravity_W is not None:
        plant.mutable_gravity_field().set_gravity_vector(np.asarray(gravity_W, dtype=float))
    try:
        return _settle(scene, diagram, simulator, config, q_arm, mass, tol, shift)
    finally:
        plant.mutable_gravity_field().set_gravity_vector(default_gravity)


def _settle(scene, diagram, simulator, config, q_arm, mass, tol, shift=0.0):
    plant = scene.plant
    context = simulator.get_mutable_context()
    diagram.SetDefaultContext(context)
    context.SetTime(0.0)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_object_context(scene, plant_context, mass, shift)
    for joint, q in zip(scene.arm_joints, np.asarray(q_arm, dtype=float)):
        joint.set_angle(plant_context, q)
        joint.set_angular_rate(plant_context, 0.0)
        joint.Lock(plant_context)
    place_object(scene, plant_context)
    if scene.hinge is not None:
        scene.hinge.set_angle(plant_context, hanging_hinge_angle(scene, plant_context))
    simulator.Initialize()
    chunk = 0.01
    while context.get_time() < config.settle_time - 1e-12:
        simulator.AdvanceTo(context.get_time() + chunk)
        if np.max(np.abs(plant.GetVelocities(plant_context))) < tol:
            break
    x = plant.GetPositionsAndVelocities(plant_context).copy()
    for joint in scene.arm_joints:
        joint.Unlock(plant_context)
    x[plant.num_positions():] = np.where(np.abs(x[plant.num_positions():]) < tol, 0.0, x[plant.num_positions():])
    return x


def settle(scene: Scene, plant_context: Context, q_arm) -> np.ndarray:
    """Brings pads and object to rest before a trial: sets ``plant_context`` to the
    :func:`settled_state` of the arm at ``q_arm`` with the mass already in the context."""
    x = settled_state(scene.config, q_arm, object_mass(scene, plant_context))
    scene.plant.SetPositionsAndVelocities(plant_context, x)
    return x
