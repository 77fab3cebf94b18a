"""A task's trajectories: their names, inverse kinematics and joint splines (paper 6.3).

A task's hand paths (drake_tactile/paths.py: the timing and the two path families) and
its trajectories come from its ``TaskSpec`` (drake_tactile/tasks.py); a trajectory is named by
a number (the ball's eight size scale, the dumbbell's line height).

Joint trajectory: damped-least-squares IK of the grasp frame's origin (3-D position, three
joints) on the scene's plant at every control step, elbow-bent branch, warm-started from
the previous step, to ``ik_tolerance`` (1e-9 m); then a
``PiecewisePolynomial.CubicWithContinuousSecondDerivatives`` through the solutions with
zero end velocities. In a diagram, ``TrajectorySource(traj, output_derivative_order=2)``
outputs the desired [q, v, a] (9).

A path outside the workspace (reach check, joint limits, elbow singularity or IK failure)
raises :class:`WorkspaceError` with the reason, before any simulation.
"""

from __future__ import annotations

import functools
import hashlib
import io
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from pydrake.trajectories import PiecewisePolynomial

from drake_tactile.cache import IK_DIR, Entry, EntryProblem, load_or_make
from drake_tactile.config import ExcitationConfig, SceneConfig, TrajectoryConfig, dump_config
from drake_tactile.paths import HandPath
from drake_tactile.tasks import task_spec


class WorkspaceError(ValueError):
    """A desired path the arm cannot follow (outside the reach, a singularity, joint limits)."""


def trajectory_names(task: str, config: TrajectoryConfig | None = None) -> list[float]:
    """The task's test trajectories (the paper's three: sizes or heights)."""
    return list(task_spec(task).trajectories(config or TrajectoryConfig()))


def training_trajectories(task: str, config: TrajectoryConfig | None = None) -> list[float]:
    """The two extremal test trajectories, used for training (paper 6.3)."""
    names = sorted(trajectory_names(task, config))
    return [names[0], names[-1]]


def validation_trajectories(task: str, config: TrajectoryConfig | None = None) -> list[float]:
    """The task's default validation trajectories (its ``TaskSpec.validation``: neither
    training nor test; defaults chosen from experiment results are tuned on them, never on
    the test set); a ``ValueError`` if ``config`` makes one of them a test trajectory."""
    names = list(task_spec(task).validation)
    clash = sorted(set(names) & set(trajectory_names(task, config)))
    if clash:
        raise ValueError(f"the default {task} validation trajectories {clash} are test trajectories of this "
                         f"config; set ExperimentConfig.validation_trajectories")
    return names


def parse_trajectory(task: str, spec, config: TrajectoryConfig | None = None) -> float:
    """A trajectory spec (a number, or one of the task's aliases, e.g. small/medium/big) as
    its number (the ball's size scale, the dumbbell's line height [m], ...)."""
    t = task_spec(task)
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key in t.aliases:
            return float(t.aliases[key])
        try:
            spec = float(key)
        except ValueError:
            valid = ", ".join(f"{k} ({v})" for k, v in t.aliases.items())
            raise ValueError(
                f"unknown {task} trajectory {spec!r}; valid: {valid}{', or' if valid else ''} any"
                f"{' positive' if t.positive_names else ''} number (the {t.name_meaning})"
            ) from None
    value = float(spec)
    if not np.isfinite(value) or (t.positive_names and value <= 0):
        raise ValueError(f"invalid {task} trajectory {spec!r}: the {t.name_meaning} must be finite"
                         + (" and > 0" if t.positive_names else ""))
    return value


def trajectory_label(task: str, name: float) -> str:
    """A trajectory's name for people (its task's ``TaskSpec.label``): ``eight x0.95`` (the
    ball's figure-8 at that size scale), ``line z=0.55 m`` (the dumbbell's swing line)."""
    return task_spec(task).label(name)


def hand_path(task: str, name, config: TrajectoryConfig | None = None) -> HandPath:
    """The desired hand path of ``task``'s trajectory ``name`` (its ``TaskSpec.path``)."""
    config = config or TrajectoryConfig()
    return task_spec(task).path(parse_trajectory(task, name, config), config)


