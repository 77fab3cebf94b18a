"""The station: one measured robot for training, test and inspection.

``make_station(builder, scene_config, sensing_config)`` adds to ``builder`` one ``Diagram``
named "station" holding the plant (arm, gripper with its pad springs, held object), the
sensing model (drake_tactile/sensing.py, with its noise) and the external-force input,
and returns a :class:`Station`: handles plus the station's named ports. Everything that
runs the robot (PID data collection, every strategy's test diagram, the scene inspection,
the map checks, the benchmarks) builds it here, so a learned map sees at test exactly the
kind of signal it was trained on.

Ports (n = 3 arm joints; timing conventions in drake_tactile/sensing.py):

=============================  ====  ==========================================================
``arm.actuation``              in 3  joint torques [N m]
``object.external_force``      in 3  world-frame force on the held body's centre [N]; unconnected = 0
``arm.position_measured``      3     q^ [rad], now
``arm.velocity_measured``      3     v^ [rad/s], now
``arm.state_measured``         6     [q^, v^] (what a feedback controller reads)
``arm.acceleration_measured``  3     a^ of the step just completed [rad/s^2]
``arm.sample``                 9     [q^, v^, a^] of the step just completed
``arm.torque_measured``        3     the torque applied during that step, as the torque sensors read it
``tactile.s``                  5     pad readings s = q_pad - rest (+ sensor errors) [m]
``arm.torque_applied``        3     ground truth: the torque applied during the step just completed
``plant.state``                      ground truth: the plant's full state [q; v]
``object.mass``                1     ground truth: the object's mass
``object.shift``               1     ground truth: where its moving weight is, in [0, 1] (0 for an object without one)
``query_object``                     the scene graph's query port (visualisers)
=============================  ====  ==========================================================

Ground truth goes to loggers, metrics and the oracle only.

A batch of trials stepped together (drake_tactile/rig.py) uses :func:`make_stations`: one
station diagram around one plant holding K copies of the robot and object
(:func:`~drake_tactile.scene.build_scenes`), each copy with its own sensing, and a
:class:`Station` view per copy whose ports are the ones above under ``trial<k>/``
(``query_object`` is shared). Copy k's ``plant.state`` is its part of the plant's state in a
single station's layout (indexed by :attr:`Station.state_scene`'s joints).

A trial starts with :meth:`Station.reset` (the station's part of the context to its
defaults, the object's mass, pads and object settled in the hand of the still arm, the
sensors latched there and their noise seeded); during a trial the mass (and a moving
weight's shift) changes only through :meth:`Station.set_object_context` (between simulator
steps: Drake lets no event change a parameter).
"""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import ConstantVectorSource, PassThrough

from drake_tactile.config import SceneConfig, SensingConfig
from drake_tactile.pid import hold_torque
from drake_tactile.scene import (Scene, build_scenes, copy_state_indices, inertia_parameter_groups, set_object_context,
                                 set_objects_context, settled_state)
from drake_tactile.sensing import SensingBlocks, SensingParams, add_sensing, pad_selector, resolve_sensing
from drake_tactile.systems.external_force import ExternalForceOnBody

INPUTS = ("arm.actuation", "object.external_force")
OUTPUTS = ("arm.position_measured", "arm.velocity_measured", "arm.state_measured", "arm.acceleration_measured",
           "arm.sample", "arm.torque_measured", "tactile.s", "arm.torque_applied", "plant.state", "object.mass",
           "object.shift",
           "query_object")


