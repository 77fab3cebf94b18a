"""Headless Chromium for looking at the project's HTML pages (replays, the results page).

Flags measured to render Meshcat's WebGL here: ``--headless=new --no-sandbox
--enable-unsafe-swiftshader --use-angle=swiftshader`` (software rendering, no GPU), with a
virtual-time budget so the page's scripts and animation run before the capture. Every call
uses a fresh, temporary profile and turns off the browser's background networking.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """The path of a Chromium / Chrome executable (``$CHROMIUM`` first), or None."""
    env = os.environ.get("CHROMIUM")
    if env:
        return shutil.which(env) or (env if Path(env).is_file() else None)
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def _url(page) -> str:
    page = str(page)
    if "://" in page:
        return page
    path, _, fragment = page.partition("#")
    url = Path(path).resolve().as_uri()
    return url + ("#" + fragment if fragment else "")


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    exe = find_chromium()
    if exe is None:
        raise FileNotFoundError("no Chromium found (apt-get install chromium, or set $CHROMIUM)")
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        cmd = [exe, "--headless=new", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--no-first-run", "--hide-scrollbars", f"--user-data-dir={profile}", *args]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"chromium exited with {proc.returncode}: {proc.stderr[-2000:]}")
    return proc


def screenshot(page, png, *, size=(1000, 700), virtual_time_ms: int = 8000, timeout: float = 60.0,
               extra_args=()) -> Path:
    """Renders ``page`` (a file path, optionally with a ``#fragment``, or a URL) and saves a
    PNG of the window (``size`` = width, height in pixels) after ``virtual_time_ms`` of the
    page's virtual time. ``extra_args``: more Chromium flags. Returns the PNG's path."""
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    if png.exists():
        png.unlink()
    _run([*extra_args, f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={virtual_time_ms}",
          f"--screenshot={png}", _url(page)], timeout)
    if not png.is_file():
        raise RuntimeError(f"chromium wrote no screenshot to {png}")
    return png


def dump_dom(page, *, virtual_time_ms: int = 3000, timeout: float = 60.0) -> str:
    """The page's DOM (HTML text) after its scripts ran for ``virtual_time_ms``."""
    return _run([f"--virtual-time-budget={virtual_time_ms}", "--dump-dom", _url(page)], timeout).stdout


def read_png(path) -> np.ndarray:
    """A PNG as an (H, W, 3) uint8 RGB array."""
    import matplotlib.image

    img = matplotlib.image.imread(str(path))
    if img.dtype != np.uint8:
        img = np.round(np.clip(img, 0.0, 1.0) * 255).astype(np.uint8)
    return img[..., :3]


def pixels_unlike(img: np.ndarray, rgb, tol: int = 12) -> np.ndarray:
    """Boolean mask of the pixels whose colour differs from ``rgb`` by more than ``tol``
    (0-255) in some channel."""
    return np.any(np.abs(img.astype(int) - np.asarray(rgb, dtype=int)[None, None, :]) > tol, axis=-1)


def arm_pixels(img: np.ndarray) -> int:
    """How many pixels show the arm's orange links (lwr3.sdf: diffuse 0.9 0.5 0.1, shaded):
    red well above green, green well above blue. No other colour of a replay (grey and
    black links, red object, green pads, blue / purple / cyan lines and overlay, the light
    background) passes."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 150) & (r - g > 30) & (g - b > 30)))


def object_pixels(img: np.ndarray) -> int:
    """How many pixels show the red held object (ball.sdf, dumbbell.sdf: diffuse 0.8 0.1 0.1)."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 100) & (g < 70) & (b < 70) & (r - g > 60)))


MIN_ARM_FRACTION = 0.002
"""Least share of a replay screenshot's pixels that must show the arm's orange links.
Measured at 1000 x 700: 3685 px (0.53 %) for the whole ball eight in view, 12966-15743 px
(1.9-2.2 %) for the dumbbell's line and close views; 0 px with WebGL off."""
MIN_OBJECT_FRACTION = 0.0004
"""Least share that must show the red object. Measured at 1000 x 700: 776 px (0.11 %) for
the ball with the whole eight in view, 3990-6066 px in close views; 0 px with WebGL off."""


def replay_screenshot(html, png, t: float | None = None, *, size=(1000, 700), extra_args=()) -> dict:
    """Screenshot of a replay page (at simulated time ``t`` [s], paused there; ``None``:
    wherever the animation is after the virtual-time budget) and its pixel counts:
    ``arm`` and ``object`` (:func:`arm_pixels`, :func:`object_pixels`), ``pixels`` (the
    window's), and ``visible``: whether both reach :data:`MIN_ARM_FRACTION` and
    :data:`MIN_OBJECT_FRACTION` (the 3-D view is drawn, not blank)."""
    page = f"{html}#t={t:g}" if t is not None else str(html)
    img = read_png(screenshot(page, png, size=size, extra_args=extra_args))
    n = img.shape[0] * img.shape[1]
    arm, obj = arm_pixels(img), object_pixels(img)
    return {"png": Path(png), "arm": arm, "object": obj, "pixels": n,
            "visible": arm >= MIN_ARM_FRACTION * n and obj >= MIN_OBJECT_FRACTION * n}
