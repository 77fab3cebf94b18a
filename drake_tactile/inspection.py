"""Physics sanity checks of the scene (what ``experiments/inspect_scene.py`` reports).

* ``grip_max_displacement_m``: the largest displacement of the object from the grasp
  centre during :data:`the fast motion <InspectionConfig>` at the largest mass.
* ``sensor_linearity_r2_min``: the smallest R^2 of a per-pad linear fit of s against the
  mass (``InspectionConfig.masses``), over pads and over a set of poses and hand
  accelerations, each held quasi-statically: the object at rest in the hand at every
  static test pose under g - a for every test acceleration a (equivalence principle).
  This isolates the gripper's linearity. ``sensor_linearity_r2_min_motion`` reports, for
  information, the same fit at instants of the fast motion under PID; there the hand's
  path itself differs by mass (a heavier ball lags more), which adds a non-linearity that
  is the controller's, not the sensor's.
* ``static_force_balance_rel_err``: at rest, the pads' pressing forces summed as vectors
  against the object's weight: | sum_i f_i e_i + m g | / (m |g|), where f_i is the pad's
  spring force kappa (rest_i - q_i) net of the pad's own weight along its axis (i.e. the
  force the pad presses onto the object).
* ``hinge_swing_rad``: the range of a swinging object's hinge angle during the fast motion.
* ``step_cost_us``: median wall time per 1 ms step of the plant under Drake's PID.

The fast motion: from pose ``q0`` every active joint swings as
q_j(t) = q0_j + A_j sin^4(pi f t) for ``cycles`` periods (smooth: it starts and ends with
zero velocity and acceleration), tracked by Drake's
PidController (gains in :class:`InspectionConfig`); the peak hand acceleration is reported.
"""

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_tactile.config import SceneConfig, SensingConfig, dump_config
from drake_tactile.pid import set_pid_integral
from drake_tactile.scene import Scene, set_object_mass, settled_state
from drake_tactile.station import Station, make_station

GRAVITY = 9.81


@dataclass
class InspectionConfig:
    """Knobs of the scene report (defaults give a peak hand acceleration of ~15 m/s^2)."""

    q0: list[float] = field(default_factory=lambda: [0.0, 0.35, 1.5])
    """Start pose of the fast motion (yaw, shoulder, elbow) [rad]: hand ahead of the robot."""
    amplitude: list[float] = field(default_factory=lambda: [0.3, 0.2, -0.3])
    """Joint swing amplitudes A_j [rad]."""
    frequency: float = 1.25
    """Swing frequency f [Hz]."""
    cycles: int = 2
    kp: float = 400.0
    """PID proportional gain [N m/rad] (the arm weighs 0.205)."""
    ki: float = 5.0
    kd: float = 6.0
    masses: list[float] = field(default_factory=lambda: [0.005, 0.015, 0.025, 0.035, 0.045, 0.06])
    """Masses of the linearity fit; the largest is used for the displacement check."""
    test_accelerations: list[list[float]] = field(
        default_factory=lambda: [[0, 0, 0], [20, 0, 0], [-20, 0, 0], [0, 20, 0], [0, -20, 0], [0, 0, 20], [0, 0, -5]]
    )
    """Hand accelerations a [m/s^2, world] of the quasi-static linearity check."""
    static_poses: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.35, 1.5], [0.6, 0.2, 1.2], [-0.5, 0.8, 0.9], [0.3, -0.2, 2.0]]
    )
    sample_every: int = 25
    """Fast-motion instants used by the linearity check: every this many steps."""
    step_cost_steps: int = 1000
    step_cost_repeats: int = 5


NOISE_FREE = SensingConfig(model="ideal", torque_noise_std=0.0, tactile_noise_std=0.0)
"""The inspection measures the physics: the ideal station without sensor noise."""


@dataclass
class _Rig:
    station: Station
    diagram: object
    simulator: Simulator
    pid: PidController

    @property
    def scene(self) -> Scene:
        return self.station.scene