@dataclass
class Station:
    """Handles of a built station (:func:`make_station`)."""

    system: Diagram
    """The station diagram (a subsystem of the caller's builder)."""
    scene: Scene
    """The plant's handles (bodies, joints, pads); the plant lives inside ``system``."""
    sensing: SensingParams
    blocks: SensingBlocks
    mass_source: ConstantVectorSource
    shift_source: ConstantVectorSource
    prefix: str = ""
    """This copy's port prefix: ``""`` for a single station, ``trial<k>/`` in a batch."""
    state_scene: Scene | None = None
    """The scene whose joints index this copy's ``plant.state`` (copy 0's; None: ``scene``)."""
    copies: int = 1
    """How many copies share the plant."""

    def __post_init__(self):
        if self.state_scene is None:
            self.state_scene = self.scene

    @property
    def plant(self):
        return self.scene.plant

    @property
    def num_positions(self) -> int:
        """The positions of this copy's ``plant.state`` (a single station's plant's)."""
        return self.plant.num_positions() // self.copies

    @functools.cached_property
    def state_indices(self) -> np.ndarray:
        """Where this copy's state (a single station's layout) sits in the plant's state."""
        return copy_state_indices(self.scene, self.state_scene)

    @property
    def time_step(self) -> float:
        return self.scene.config.time_step

    @property
    def n_joints(self) -> int:
        return len(self.scene.arm_joints)

    def GetInputPort(self, name: str) -> InputPort:
        return self.system.GetInputPort(self.prefix + name)

    def GetOutputPort(self, name: str) -> OutputPort:
        return self.system.GetOutputPort(name if name in SHARED_OUTPUTS else self.prefix + name)

    def plant_context(self, root_context: Context) -> Context:
        return self.scene.plant.GetMyMutableContextFromRoot(root_context)

    def set_object_mass(self, root_context: Context, mass: float) -> float:
        """:meth:`set_object_context` at shift 0."""
        return self.set_object_context(root_context, mass, 0.0)

    def set_object_context(self, root_context: Context, mass: float, shift: float = 0.0) -> float:
        """Sets the object's mass (and a moving weight's shift) in the plant and on
        ``object.mass`` / ``object.shift`` (the scene's floor and split,
        :func:`~drake_tactile.scene.set_object_context`); returns the mass set."""
        m = set_object_context(self.scene, self.plant_context(root_context), mass, shift)
        self._set_truth(root_context, m, shift)
        return m

    def _set_truth(self, root_context: Context, mass: float, shift: float) -> None:
        """The ground-truth ports ``object.mass`` / ``object.shift`` to what the plant holds."""
        self.mass_source.get_mutable_source_value(
            self.mass_source.GetMyMutableContextFromRoot(root_context)).SetAtIndex(0, mass)
        if shift != 0.0 or self.scene.distribution is not None:
            self.shift_source.get_mutable_source_value(
                self.shift_source.GetMyMutableContextFromRoot(root_context)).SetAtIndex(0, float(shift))

    @functools.cached_property
    def _inertia_groups(self) -> dict:
        return inertia_parameter_groups(self.plant, self.scene.object_bodies)

    def reset(self, root_context: Context, q0, mass: float, seed: int, shift: float = 0.0,
              hinge_offset: float = 0.0, defaults: bool = True) -> np.ndarray:
        """Starts a trial (module docstring): the station's context to its defaults at the
        root's time (``defaults``; a batch resets the shared station once, then each copy with
        ``defaults=False``), the object at ``mass``, the arm at rest at ``q0`` with pads and
        object settled, the sensors latched at that state with the holding torque and seeded
        from ``seed``; a swinging object's hinge ``hinge_offset`` [rad] from where it settled.
        Returns the torque that holds the arm against gravity there."""
        if defaults:
            self.system.SetDefaultContext(self.system.GetMyMutableContextFromRoot(root_context))
        m = self.set_object_context(root_context, mass, shift)
        plant_context = self.plant_context(root_context)
        x = settled_state(self.scene.config, q0, m, shift=shift)
        if hinge_offset != 0.0:  # the bar released away from hanging, at rest
            if self.scene.hinge is None:
                raise ValueError("a hinge offset needs an object with a hinge")
            x = x.copy()
            x[self.state_scene.hinge.position_start()] += hinge_offset
        if self.copies == 1:
            self.scene.plant.SetPositionsAndVelocities(plant_context, x)
        else:
            x_all = self.scene.plant.GetPositionsAndVelocities(plant_context)
            x_all[self.state_indices] = x
            self.scene.plant.SetPositionsAndVelocities(plant_context, x_all)
        tau_hold = hold_torque(self.scene, plant_context)
        self.blocks.reset(root_context, lambda s: s.GetMyMutableContextFromRoot(root_context), q0, tau_hold, seed)
        return tau_hold


def set_object_contexts(stations: list, root_context: Context, masses, shifts) -> list:
    """:meth:`Station.set_object_context` for every copy of a batched station at once (the
    plant's parameters with one notification: :func:`~drake_tactile.scene.set_objects_context`).
    Returns the masses set."""
    plant_context = stations[0].plant.GetMyMutableContextFromRoot(root_context)
    out = set_objects_context([st.scene for st in stations], plant_context, masses, shifts,
                              [st._inertia_groups for st in stations])
    for station, total, shift in zip(stations, out, shifts):
        station._set_truth(root_context, total, shift)
    return out


