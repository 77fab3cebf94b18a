"""3-D replays of saved trials: self-contained Meshcat HTML animations.

``write_replay(trace, config, out_html)`` rebuilds the trial's scene
(:func:`drake_tactile.scene.build_scene` from the run's config), sets the plant's
positions from the trace frame by frame (no re-simulation) while a ``MeshcatVisualizer``
records, and saves ``Meshcat.StaticHtml()``: one HTML file that plays the trial in a
browser with no server. Shown:

* the arm, gripper, pads and object, as recorded (``q``: the plant's full position
  vector per logged step, written by :mod:`drake_tactile.experiment`);
* the desired hand path (blue line, ``p_d``) and the actual one (purple line, ``p``), and
  a small blue sphere at the desired hand point of the current frame;
* each pad's load as an arrow along the pad's axis: the pad spring force
  kappa (rest - q_pad) = -kappa s minus the pad's preload (the force it presses with on a
  weightless object at rest). An arrow pointing at the pad is extra pressing, one pointing
  away from it is relief; length ``force_scale`` metres per newton;
* for an object whose mass distribution moves, its weight (yellow) where the trace's
  ``shift`` puts it along the rod;
* an overlay with the trial's name, the time, the true mass, the estimate (if the
  strategy estimates one) and the hand's distance from the desired point.

Frames are the trace's samples nearest to multiples of 1/``fps`` of simulated time. A
URL fragment ``#t=2.5`` opens the page paused at t = 2.5 s (the overlay's numbers follow
the animation).

``write_replays(results_dir, strategies)`` writes the replays of those strategies' first
trial on each test trajectory into ``results_dir/replays/``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import re
from pathlib import Path

import zipfile

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatCone,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.artifacts import atomic_write_text
from drake_tactile.config import ExperimentConfig, SceneConfig, load_config
from drake_tactile.scene import build_scene

DESIRED_RGBA = Rgba(0.1, 0.35, 0.95, 1.0)
ACTUAL_RGBA = Rgba(0.6, 0.1, 0.75, 1.0)
FORCE_RGBA = Rgba(0.0, 0.75, 0.85, 1.0)
WEIGHT_RGBA = Rgba(0.95, 0.85, 0.1, 1.0)
BACKGROUND_RGB = (0.93, 0.94, 0.96)
"""The 3-D view's (uniform) background colour."""

_LINE_POINTS = 1500
"""Most vertices per drawn path (longer paths are subsampled evenly)."""
_SHAFT_RADIUS = 0.0025
_HEAD_RADIUS = 0.006
_HEAD_FRACTION = 0.3
"""The arrow head's share of the arrow's length."""
_PAD_HALF_THICKNESS = 0.003
"""Half the pad's thickness along its axis [m] (tactile_gripper.sdf: 6 mm boxes)."""

_MESHCAT: Meshcat | None = None


def _meshcat() -> Meshcat:
    """One Meshcat per process, listening on the loopback interface only (no browser ever
    connects: the page is saved with ``StaticHtml``)."""
    global _MESHCAT
    if _MESHCAT is None:
        params = MeshcatParams()
        params.host = "localhost"
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(logging.WARNING)  # no "listening for connections" line: nobody connects
        try:
            _MESHCAT = Meshcat(params)
        finally:
            drake_log.setLevel(level)
    return _MESHCAT


# ----------------------------------------------------------------------------- inputs


def load_trace(trace) -> dict:
    """A trace as a dict of arrays: from a ``traces/*.npz`` path or a dict (copied)."""
    if isinstance(trace, dict):
        return {k: np.asarray(v) for k, v in trace.items()}
    path = Path(trace)
    if not path.is_file():
        raise FileNotFoundError(f"trace file not found: {path}")
    try:
        with np.load(path) as d:
            return {k: d[k] for k in d.files}
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as err:
        raise ValueError(f"{path}: not a readable trace file (.npz; {type(err).__name__}: "
                         f"{' '.join(str(err).split())})") from None


def scene_config_of(config) -> SceneConfig:
    """The :class:`SceneConfig` in ``config``: a SceneConfig, an ExperimentConfig (its
    ``scene`` with ``task`` filled in) or the path of a run's ``config.yaml``."""
    if isinstance(config, SceneConfig):
        return config
    if isinstance(config, (str, Path)):
        config = load_config(config, ExperimentConfig)
    if isinstance(config, ExperimentConfig):
        return dataclasses.replace(config.scene, task=config.task)
    raise TypeError(f"expected a SceneConfig, an ExperimentConfig or a config.yaml path, got {type(config).__name__}")