# --------------------------------------------------------------------------- IK


@dataclass
class ArmKinematics:
    """A plant (from :func:`drake_tactile.scene.build_scene`) for the IK of the grasp frame."""

    plant: object
    context: object
    arm_joints: list
    grasp_frame: object
    shoulder: np.ndarray
    """Shoulder (pitch axis) position in world [m]."""
    upper_arm: float
    """L1: shoulder to elbow [m]."""
    forearm: float
    """L2: elbow to grasp centre [m]."""
    q_lower: np.ndarray
    q_upper: np.ndarray

    def position(self, q) -> np.ndarray:
        for joint, qi in zip(self.arm_joints, q):
            joint.set_angle(self.context, qi)
        return self.grasp_frame.CalcPoseInWorld(self.context).translation().copy()

    def jacobian(self, q) -> np.ndarray:
        self.position(q)
        J = self.plant.CalcJacobianTranslationalVelocity(
            self.context, JacobianWrtVariable.kQDot, self.grasp_frame, np.zeros(3),
            self.plant.world_frame(), self.plant.world_frame(),
        )
        return J[:, [j.position_start() for j in self.arm_joints]]


@functools.lru_cache(maxsize=4)
def _kinematics_cached(scene_yaml: str, task: str) -> ArmKinematics:
    from drake_tactile.scene import build_scene

    builder = DiagramBuilder()
    scene = build_scene(builder, SceneConfig(task=task))
    plant = scene.plant
    context = plant.CreateDefaultContext()
    shoulder = scene.arm_joints[1].frame_on_parent().CalcPoseInWorld(context).translation().copy()
    elbow = scene.arm_joints[2].frame_on_parent().CalcPoseInWorld(context).translation().copy()
    grasp = scene.grasp_frame.CalcPoseInWorld(context).translation().copy()
    return ArmKinematics(
        plant=plant,
        context=context,
        arm_joints=scene.arm_joints,
        grasp_frame=scene.grasp_frame,
        shoulder=shoulder,
        upper_arm=float(np.linalg.norm(elbow - shoulder)),
        forearm=float(np.linalg.norm(grasp - elbow)),
        q_lower=np.array([j.position_lower_limits()[0] for j in scene.arm_joints]),
        q_upper=np.array([j.position_upper_limits()[0] for j in scene.arm_joints]),
    )


def arm_kinematics(task: str = "ball") -> ArmKinematics:
    """The (cached) IK plant; its kinematics do not depend on the held object."""
    task_spec(task)
    return _kinematics_cached(dump_config(SceneConfig(task=task)), task)


def check_reach(path: HandPath, kin: ArmKinematics, config: TrajectoryConfig) -> None:
    """Raises :class:`WorkspaceError` if a path point is outside the arm's reach."""
    r = np.linalg.norm(path.p - kin.shoulder, axis=1)
    r_min = abs(kin.upper_arm - kin.forearm) + config.reach_margin
    r_max = kin.upper_arm + kin.forearm - config.reach_margin
    bad = np.flatnonzero((r < r_min) | (r > r_max))
    if bad.size:
        k = int(bad[np.argmax(np.abs(r[bad] - 0.5 * (r_min + r_max)))])
        raise WorkspaceError(
            f"{path.task} trajectory {path.name}: the hand point {np.round(path.p[k], 4).tolist()} "
            f"(step {k}) is {r[k]:.3f} m from the shoulder, outside the reachable shell "
            f"[{r_min:.3f}, {r_max:.3f}] m (upper arm {kin.upper_arm:.3f} m, forearm {kin.forearm:.3f} m, "
            f"margin {config.reach_margin} m); {bad.size} of {r.size} points are out of reach"
        )