def _motion(icfg: InspectionConfig) -> PiecewisePolynomial:
    T = icfg.cycles / icfg.frequency
    t = np.linspace(0.0, T, int(round(T * 1000)) + 1)
    q0, A = np.asarray(icfg.q0), np.asarray(icfg.amplitude)
    w = 2 * np.pi * icfg.frequency
    q = q0[:, None] + A[:, None] * (np.sin(w * t / 2) ** 4)[None, :]
    qd = A[:, None] * (2 * w * np.sin(w * t / 2) ** 3 * np.cos(w * t / 2))[None, :]
    return PiecewisePolynomial.CubicHermite(t, q, qd)


def _build_rig(scene_config: SceneConfig, icfg: InspectionConfig) -> _Rig:
    builder = DiagramBuilder()
    station = make_station(builder, scene_config, NOISE_FREE)
    traj = _motion(icfg)
    src = builder.AddNamedSystem("motion", TrajectorySource(traj, output_derivative_order=1))
    pid = builder.AddNamedSystem("pid", PidController(kp=[icfg.kp] * 3, ki=[icfg.ki] * 3, kd=[icfg.kd] * 3))
    builder.Connect(station.GetOutputPort("arm.state_measured"), pid.get_input_port_estimated_state())
    builder.Connect(src.get_output_port(), pid.get_input_port_desired_state())
    builder.Connect(pid.get_output_port_control(), station.GetInputPort("arm.actuation"))
    diagram = builder.Build()
    return _Rig(station, diagram, Simulator(diagram), pid)


def _start(rig: _Rig, mass: float, q0) -> None:
    """Resets the rig to rest at q0 with ``mass``, PID integral holding against gravity."""
    context = rig.simulator.get_mutable_context()
    context.SetTime(0.0)
    rig.diagram.SetDefaultContext(context)
    tau_hold = rig.station.reset(context, q0, mass, seed=0)
    set_pid_integral(rig.pid, rig.pid.GetMyMutableContextFromRoot(context), tau_hold)
    rig.simulator.Initialize()


def _record(rig: _Rig, n_steps: int):
    """Steps the rig 1 ms at a time; returns dict of per-step arrays."""
    scene = rig.scene
    context = rig.simulator.get_mutable_context()
    plant_context = scene.plant.GetMyContextFromRoot(context)
    station_context = rig.station.system.GetMyContextFromRoot(context)
    reading = rig.station.GetOutputPort("tactile.s")
    dt = scene.config.time_step
    out = {"s": [], "disp": [], "p_hand": [], "hinge": []}
    for k in range(n_steps + 1):
        if k:
            rig.simulator.AdvanceTo(k * dt)
        out["s"].append(reading.Eval(station_context).copy())
        out["disp"].append(scene.object_displacement(plant_context))
        out["p_hand"].append(scene.grasp_frame.CalcPoseInWorld(plant_context).translation().copy())
        if scene.hinge is not None:
            out["hinge"].append(scene.hinge.get_angle(plant_context))
    return {k: np.array(v) for k, v in out.items()}


def r2_linear(m: np.ndarray, y: np.ndarray) -> np.ndarray:
    """R^2 of a least-squares line y ~ a + b m, per column of y (rows: masses)."""
    A = np.column_stack([np.ones_like(m), m])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    ss_tot = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    return 1.0 - np.sum(resid**2, axis=0) / ss_tot


def pad_forces_world(scene: Scene, plant_context) -> np.ndarray:
    """Each pad's pressing force on the object as a world vector (rows, N), at rest."""
    plant = scene.plant
    R_WG = scene.grasp_frame.CalcPoseInWorld(plant_context).rotation()
    g_W = plant.gravity_field().gravity_vector()
    forces = []
    for joint, rest, e_G in zip(scene.pad_joints, scene.pad_rest, scene.pad_axes_G):
        e_W = R_WG.multiply(e_G)
        spring = scene.config.pad_stiffness * (rest - joint.get_translation(plant_context))
        weight_along = joint.child_body().get_mass(plant_context) * float(g_W @ e_W)
        forces.append((spring + weight_along) * e_W)
    return np.array(forces)