@contextlib.contextmanager
def lane_names(builder, prefix: str):
    """Within the block, the systems added to ``builder`` get ``prefix`` before their names
    (a batched rig's lane k: ``trial<k>/``), so K lanes' systems of one name coexist."""
    first = len(builder.GetSystems())
    yield
    if prefix:
        for system in builder.GetSystems()[first:]:
            system.set_name(prefix + system.get_name())


def make_station(builder: DiagramBuilder, scene_config: SceneConfig | None = None,
                 sensing_config: SensingConfig | None = None, name: str = "station") -> Station:
    """Builds the station (module docstring) and adds it to ``builder``."""
    return make_stations(builder, scene_config, sensing_config, 1, name)[0]


def make_stations(builder: DiagramBuilder, scene_config: SceneConfig | None = None,
                  sensing_config: SensingConfig | None = None, copies: int = 1,
                  name: str = "station") -> list[Station]:
    """One station diagram with ``copies`` copies of the robot in one plant (module
    docstring), added to ``builder``; one :class:`Station` view per copy."""
    scene_config = scene_config or SceneConfig()
    params = resolve_sensing(sensing_config or SensingConfig())
    inner = DiagramBuilder()
    scenes = build_scenes(inner, scene_config, copies)
    plant = scenes[0].plant
    n = len(scenes[0].arm_joints)
    push = inner.AddNamedSystem("external_force", ExternalForceOnBody([s.object_bodies[0] for s in scenes]))
    inner.Connect(push.output_port, plant.get_applied_spatial_force_input_port())
    parts = []
    for k, scene in enumerate(scenes):
        prefix = "" if copies == 1 else f"trial{k}/"
        with lane_names(inner, prefix):
            actuation = inner.AddNamedSystem("actuation", PassThrough(n))
            inner.Connect(actuation.get_output_port(), plant.get_actuation_input_port(scene.arm))
            pads = inner.AddNamedSystem("pad_positions", pad_selector(
                plant.get_state_output_port(scene.gripper).size(), scene.pad_state_indices()))
            inner.Connect(plant.get_state_output_port(scene.gripper), pads.get_input_port())
            blocks = add_sensing(
                inner, params, time_step=scene_config.time_step, n_joints=n,
                arm_state=plant.get_state_output_port(scene.arm),
                arm_acceleration=plant.get_generalized_acceleration_output_port(scene.arm),
                applied_torque=actuation.get_output_port(), pad_positions=pads.get_output_port(),
                pad_rest=scene.pad_rest)
            mass_source = inner.AddNamedSystem("true_mass", ConstantVectorSource([scene_config.initial_mass]))
            shift_source = inner.AddNamedSystem("true_shift", ConstantVectorSource([0.0]))
            if copies == 1:
                state = plant.get_state_output_port()
            else:
                select = inner.AddNamedSystem("copy_state", pad_selector(
                    plant.num_multibody_states(), copy_state_indices(scene, scenes[0])))
                inner.Connect(plant.get_state_output_port(), select.get_input_port())
                state = select.get_output_port()

        inner.ExportInput(actuation.get_input_port(), prefix + "arm.actuation")
        inner.ExportInput(push.force_ports[k], prefix + "object.external_force")
        for port_name, port in blocks.outputs.items():
            inner.ExportOutput(port, prefix + port_name)
        inner.ExportOutput(blocks.torque_latch.get_output_port(), prefix + "arm.torque_applied")
        inner.ExportOutput(state, prefix + "plant.state")
        inner.ExportOutput(mass_source.get_output_port(), prefix + "object.mass")
        inner.ExportOutput(shift_source.get_output_port(), prefix + "object.shift")
        parts.append((scene, blocks, mass_source, shift_source, prefix))
    inner.ExportOutput(scenes[0].scene_graph.get_query_output_port(), "query_object")
    system = inner.Build()
    system.set_name(name)
    builder.AddSystem(system)
    return [Station(system, scene, params, blocks, mass_source, shift_source, prefix, scenes[0], copies)
            for scene, blocks, mass_source, shift_source, prefix in parts]


SHARED_OUTPUTS = ("query_object",)
"""Outputs of a batched station that all copies share (no ``trial<k>/`` prefix)."""

__all__ = ["INPUTS", "OUTPUTS", "SHARED_OUTPUTS", "Station", "lane_names", "make_station", "make_stations",
           "set_object_contexts"]