def run_config_path(trace_path) -> Path:
    """``results/<task>/config.yaml`` for a trace at ``results/<task>/traces/<name>.npz``."""
    path = Path(trace_path).resolve().parent.parent / "config.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no config.yaml for trace {trace_path}: expected {path}")
    return path


def frame_indices(t: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """The trace samples shown: for frame times 0, 1/fps, ... up to the last sample, the
    index of the sample nearest each. Returns (frame times [s], sample indices)."""
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) <= 0):
        raise ValueError("trace 't' must be a non-empty, increasing 1-D array")
    n = int(np.floor(t[-1] * fps + 1e-9)) + 1
    times = np.arange(n) / fps
    idx = np.clip(np.searchsorted(t, times), 0, t.size - 1)
    left = np.clip(idx - 1, 0, t.size - 1)
    idx = np.where(np.abs(t[left] - times) <= np.abs(t[idx] - times), left, idx)
    return times, idx


def check_trace(trace: dict) -> None:
    missing = [k for k in ("t", "q", "p", "p_d") if k not in trace]
    if missing:
        raise ValueError(f"trace lacks {', '.join(missing)} (a replay needs the plant positions 'q', written by "
                         "drake_tactile.experiment; re-run the trial to get them)")
    n = len(trace["t"])
    for k in ("q", "p", "p_d", "s", "m_true", "m_hat"):
        if k in trace and len(trace[k]) != n:
            raise ValueError(f"trace '{k}' has {len(trace[k])} rows, 't' has {n}")


# ----------------------------------------------------------------------------- camera


def camera_pose(p_d: np.ndarray, margin: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """A camera (position, target) in the world framing the hand path side on: it looks
    horizontally across the path's main horizontal direction, from the side of the path
    away from the arm's base (at the origin), turned 10 deg and raised 20 deg, far enough
    to see the path's bounding box grown by ``margin`` [m] (the held object's swing)."""
    p_d = np.asarray(p_d, dtype=float)
    xy = p_d[:, :2] - p_d[:, :2].mean(axis=0)
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    u = vt[0]  # the path's main horizontal direction
    side = np.array([-u[1], u[0]])
    lo, hi = p_d.min(axis=0) - margin, p_d.max(axis=0) + margin
    target = 0.5 * (lo + hi)
    if side @ target[:2] < 0:
        side = -side
    radius = 0.5 * np.linalg.norm(hi - lo)
    az, el = np.radians(10.0), np.radians(20.0)
    horiz = np.cos(az) * side + np.sin(az) * u
    direction = np.array([np.cos(el) * horiz[0], np.cos(el) * horiz[1], np.sin(el)])
    return target + 1.3 * radius * direction, target


# ----------------------------------------------------------------------------- replay


def _rotation_z_to(axis: np.ndarray) -> RotationMatrix:
    """A rotation taking +z to the unit vector ``axis``."""
    return RotationMatrix.MakeFromOneVector(axis, 2)


def _line(points: np.ndarray) -> np.ndarray:
    step = max(1, int(np.ceil(len(points) / _LINE_POINTS)))
    pts = points[::step]
    if step > 1 and not np.array_equal(pts[-1], points[-1]):
        pts = np.vstack([pts, points[-1]])
    return np.asfortranarray(pts.T, dtype=float)


def _add_arrow(meshcat: Meshcat, path: str) -> None:
    """A unit-length arrow along +z of ``path`` (scaled in z per frame): a shaft from z = 0
    to 1, a head 'in' with its tip at z = 0 and a head 'out' with its tip at z = 1."""
    h = _HEAD_FRACTION
    meshcat.SetObject(f"{path}/shaft", Cylinder(_SHAFT_RADIUS, 1.0), FORCE_RGBA)
    meshcat.SetTransform(f"{path}/shaft", RigidTransform([0.0, 0.0, 0.5]))
    meshcat.SetObject(f"{path}/in", MeshcatCone(h, _HEAD_RADIUS, _HEAD_RADIUS), FORCE_RGBA)
    meshcat.SetObject(f"{path}/out", MeshcatCone(h, _HEAD_RADIUS, _HEAD_RADIUS), FORCE_RGBA)
    meshcat.SetTransform(f"{path}/out", RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, 1.0]))


MAX_FPS = 1000.0
"""The most frames per second of simulated time: one a logged sample at the 1 ms step."""
MAX_FORCE_SCALE = 10.0
"""The longest arrow per newton [m/N] (the default 0.4 draws a 2 N finger preload 0.8 m long)."""
REPLAY_MARKER = '<meta name="generator" content="drake_tactile replay">'
"""Written into every replay's head: what :func:`is_replay` looks for before overwriting."""