def predicted_sensor_slope(scene: Scene, plant_context, gravity_W=None) -> np.ndarray:
    """ds/dm at rest from the paper's eq. 12-13, independent of the simulation.

    Pad i presses with f_i = k_eff (rest_i - e_i . dx) (pad spring kappa in series with the
    contact k_c); the preloads cancel, so the object's weight m g shifts it by
    dx = m (k_eff E^T E)^-1 g, and the reading s_i = -f_i / kappa changes by
    ds_i/dm = e_i^T (E^T E)^-1 g / kappa (k_eff cancels). E's rows are the pad directions.
    """
    R_WG = scene.grasp_frame.CalcPoseInWorld(plant_context).rotation()
    g_W = scene.plant.gravity_field().gravity_vector() if gravity_W is None else np.asarray(gravity_W)
    g_G = R_WG.inverse().multiply(g_W)
    E = scene.pad_axes_G
    return E @ np.linalg.solve(E.T @ E, g_G) / scene.config.pad_stiffness


def static_force_balance(scene_config: SceneConfig, q_arm, mass: float) -> float:
    """| sum of pad forces + m g | / (m |g|) at rest (module docstring)."""
    rig = _rig(scene_config, InspectionConfig())
    scene, plant = rig.scene, rig.scene.plant
    context = plant.CreateDefaultContext()
    applied = set_object_mass(scene, context, mass)
    plant.SetPositionsAndVelocities(context, settled_state(scene_config, q_arm, applied))
    g_W = plant.gravity_field().gravity_vector()
    total = pad_forces_world(scene, context).sum(axis=0)
    return float(np.linalg.norm(total + applied * g_W) / (applied * np.linalg.norm(g_W)))


_RIGS: dict = {}


def _rig(scene_config: SceneConfig, icfg: InspectionConfig) -> _Rig:
    key = (dump_config(scene_config), dump_config(icfg))
    if key not in _RIGS:
        _RIGS[key] = _build_rig(scene_config, icfg)
    return _RIGS[key]


def fast_motion(scene_config: SceneConfig, icfg: InspectionConfig, mass: float) -> dict:
    """Runs the fast motion at ``mass``; returns the per-step record plus hand acceleration."""
    rig = _rig(scene_config, icfg)
    _start(rig, mass, icfg.q0)
    n = int(round(icfg.cycles / icfg.frequency / scene_config.time_step))
    rec = _record(rig, n)
    dt = scene_config.time_step
    acc = np.diff(rec["p_hand"], n=2, axis=0) / dt**2
    rec["hand_acc"] = np.linalg.norm(acc, axis=1)
    rec["hand_speed"] = np.linalg.norm(np.diff(rec["p_hand"], axis=0) / dt, axis=1)
    return rec


def step_cost_us(scene_config: SceneConfig, icfg: InspectionConfig) -> float:
    """Median wall time [us] per 1 ms step of plant + Drake PID (AdvanceTo over many steps)."""
    rig = _rig(scene_config, icfg)
    per_step = []
    for _ in range(icfg.step_cost_repeats):
        _start(rig, icfg.masses[-1], icfg.q0)
        t0 = time.perf_counter()
        rig.simulator.AdvanceTo(icfg.step_cost_steps * scene_config.time_step)
        per_step.append((time.perf_counter() - t0) / icfg.step_cost_steps)
    return float(np.median(per_step) * 1e6)


def inspect_scene(scene_config: SceneConfig, icfg: InspectionConfig | None = None) -> dict:
    """All checks of the module docstring, as one flat dict."""
    icfg = icfg or InspectionConfig()
    masses = np.asarray(icfg.masses, dtype=float)
    runs = [fast_motion(scene_config, icfg, m) for m in masses]
    heavy = runs[-1]
    # Linearity: fast-motion instants ...
    S = np.stack([r["s"][:: icfg.sample_every] for r in runs])  # (masses, samples, pads)
    r2_motion = r2_linear(masses, S.reshape(len(masses), -1))
    # ... and static poses.
    rig = _rig(scene_config, icfg)
    plant = rig.scene.plant
    ctx = plant.CreateDefaultContext()
    g_W = plant.gravity_field().gravity_vector()
    static = []  # (masses, conditions, pads)
    for m in masses:
        rows = []
        for q in icfg.static_poses:
            for a in icfg.test_accelerations:
                plant.SetPositionsAndVelocities(ctx, settled_state(scene_config, q, m, gravity_W=g_W - np.asarray(a)))
                rows.append(rig.scene.pad_positions(ctx) - rig.scene.pad_rest)
        static.append(rows)
    r2_static = r2_linear(masses, np.array(static).reshape(len(masses), -1))
    result = {
        "task": scene_config.task,
        "motion": (
            f"joints q0={icfg.q0} + A={icfg.amplitude} sin^4(pi f t), f={icfg.frequency} Hz, "
            f"{icfg.cycles} cycles, Drake PID kp={icfg.kp} ki={icfg.ki} kd={icfg.kd}"
        ),
        "motion_peak_hand_acc_mps2": float(heavy["hand_acc"].max()),
        "motion_peak_hand_speed_mps": float(heavy["hand_speed"].max()),
        "largest_mass": float(masses[-1]),
        "grip_max_displacement_m": float(np.linalg.norm(heavy["disp"], axis=1).max()),
        "sensor_linearity_r2_min": float(r2_static.min()),
        "sensor_linearity_conditions": len(icfg.static_poses) * len(icfg.test_accelerations),
        "sensor_linearity_r2_min_motion": float(r2_motion.min()),
        "sensor_linearity_r2_median_motion": float(np.median(r2_motion)),
        "sensor_reading_range_m": [float(S.min()), float(S.max())],
        "static_force_balance_rel_err": static_force_balance(scene_config, icfg.q0, float(masses[-1])),
        "step_cost_us": step_cost_us(scene_config, icfg),
    }
    if len(heavy["hinge"]):
        result["hinge_swing_rad"] = float(np.ptp(heavy["hinge"]))
    return result