def solve_ik(kin: ArmKinematics, p_desired: np.ndarray, q_guess, config: TrajectoryConfig):
    """Damped least squares for each row of ``p_desired``, warm-started along the path.

    Returns (q (N, 3), error (N,) [m], iterations (N,)). Raises WorkspaceError when a point
    is not reached to 1e-6 m, leaves the joint limits or comes near the straight elbow.
    """
    q = np.asarray(q_guess, dtype=float).copy()
    lam2 = config.ik_damping
    out = np.empty((len(p_desired), 3))
    err = np.empty(len(p_desired))
    iters = np.empty(len(p_desired), dtype=int)
    for k, target in enumerate(p_desired):
        e = target - kin.position(q)
        n_it = 0
        while np.linalg.norm(e) > config.ik_tolerance and n_it < config.ik_max_iterations:
            J = kin.jacobian(q)
            q = q + J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(3), e)
            e = target - kin.position(q)
            n_it += 1
        out[k], err[k], iters[k] = q, np.linalg.norm(e), n_it
        if err[k] > 1e-6:
            raise WorkspaceError(f"IK failed at step {k}: hand error {err[k]:.2e} m > 1e-6 m at {target.tolist()}")
        if np.any(q < kin.q_lower) or np.any(q > kin.q_upper):
            raise WorkspaceError(f"IK at step {k} leaves the joint limits: q = {q.tolist()}")
        if abs(q[2]) < config.min_elbow_angle or q[2] < 0:
            raise WorkspaceError(
                f"IK at step {k}: the elbow ({q[2]:.3f} rad) left the elbow-bent branch or nears the "
                f"straight-arm singularity (|q_elbow| >= {config.min_elbow_angle} required)"
            )
    return out, err, iters


@dataclass
class JointTrajectory:
    """The joint-space trajectory of one task trajectory."""

    path: HandPath
    q: np.ndarray
    """(N+1, 3) IK solutions at every step."""
    ik_error: np.ndarray
    """(N+1,) hand position error of each IK solution [m]."""
    traj: PiecewisePolynomial
    """Cubic spline of q with continuous second derivatives, zero end velocities."""
    excitation_copy: int = 0
    """0: the task's trajectory; r >= 1: its r-th excited copy (:func:`excited_trajectory`)."""

    @property
    def duration(self) -> float:
        return float(self.path.t[-1])

    @property
    def n_steps(self) -> int:
        return len(self.path.t) - 1

    def q0(self) -> np.ndarray:
        return self.q[0].copy()

    def desired(self, t) -> np.ndarray:
        """[q, v, a] (9) of the spline at time t."""
        return np.concatenate([self.traj.value(t).ravel(), self.traj.EvalDerivative(t, 1).ravel(),
                               self.traj.EvalDerivative(t, 2).ravel()])


IK_FORMAT_VERSION = 1


def ik_entry(task: str, path: HandPath, config: TrajectoryConfig) -> Entry:
    """The cache entry of the IK solution along ``path``, keyed by what makes it: the hand
    points, the IK's settings (``config``), the task's scene and the arm's model files."""
    from drake_tactile.scene import MODELS_DIR

    h = hashlib.sha256(f"ik v{IK_FORMAT_VERSION} {task}\n".encode())
    for text in (dump_config(SceneConfig(task=task)), dump_config(config),
                 (MODELS_DIR / "lwr3.sdf").read_text(), (MODELS_DIR / "tactile_gripper.sdf").read_text()):
        h.update(text.encode())
    h.update(np.ascontiguousarray(path.p, dtype=float).tobytes())
    return Entry(IK_DIR / f"{task}_traj{float(path.name):g}_{h.hexdigest()[:16]}.npz")


def _solve_path(task: str, path: HandPath, config: TrajectoryConfig) -> tuple[np.ndarray, np.ndarray]:
    """(q (N, 3), hand error (N,)) along ``path``: read from the cache, or solved and cached."""
    n = len(path.p)

    def parse(data: bytes, meta: dict):
        with np.load(io.BytesIO(data)) as z:
            q, err = z["q"], z["ik_error"]
        if q.shape != (n, 3) or err.shape != (n,) or not (np.all(np.isfinite(q)) and np.all(err <= 1e-6)):
            raise EntryProblem(f"IK solution of shape {q.shape}, {err.shape} for {n} points, or not solved")
        return q, err

    def make():
        kin = arm_kinematics(task)
        check_reach(path, kin, config)
        # Polish the start pose from the elbow-bent guess, then follow the path.
        q_start, _, _ = solve_ik(kin, path.p[:1], config.elbow_guess, config)
        q, err, _ = solve_ik(kin, path.p, q_start[0], config)
        buf = io.BytesIO()
        np.savez(buf, q=q, ik_error=err)
        return (q, err), buf.getvalue(), {"task": task, "trajectory": float(path.name), "points": n}

    (q, err), _, _ = load_or_make(ik_entry(task, path, config), parse, make, label=f"IK of {task} {path.name:g}")
    return q, err


