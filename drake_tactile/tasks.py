"""The task registry: one :class:`TaskSpec` a task, as a strategy is one registered function.

A task is what the arm holds and how it moves: the object (its SDF beside the arm's in
``models/sdf/``, its bodies, a passive hinge if it has one), the hand path family and its
trajectories (the test set; training on its two extremal ones; validation ones that are
neither), and the defaults the paper sets per task (the mass schedule, the labelled mass
m2, the low-gain feedback) or that were chosen on the task's validation trajectories (the
maps' excited copies). Everything else reads it: the scene, the trajectories, ``resolve``,
the strategies that apply, the figures and the claims (through the run's ``metrics.json``,
which records what the figures need).

``register_task(spec)`` adds one (tests/test_tasks.py registers a third task in the test
file alone and runs it end to end).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from drake_tactile.config import TrajectoryConfig
from drake_tactile.paths import HandPath, eight_path, line_path

__all__ = ["TaskSpec", "Distribution", "register_task", "unregister_task", "task_spec", "task_names", "task_info", "check_task",
           "TASKS"]


@dataclass(frozen=True)
class Distribution:
    """An object whose mass distribution moves on its own schedule: a second hidden context
    beside the mass, which the hand's path does not drive.

    The held body is a solid sphere of radius ``shell_radius`` carrying ``1 - weight_fraction``
    of the object's mass at its centre, and a weight (a solid sphere of radius
    ``weight_radius``) carrying the rest at ``travel * shift`` along ``axis`` in the body's
    frame, ``shift`` in [0, 1]. The weight is moved slowly by a mechanism inside the object:
    its motion changes the body's inertial parameters (mass, centre of mass, rotational
    inertia: :meth:`inertia`), like the paper's mass change, and its own acceleration's force
    is not modelled. At test the shift follows ``schedule`` (of the trial's fraction of time,
    0 -> 1); the torque and sensor maps learn at shift 0 (a ball: the single-mass model's
    object); the direct maps' unlabelled contexts are recorded with the weight moving on the
    same schedule (every centre of mass position, never labelled)."""

    axis: tuple[float, float, float]
    """The weight's line in the held body's frame (unit)."""
    travel: float
    """Its largest distance from the body's centre [m]."""
    weight_fraction: float
    """The weight's share of the object's mass."""
    shell_radius: float
    weight_radius: float
    schedule: Callable
    """``schedule(u)``: the shift at the fractions ``u`` in [0, 1] of a trial (an array)."""

    def offset(self, shift: float) -> np.ndarray:
        """The weight's centre in the held body's frame [m]."""
        return self.travel * float(shift) * np.asarray(self.axis, dtype=float)

    def inertia(self, mass: float, shift: float) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass, centre of mass, rotational inertia about the body's origin (3, 3)) of the held
        body: the shell and the weight, each a solid sphere (2/5 m r^2), the weight shifted by
        the parallel-axis theorem."""
        m_w = self.weight_fraction * mass
        m_s = mass - m_w
        c = self.offset(shift)
        inertia = (0.4 * m_s * self.shell_radius ** 2 + 0.4 * m_w * self.weight_radius ** 2) * np.eye(3) \
            + m_w * (float(c @ c) * np.eye(3) - np.outer(c, c))
        return mass, m_w * c / mass, inertia

    def shifts(self, n: int) -> np.ndarray:
        """The shift of each of ``n`` steps of a trial (the schedule at k / (n - 1))."""
        u = np.arange(n) / max(n - 1, 1)
        s = np.asarray(self.schedule(u), dtype=float)
        if s.shape != (n,) or not np.all((s >= 0) & (s <= 1)):
            raise ValueError("a distribution's schedule must give a shift in [0, 1] for every step")
        return s


@dataclass(frozen=True)
class TaskSpec:
    name: str
    summary: str
    """One line: what is held and how it moves."""
    object_sdf: str
    """The object's SDF: a file name in ``models/sdf/`` or an absolute path."""
    object_bodies: tuple[str, ...]
    """The bodies that carry the context mass, the held one first (its centre is the grasp's)."""
    path: Callable[[float, TrajectoryConfig], HandPath]
    """``path(name, trajectory_config)``: the desired hand path of trajectory ``name``."""
    trajectories: Callable[[TrajectoryConfig], list[float]]
    """The test trajectories' names (numbers); training uses the two extremal ones."""
    validation: tuple[float, ...]
    """Trajectories for tuning, neither training nor test (reachable, like them)."""
    name_meaning: str
    """What a trajectory's number is (messages), e.g. "size scale of the big eight"."""
    label: Callable[[float], str]
    """A trajectory's name for people, e.g. "eight x0.95"."""
    schedule: tuple[float, float]
    """The default linear mass schedule of a test trial: (start, end)."""
    m2: float
    """The heavier labelled mass of the torque and sensor maps (the paper's)."""
    feedback_fraction: float
    """The composite controller's PD as a fraction of the training gains (the paper's)."""
    excited_copies: Mapping[str, int]
    """Excited copies per training trajectory of each map kind, chosen on validation."""
    hinge: str | None = None
    """The name of the object's passive hinge joint, if it swings."""
    aliases: Mapping[str, float] = field(default_factory=dict)
    """Names for trajectories (the paper's small / medium / big ...)."""
    positive_names: bool = False
    """Whether a trajectory's number must be > 0 (a size scale)."""
    fixed_mass: bool = False
    """Whether the paper's wrong-fixed-mass baseline applies (Fig. 11: the ball)."""
    tail_scored: bool = False
    """Whether its tracking is scored over the last steps (the dumbbell: the swing and the
    hold after it) besides the whole trial, in its tables and figures."""
    hand_plane: tuple[int, int] = (1, 2)
    """The world axes of the plane its hand-path figure is drawn in."""
    distribution: Distribution | None = None
    """How the object's mass distribution moves on its own (None: it does not)."""
    prior_mass: float = 0.0175
    """The estimators' prior mass (``control.kalman.m0``'s default): for the paper's tasks the
    middle of the ball's labelled masses."""
    figures: Mapping[str, tuple[str, str]] = field(default_factory=lambda: {
        "mass_dynamics": ("mass_from_dynamics.png", "Mass inferred from joint torques"),
        "mass_tactile": ("mass_from_tactile.png", "Mass inferred from tactile sensors"),
        "hand_paths": ("hand_paths.png", "Hand paths")})
    """File name and title of its figures (the paper's figure numbers where it has them)."""

    def info(self) -> dict:
        """What figures, tables and pages need of the task, saved in ``metrics.json``
        (``task_info``): so that they are drawn from saved results alone."""
        return {"summary": self.summary, "tail_scored": self.tail_scored, "hand_plane": list(self.hand_plane),
                "hinge": self.hinge is not None, "trajectory_kind": self.label(1.0).split()[0],
                "distribution": self.distribution is not None,
                "figures": {k: list(v) for k, v in self.figures.items()}}