def _push_rig(scene_config: SceneConfig):
    key = ("push", dump_config(scene_config))
    if key not in _RIGS:
        builder = DiagramBuilder()
        station = make_station(builder, scene_config, NOISE_FREE)
        diagram = builder.Build()
        _RIGS[key] = (station, diagram, Simulator(diagram))
    return _RIGS[key]


def push_response(scene_config: SceneConfig, q_arm, force_W, mass: float, *, duration_s: float = 0.3) -> dict:
    """The grip under an external push: the arm locked at ``q_arm``, the object at ``mass``
    settled, then the constant world force ``force_W`` on the object's centre (the
    station's ``object.external_force``) for ``duration_s``. Returns the readings' change
    ``ds`` (after minus before, 5) [m], the largest displacement of the object from the
    grasp centre ``max_offset_m`` and whether the simulation stayed finite."""
    station, diagram, sim = _push_rig(scene_config)
    ctx = sim.get_mutable_context()
    ctx.SetTime(0.0)
    diagram.SetDefaultContext(ctx)
    tau_hold = station.reset(ctx, q_arm, mass, seed=0)
    sctx = station.system.GetMyMutableContextFromRoot(ctx)
    plant_context = station.plant_context(ctx)
    for joint in station.scene.arm_joints:
        joint.Lock(plant_context)
    station.GetInputPort("arm.actuation").FixValue(sctx, tau_hold)
    reading = station.GetOutputPort("tactile.s")
    s0 = reading.Eval(sctx).copy()
    station.GetInputPort("object.external_force").FixValue(sctx, np.asarray(force_W, dtype=float))
    sim.Initialize()
    dt = scene_config.time_step
    max_offset, finite = 0.0, True
    try:
        for k in range(int(round(duration_s / dt))):
            sim.AdvanceTo((k + 1) * dt)
            d = float(np.linalg.norm(station.scene.object_displacement(plant_context)))
            if not np.isfinite(d):
                finite = False
                break
            max_offset = max(max_offset, d)
    except RuntimeError:
        finite = False
    return {"ds": reading.Eval(sctx) - s0, "max_offset_m": max_offset, "finite": finite}


def grip_limit(scene_config: SceneConfig, q_arm, direction_W, mass: float, *, bound_m: float = 0.01,
               f_max: float = 50.0, tol: float = 0.01) -> float:
    """The largest push [N] along ``direction_W`` (world) that the locked-arm grip holds, the
    object staying within ``bound_m`` of the grasp centre for 0.3 s (bisection to ``tol`` N;
    ``f_max`` if even that is held)."""
    e = np.asarray(direction_W, dtype=float)
    e = e / np.linalg.norm(e)

    def held(f):
        r = push_response(scene_config, q_arm, f * e, mass)
        return r["finite"] and r["max_offset_m"] < bound_m

    if held(f_max):
        return f_max
    lo, hi = 0.0, f_max
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if held(mid) else (lo, mid)
    return lo