def _joint_trajectory(task: str, name: float, config: TrajectoryConfig) -> JointTrajectory:
    path = hand_path(task, name, config)
    q, err = _solve_path(task, path, config)
    zero = np.zeros((3, 1))
    traj = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(path.t, q.T, zero, zero)
    return JointTrajectory(path=path, q=q, ik_error=err, traj=traj)


_JT_CACHE: dict[tuple, JointTrajectory] = {}


def joint_trajectory(task: str, name, config: TrajectoryConfig | None = None) -> JointTrajectory:
    """The IK'd, splined joint trajectory of ``task``'s trajectory ``name`` (memoised per
    process; its IK solution cached on disk, :func:`ik_entry`: ~3 s to solve on a slow
    machine). Raises WorkspaceError for a path the arm cannot follow."""
    config = config or TrajectoryConfig()
    value = parse_trajectory(task, name, config)
    key = (task, value, dump_config(config))
    if key not in _JT_CACHE:
        _JT_CACHE[key] = _joint_trajectory(task, value, config)
    return _JT_CACHE[key]


def excitation_offsets(t: np.ndarray, excitation: ExcitationConfig, copy: int, name: float,
                       n_joints: int = 3) -> np.ndarray:
    """The joint offsets (len(t), n_joints) [rad] of excited copy ``copy`` (>= 1) of
    trajectory ``name`` (ExcitationConfig: a faded multisine per joint, seeded phases)."""
    if copy < 1:
        raise ValueError(f"an excited copy index is >= 1, got {copy}")
    e = excitation
    freqs = np.asarray(e.freqs_hz, dtype=float)
    if freqs.size == 0 or np.any(freqs <= 0) or not np.isfinite(e.acc) or e.acc < 0 or e.ramp_s <= 0:
        raise ValueError("excitation needs positive freqs_hz, acc >= 0 and ramp_s > 0")
    t = np.asarray(t, dtype=float)
    rng = np.random.default_rng([int(e.seed), int(copy), int(round(float(name) * 1e6))])
    ramp = np.clip(np.minimum(t - t[0], t[-1] - t) / e.ramp_s, 0.0, 1.0)
    window = np.sin(0.5 * np.pi * ramp) ** 2
    out = np.zeros((t.size, n_joints))
    for j in range(n_joints):
        for f in freqs * (1.0 + e.joint_spread * j):
            w = 2.0 * np.pi * f
            out[:, j] += e.acc / w**2 * np.sin(w * t + rng.uniform(0.0, 2.0 * np.pi))
    return window[:, None] * out


def excited_trajectory(jt: JointTrajectory, excitation: ExcitationConfig, copy: int) -> JointTrajectory:
    """Copy ``copy`` (>= 1) of ``jt`` with :func:`excitation_offsets` added to its joint
    samples, re-splined; its hand path is the forward kinematics of the new joint samples
    (velocity and acceleration by finite differences). Starts and ends at rest like ``jt``."""
    if jt.excitation_copy != 0:
        raise ValueError("excite the task's own trajectory, not an excited copy")
    t = jt.path.t
    q = jt.q + excitation_offsets(t, excitation, copy, jt.path.name, jt.q.shape[1])
    zero = np.zeros((q.shape[1], 1))
    traj = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(t, q.T, zero, zero)
    kin = arm_kinematics(jt.path.task)
    p = np.array([kin.position(qk) for qk in q])
    v = np.gradient(p, t, axis=0)
    a = np.gradient(v, t, axis=0)
    path = HandPath(task=jt.path.task, name=jt.path.name, t=t, p=p, v=v, a=a, path_rate=jt.path.path_rate)
    return JointTrajectory(path=path, q=q, ik_error=np.zeros_like(jt.ik_error), traj=traj, excitation_copy=int(copy))