def check_replay_options(fps: float, force_scale: float) -> None:
    """``ValueError`` naming the option unless 0 < ``fps`` <= :data:`MAX_FPS` and
    0 <= ``force_scale`` <= :data:`MAX_FORCE_SCALE` (finite)."""
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise ValueError(f"--fps must be in (0, {MAX_FPS:g}] (one frame a logged sample at most), got {fps!r}")
    if not (math.isfinite(force_scale) and 0 <= force_scale <= MAX_FORCE_SCALE):
        raise ValueError(f"--force-scale must be in [0, {MAX_FORCE_SCALE:g}] m/N, got {force_scale!r}")


def check_trace_scene(data: dict, scene_config: SceneConfig) -> None:
    """``ValueError`` unless the trace's plant positions ``q`` fit the scene of
    ``scene_config`` (a trace of another task's run, or a config of another run)."""
    from pydrake.systems.framework import DiagramBuilder as _Builder

    n = build_scene(_Builder(), scene_config).plant.num_positions()
    q = np.asarray(data["q"])
    if q.ndim != 2 or q.shape[1] != n:
        raise ValueError(f"trace 'q' has shape {q.shape}, but the {scene_config.task} scene has {n} positions: "
                         "the trace and the config are of different scenes")


def is_replay(path) -> bool:
    """Whether the file at ``path`` is a replay this module wrote (:data:`REPLAY_MARKER`, or
    the overlay of replays written before it; files above 64 MB are not)."""
    path = Path(path)
    try:
        if path.stat().st_size > 64 << 20:
            return False
        text = path.read_bytes()
    except OSError:
        return False
    return REPLAY_MARKER.encode() in text or b'id="replay-overlay"' in text


