"""Oracle feed-forward: Drake's exact inverse dynamics of the plant with the true object.

An upper bound the paper lacks. On a private copy of the scene's plant, with the arm at the
*desired* (q, v) and everything else (pads, object mount, a dumbbell's hinge) at its
*measured* state and the object at its *true* mass, it returns the arm torques that give
the desired arm acceleration when pads and object move rigidly with the hand
(their relative accelerations 0). Because pads and object are descendants of the arm
joints, the pad-object contact forces are internal to that subtree and drop out of the arm
rows, so no contact model is needed.

For the dumbbell the passive hinge's acceleration is not prescribed but solved: the
hinge row of the inverse dynamics is affine in it and must equal the hinge's own
(damping) torque, so two inverse-dynamics calls give it exactly.

tau = ID(q, v, vdot) - tau_gravity_and_force_elements + D v  (arm rows), where
``CalcInverseDynamics`` excludes gravity/force elements and joint damping (added here).

Ports: inputs ``x_desired`` (9: q_d, v_d, a_d of the 3 arm joints), ``plant_state`` (the
plant's full state [q; v]), ``mass`` (1, the true object mass) and, for an object whose mass
distribution moves, ``shift`` (1, where its weight is); output ``tau`` (3).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem, ValueProducer

from drake_tactile.config import SceneConfig
from drake_tactile.scene import build_scene, set_object_context


@dataclass
class _Scratch:
    """A plant context to compute in, and the object mass (and shift) last set in it."""

    plant_context: object
    mass: float | None = None
    shift: float = 0.0


class OracleFeedforward(LeafSystem):
    def __init__(self, scene_config: SceneConfig):
        super().__init__()
        self._scene = build_scene(DiagramBuilder(), scene_config)
        plant = self._plant = self._scene.plant
        self._ctx = plant.CreateDefaultContext()
        self._forces = MultibodyForces(plant)
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._arm_q = np.array([j.position_start() for j in self._scene.arm_joints])
        self._arm_v = np.array([j.velocity_start() for j in self._scene.arm_joints])
        self._arm_damping = np.array([j.default_damping() for j in self._scene.arm_joints])
        hinge = self._scene.hinge
        self._hinge_v = None if hinge is None else hinge.velocity_start()
        self._hinge_damping = 0.0 if hinge is None else hinge.default_damping()
        self._nq = nq
        self._arm_v_in_state = nq + self._arm_v
        self._x = np.zeros(nq + nv)   # work space of torque(): the state set in the private context
        self._vdot = np.zeros(nv)
        self._x_port = self.DeclareVectorInputPort("x_desired", 9)
        self._state_port = self.DeclareVectorInputPort("plant_state", nq + nv)
        self._mass_port = self.DeclareVectorInputPort("mass", 1)
        self._shift_port = None if self._scene.distribution is None else self.DeclareVectorInputPort("shift", 1)
        # Each context of this system has its own scratch plant context (a cache entry with
        # no prerequisites: allocated with the context, cloned with it, never recomputed),
        # as Drake's own inverse-dynamics system keeps its plant context.
        self._scratch = self.DeclareCacheEntry(
            "scratch plant context and the mass set in it",
            ValueProducer(allocate=lambda: AbstractValue.Make(_Scratch(self._plant.CreateDefaultContext())),
                          calc=lambda context, value: None),
            {self.nothing_ticket()})
        self._tau_port = self.DeclareVectorOutputPort(
            "tau",
            BasicVector(3),
            self._calc_tau,
            prerequisites_of_calc={self._x_port.ticket(), self._state_port.ticket(), self._mass_port.ticket()}
            | (set() if self._shift_port is None else {self._shift_port.ticket()}),
        )

    def _calc_tau(self, context, output):
        scratch = self._scratch.get_mutable_cache_entry_value(context).GetMutableValueOrThrow()
        shift = 0.0 if self._shift_port is None else float(self._shift_port.Eval(context)[0])
        output.SetFromVector(self._torque(scratch, self._x_port.Eval(context), self._state_port.Eval(context),
                                          float(self._mass_port.Eval(context)[0]), shift))

    def torque(self, x_desired, plant_state, mass: float, shift: float = 0.0) -> np.ndarray:
        """The oracle torque (module docstring) without going through ports (on this
        object's own scratch plant context)."""
        scratch = getattr(self, "_own", None)
        if scratch is None:
            scratch = self._own = _Scratch(self._ctx)
        return self._torque(scratch, x_desired, plant_state, mass, shift)

    def _torque(self, scratch, x_desired, plant_state, mass: float, shift: float = 0.0) -> np.ndarray:
        plant, ctx = self._plant, scratch.plant_context
        xd = np.asarray(x_desired, dtype=float)
        x = self._x
        x[:] = plant_state
        if mass != scratch.mass or shift != scratch.shift:
            set_object_context(self._scene, ctx, mass, shift)
            scratch.mass, scratch.shift = mass, shift
        x[self._arm_q] = xd[0:3]
        x[self._arm_v_in_state] = xd[3:6]
        plant.SetPositionsAndVelocities(ctx, x)
        vdot = self._vdot  # zero but for the arm's entries
        vdot[self._arm_v] = xd[6:9]
        plant.CalcForceElementsContribution(ctx, self._forces)  # gravity + force elements
        tau = plant.CalcInverseDynamics(ctx, vdot, self._forces)
        if self._hinge_v is not None:
            i = self._hinge_v
            target = -self._hinge_damping * x[self._nq + i]
            vdot[i] = 1.0
            tau_1 = plant.CalcInverseDynamics(ctx, vdot, self._forces)
            vdot[i] = 0.0
            slope = tau_1[i] - tau[i]
            a_h = (target - tau[i]) / slope
            tau = tau + a_h * (tau_1 - tau)
        return tau[self._arm_v] + self._arm_damping * xd[3:6]

    def torques(self, x_desired, plant_states, masses, shifts=None) -> np.ndarray:
        """:meth:`torque` for many samples at once (rows), the same numbers bit for bit: the
        arm's desired (q, v) and vdot are written into all rows with array operations, so
        each step only sets the mass, the state and runs the two Drake calls (e.g. the
        post-hoc oracle torque of a whole trial)."""
        scratch = getattr(self, "_own", None)
        if scratch is None:
            scratch = self._own = _Scratch(self._ctx)
        plant, ctx, forces = self._plant, scratch.plant_context, self._forces
        xd = np.asarray(x_desired, dtype=float)
        X = np.array(plant_states, dtype=float)
        masses = np.asarray(masses, dtype=float)
        n = X.shape[0]
        if xd.shape[0] != n or masses.shape[0] != n:
            raise ValueError("x_desired, plant_states and masses need the same number of rows")
        X[:, self._arm_q] = xd[:, 0:3]
        X[:, self._nq + self._arm_v] = xd[:, 3:6]
        VD = np.zeros((n, plant.num_velocities()))
        VD[:, self._arm_v] = xd[:, 6:9]
        out = np.empty((n, plant.num_velocities()))
        if not (np.all(np.isfinite(masses)) and np.all(masses >= 0.0)):
            raise ValueError(f"object masses must be finite and >= 0, got {masses}")
        # set_object_mass's arithmetic (floor, equal split), its checks done above at once.
        bodies, floor = self._scene.object_bodies, self._scene.config.mass_floor
        if shifts is not None:
            shifts = np.asarray(shifts, dtype=float)
            if shifts.shape != masses.shape:
                raise ValueError("shifts need one row for every mass")
        for k in range(n):
            mass = float(masses[k])
            if shifts is not None:
                shift = float(shifts[k])
                if mass != scratch.mass or shift != scratch.shift:
                    set_object_context(self._scene, ctx, mass, shift)
                    scratch.mass, scratch.shift = mass, shift
            elif mass != scratch.mass:
                per_body = max(mass, floor) / len(bodies)
                for body in bodies:
                    body.SetMass(ctx, per_body)
                scratch.mass = mass
            plant.SetPositionsAndVelocities(ctx, X[k])
            plant.CalcForceElementsContribution(ctx, forces)
            tau = plant.CalcInverseDynamics(ctx, VD[k], forces)
            if self._hinge_v is not None:
                i = self._hinge_v
                target = -self._hinge_damping * X[k, self._nq + i]
                vdot = VD[k].copy()
                vdot[i] = 1.0
                tau_1 = plant.CalcInverseDynamics(ctx, vdot, forces)
                slope = tau_1[i] - tau[i]
                a_h = (target - tau[i]) / slope
                tau = tau + a_h * (tau_1 - tau)
            out[k] = tau
        return out[:, self._arm_v] + self._arm_damping * xd[:, 3:6]