_REGISTRY: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec) -> TaskSpec:
    """Adds ``spec`` under its name (a name given twice is an error)."""
    if spec.name in _REGISTRY:
        raise ValueError(f"task {spec.name!r} is registered already")
    for kind in ("torque", "sensor", "direct", "direct_structured"):
        if kind not in spec.excited_copies:
            raise ValueError(f"task {spec.name!r}: excited_copies lacks {kind!r}")
    _REGISTRY[spec.name] = spec
    return spec


def unregister_task(name: str) -> None:
    """Removes a registered task (tests)."""
    _REGISTRY.pop(name, None)


def task_names() -> tuple[str, ...]:
    """The registered tasks, in registration order."""
    return tuple(_REGISTRY)


def task_spec(name: str) -> TaskSpec:
    """The spec of task ``name``; an unknown name is a ``ValueError`` naming the valid ones."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def task_info(metrics: dict) -> dict:
    """The task's :meth:`TaskSpec.info` as a run saved it in ``metrics.json`` (from the
    registry for a run saved without it)."""
    return metrics.get("task_info") or task_spec(metrics["task"]).info()


def check_task(name: str) -> str:
    """``name`` if it is a registered task, else the ``ValueError`` of :func:`task_spec`."""
    return task_spec(name).name


register_task(TaskSpec(
    name="ball",
    summary="a ball held by the five pads, the hand on a vertical figure-8 (paper Fig. 1)",
    object_sdf="ball.sdf",
    object_bodies=("ball",),
    path=lambda name, c: eight_path(name, c, c.ball_hold_steps, task="ball"),
    trajectories=lambda c: list(c.ball_sizes),
    validation=(0.925,),
    aliases={"small": 0.9, "medium": 0.95, "big": 1.0},
    positive_names=True,
    name_meaning="size scale of the big eight",
    label=lambda name: f"eight x{float(name):g}",
    schedule=(0.03, 0.0),
    m2=0.03,
    feedback_fraction=0.01,
    excited_copies={"torque": 2, "sensor": 2, "direct": 1, "direct_structured": 0},
    fixed_mass=True,
    hand_plane=(1, 2),
    figures={"mass_dynamics": ("fig07_09_mass_from_dynamics.png", "Mass inferred from joint torques (paper Figs. 7, 9)"),
             "mass_tactile": ("fig08_10_mass_from_tactile.png", "Mass inferred from tactile sensors (paper Figs. 8, 10)"),
             "hand_paths": ("fig11_hand_paths.png", "Following the eight (paper Fig. 11); mass 0.03 -> 0")},
))

register_task(TaskSpec(
    name="dumbbell",
    summary="one ball of a dumbbell held, the other on a passive hinge, the hand swinging along a line "
            "(paper Fig. 5)",
    object_sdf="dumbbell.sdf",
    object_bodies=("held_ball", "swing_ball"),
    hinge="hinge",
    path=lambda name, c: line_path(name, c, c.dumbbell_hold_steps, task="dumbbell"),
    trajectories=lambda c: list(c.dumbbell_heights),
    validation=(0.5,),
    aliases={"low": 0.45, "middle": 0.55, "high": 0.65},
    name_meaning="line height z [m]",
    label=lambda name: f"line z={float(name):g} m",
    schedule=(0.0, 0.06),
    m2=0.06,
    feedback_fraction=0.04,
    excited_copies={"torque": 4, "sensor": 4, "direct": 0, "direct_structured": 0},
    tail_scored=True,
    hand_plane=(0, 2),
    figures={"mass_dynamics": ("fig12_mass_dynamics.png",
                               "Mass inference while the dumbbell swings (paper Fig. 12), dynamics"),
             "mass_tactile": ("fig12_mass_tactile.png", "Mass inference while the dumbbell swings, tactile"),
             "hand_paths": ("fig13_hand_paths.png", "Swinging the dumbbell (paper Fig. 13); mass 0 -> 0.06")},
))

register_task(TaskSpec(
    name="sliding_weight",
    summary="a ball whose weight slides out along a rod on its own schedule, the hand on the figure-8 "
            "(beyond the paper: the mass distribution moves)",
    object_sdf="sliding_weight.sdf",
    object_bodies=("carrier",),
    path=lambda name, c: eight_path(name, c, c.ball_hold_steps, task="sliding_weight"),
    trajectories=lambda c: list(c.ball_sizes),
    validation=(0.925,),
    aliases={"small": 0.9, "medium": 0.95, "big": 1.0},
    positive_names=True,
    name_meaning="size scale of the big eight",
    label=lambda name: f"eight x{float(name):g}",
    # The dumbbell's object (two equal halves of 0.06 on a 0.12 bar) with its second half
    # sliding instead of swinging; its total mass held (the single-mass model's context
    # does not change), only where its mass is moves: from the centre (a ball) to the rod's
    # end, linearly over the trial. The path, gains and excited copies are the ball task's
    # (the same eight and arm; chosen on the ball's validation eight).
    schedule=(0.06, 0.06),
    m2=0.06,
    # Every estimator starts from the object it starts as: the ball of the labelled mass m2
    # (the single-mass model's own object); only where its mass is then moves. (From the
    # paper's tasks' 0.0175 the inertial EKF diverges here, on the validation eight as on the
    # test ones: a 3.4x too light start, as a 0.06 ball on the ball's eight shows too.)
    prior_mass=0.06,
    feedback_fraction=0.01,
    excited_copies={"torque": 2, "sensor": 2, "direct": 1, "direct_structured": 0},
    tail_scored=True,
    hand_plane=(1, 2),
    distribution=Distribution(axis=(1.0, 0.0, 0.0), travel=0.12, weight_fraction=0.5, shell_radius=0.03,
                              weight_radius=0.015, schedule=lambda u: np.asarray(u, dtype=float)),
    figures={"mass_dynamics": ("mass_from_dynamics.png", "Mass inferred from joint torques while the weight slides"),
             "mass_tactile": ("mass_from_tactile.png", "Mass inferred from tactile sensors while the weight slides"),
             "hand_paths": ("hand_paths.png", "Following the eight while the weight slides out; mass 0.06")},
))

TASKS = task_names()
"""The tasks registered with the package (a test may register more: :func:`task_names`)."""