def write_replay(trace, config=None, out_html=None, *, fps: float = 50.0, force_scale: float = 0.4,
                 title: str | None = None, camera=None) -> Path:
    """Writes a self-contained HTML animation of a saved trial and returns its path.

    ``trace``: a ``traces/*.npz`` path or its dict of arrays (needs ``t`` [s], ``q`` (the
    plant's positions per sample), ``p`` and ``p_d`` (hand and desired hand positions in
    the world [m]); uses ``s`` [m] for the pad arrows and ``m_true`` / ``m_hat`` for the
    overlay when present). ``config``: the run's ``config.yaml`` path, an
    ``ExperimentConfig`` or a ``SceneConfig``; ``None`` only for a trace path, whose run
    folder's ``config.yaml`` is used. ``fps``: frames per second of simulated time.
    ``force_scale``: arrow length per newton of pad load [m/N] (0 draws no arrows).
    ``title``: the overlay's heading (default: the trace file's name). ``camera``: the
    initial (camera position, target point) in the world [m], default :func:`camera_pose`.
    """
    if out_html is None:
        raise ValueError("out_html is required")
    if config is None:
        if isinstance(trace, dict):
            raise ValueError("a trace given as a dict needs its config (config.yaml path or a config object)")
        config = run_config_path(trace)
    if title is None:
        title = Path(trace).stem if not isinstance(trace, dict) else "trial"
    check_replay_options(fps, force_scale)
    data = load_trace(trace)
    check_trace(data)
    scene_config = scene_config_of(config)
    check_trace_scene(data, scene_config)
    times, idx = frame_indices(data["t"], fps)

    meshcat = _meshcat()
    meshcat.Delete()
    meshcat.DeleteRecording()
    builder = DiagramBuilder()
    scene = build_scene(builder, scene_config)
    vis_params = MeshcatVisualizerParams()
    vis_params.role = Role.kIllustration
    vis_params.publish_period = 1.0 / fps
    vis_params.delete_on_initialization_event = False
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene.scene_graph, meshcat, vis_params)
    diagram = builder.Build()
    plant = scene.plant
    q = np.asarray(data["q"], dtype=float)
    if q.ndim != 2 or q.shape[1] != plant.num_positions():
        raise ValueError(f"trace 'q' has shape {q.shape}, but the {scene_config.task} scene has "
                         f"{plant.num_positions()} positions: the trace and the config are of different scenes")
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    meshcat.SetProperty("/Background", "top_color", list(BACKGROUND_RGB))
    meshcat.SetProperty("/Background", "bottom_color", list(BACKGROUND_RGB))
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    camera, target = camera_pose(data["p_d"]) if camera is None else camera
    meshcat.SetCameraPose(camera, target)
    meshcat.SetLine("/replay/desired_path", _line(np.asarray(data["p_d"], float)), 2.0, DESIRED_RGBA)
    meshcat.SetLine("/replay/actual_path", _line(np.asarray(data["p"], float)), 2.0, ACTUAL_RGBA)
    meshcat.SetObject("/replay/desired_point", Sphere(0.006), Rgba(DESIRED_RGBA.r(), DESIRED_RGBA.g(),
                                                                     DESIRED_RGBA.b(), 0.6))
    dist = scene.distribution
    weight = dist is not None and "shift" in data
    if weight:  # the moving weight, drawn where the trace's shift puts it along the rod
        meshcat.SetObject("/replay/weight", Sphere(dist.weight_radius), WEIGHT_RGBA)
        shifts = np.asarray(data["shift"], dtype=float)
    arrows = force_scale > 0 and "s" in data
    if arrows:
        kappa = scene_config.pad_stiffness
        preload = np.array([2.0 * scene_config.finger_preload] + [scene_config.finger_preload] * 4)
        load = -kappa * np.asarray(data["s"], dtype=float) - preload  # (N, 5) [N]
        for i in range(len(scene.pad_joints)):
            _add_arrow(meshcat, f"/replay/pad_load/{i}")
    visualizer.StartRecording(False)
    for t, k in zip(times, idx):
        context.SetTime(float(t))
        plant.SetPositions(plant_context, q[k])
        diagram.ForcedPublish(context)
        meshcat.SetTransform("/replay/desired_point", RigidTransform(np.asarray(data["p_d"][k], float)), float(t))
        if weight:
            X_WB = plant.EvalBodyPoseInWorld(plant_context, scene.object_bodies[0])
            meshcat.SetTransform("/replay/weight", RigidTransform(X_WB.multiply(dist.offset(shifts[k]))), float(t))
        if arrows:
            R_WG = scene.grasp_frame.CalcPoseInWorld(plant_context).rotation()
            for i, joint in enumerate(scene.pad_joints):
                axis_W = R_WG.multiply(scene.pad_axes_G[i])  # the pad's pushing direction
                X_WP = plant.EvalBodyPoseInWorld(plant_context, joint.child_body())
                back = X_WP.translation() - _PAD_HALF_THICKNESS * axis_W
                R = _rotation_z_to(-axis_W)  # the arrow's +z points away from the object
                path = f"/replay/pad_load/{i}"
                f = float(load[k, i])
                meshcat.SetTransform(path, RigidTransform(R, back), float(t))
                meshcat.SetProperty(path, "scale", [1.0, 1.0, max(abs(f) * force_scale, 1e-6)], float(t))
                meshcat.SetProperty(f"{path}/in", "visible", f >= 0.0, float(t))
                meshcat.SetProperty(f"{path}/out", "visible", f < 0.0, float(t))
    visualizer.StopRecording()
    animation = meshcat.get_mutable_recording()
    animation.set_loop_mode(animation.LoopMode.kLoopRepeat)
    animation.set_repetitions(1_000_000)
    visualizer.PublishRecording()
    html = meshcat.StaticHtml()
    readout = {
        "title": title,
        "t": np.round(times, 4).tolist(),
        "m_true": None if "m_true" not in data else np.round(data["m_true"][idx], 6).tolist(),
        "m_hat": None if "m_hat" not in data else np.round(data["m_hat"][idx], 6).tolist(),
        "weight_mm": None if not weight else np.round(shifts[idx] * dist.travel * 1e3, 1).tolist(),
        "err_mm": np.round(np.linalg.norm(np.asarray(data["p"])[idx] - np.asarray(data["p_d"])[idx], axis=1) * 1e3,
                           3).tolist(),
        "force_scale": force_scale if arrows else None,
    }
    html = _inject_overlay(html, readout)
    out = atomic_write_text(Path(out_html), html)
    meshcat.Delete()
    meshcat.DeleteRecording()
    return out


def _rgb_css(c: Rgba) -> str:
    return f"rgb({int(255 * c.r())},{int(255 * c.g())},{int(255 * c.b())})"


_OVERLAY = """
<div id="replay-overlay" style="position:fixed;left:10px;top:10px;padding:6px 10px;background:rgba(255,255,255,0.85);
 font:13px/1.4 sans-serif;color:#222;border-radius:4px;pointer-events:none;z-index:10">
 <b id="replay-title"></b><br>
 <span style="color:__DESIRED__">&#9644; desired hand path</span> &nbsp;
 <span style="color:__ACTUAL__">&#9644; actual hand path</span><br>
 <span id="replay-forces" style="color:__FORCE__"></span>
 <div id="replay-readout" style="font-family:monospace"></div>
</div>
<script id="replay-data" type="application/json">__DATA__</script>
<script>
(function () {
  const d = JSON.parse(document.getElementById("replay-data").textContent);
  document.getElementById("replay-title").textContent = d.title;
  if (d.force_scale !== null) {
    document.getElementById("replay-forces").innerHTML =
      "&#10140; pad load (force minus preload), " + (1000 * d.force_scale).toFixed(0) + " mm per N";
  }
  const m = /[#&]t=([0-9.eE+-]+)/.exec(window.location.hash);
  const seekTo = m ? parseFloat(m[1]) : null;
  let seeked = false;
  function now() {
    const a = viewer.animator;
    return a.actions.length ? a.actions.reduce((x, act) => Math.max(x, act.time), 0) : 0;
  }
  function show() {
    const a = viewer.animator;
    if (seekTo !== null && !seeked && a.duration > 0) {
      a.pause();
      a.seek(seekTo);
      seeked = true;
    }
    const t = now();
    let i = 0;
    while (i + 1 < d.t.length && Math.abs(d.t[i + 1] - t) <= Math.abs(d.t[i] - t)) i++;
    let s = "t " + d.t[i].toFixed(2) + " s";
    if (d.m_true) s += " &middot; mass " + d.m_true[i].toFixed(4);
    if (d.m_hat) s += " &middot; estimate " + d.m_hat[i].toFixed(4);
    if (d.weight_mm) s += " &middot; weight at " + d.weight_mm[i].toFixed(0) + " mm";
    s += " &middot; hand error " + d.err_mm[i].toFixed(2) + " mm";
    document.getElementById("replay-readout").innerHTML = s;
    window.requestAnimationFrame(show);
  }
  window.requestAnimationFrame(show);
})();
</script>
"""


def _inject_overlay(html: str, readout: dict) -> str:
    """Adds the legend and the time / mass readout before the page's closing body tag."""
    data = json.dumps(readout).replace("</", "<\\/")
    block = (_OVERLAY.replace("__DESIRED__", _rgb_css(DESIRED_RGBA)).replace("__ACTUAL__", _rgb_css(ACTUAL_RGBA))
             .replace("__FORCE__", _rgb_css(FORCE_RGBA)).replace("__DATA__", data))
    pos = html.rfind("</body>")
    if pos < 0:
        raise RuntimeError("Meshcat's StaticHtml has no </body>: cannot add the overlay")
    html = html[:pos] + block + html[pos:]
    head = html.find("<head>")
    return html if head < 0 else html[:head + 6] + REPLAY_MARKER + html[head + 6:]


# ----------------------------------------------------------------------------- a results folder


_TRACE_NAME = re.compile(r"^(?P<strategy>.+)_traj(?P<trajectory>[^_]+)_trial(?P<trial>\d+)$")


def write_replays(results_dir, strategies, *, fps: float = 50.0, progress: bool = True) -> list[Path]:
    """Replays of ``strategies``' first trial (the lowest trial number) on each test
    trajectory of a results folder, written to ``results_dir/replays/<trace name>.html``.

    Raises ``ValueError`` if a strategy has no trace in ``results_dir/traces``."""
    results_dir = Path(results_dir)
    strategies = [strategies] if isinstance(strategies, str) else list(strategies)
    config_path = results_dir / "config.yaml"
    if not config_path.is_file():
        raise FileNotFoundError(f"no config.yaml in {results_dir}")
    config = load_config(config_path, ExperimentConfig)
    found: dict[tuple[str, str], tuple[int, Path]] = {}
    for path in sorted((results_dir / "traces").glob("*.npz")):
        m = _TRACE_NAME.match(path.stem)
        if m is None or m["strategy"] not in strategies:
            continue
        key = (m["strategy"], m["trajectory"])
        trial = int(m["trial"])
        if key not in found or trial < found[key][0]:
            found[key] = (trial, path)
    missing = [s for s in strategies if not any(k[0] == s for k in found)]
    if missing:
        raise ValueError(f"no traces of {', '.join(missing)} in {results_dir / 'traces'}")
    from drake_tactile.progress import progress_bar

    out = []
    items = sorted(found.items(), key=lambda kv: (strategies.index(kv[0][0]), float(kv[0][1])))
    for (strategy, trajectory), (trial, path) in progress_bar(items, desc="replays", unit="replay", enabled=progress):
        title = f"{config.task} · {strategy} · trajectory {trajectory} · trial {trial}"
        out.append(write_replay(path, config, results_dir / "replays" / f"{path.stem}.html", fps=fps, title=title))
    return out
