"""A replay and the results page in a real browser (headless Chromium, WebGL by SwiftShader).

The traces come from short real trials (200 steps of ``pid_low_gain``, which needs no
learned model); the results folder from a real ``run_experiment`` of that strategy. Set
``DRAKE_TACTILE_KEEP_SCREENSHOTS=DIR`` to keep the screenshots in DIR.
"""

import html
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from drake_tactile.browser import (
    dump_dom,
    find_chromium,
    pixels_unlike,
    read_png,
    replay_screenshot,
    screenshot,
)

_LOAD_PROBE = """<script>
window.addEventListener("load", function () {
  for (const img of document.images) img.setAttribute("data-natural-width", String(img.naturalWidth));
});
</script>"""


def page_images(index_html, *, virtual_time_ms: int = 3000) -> tuple[str, list[tuple[str, int]]]:
    """Opens a results page and returns (its DOM after load, [(img src, natural width in px)]):
    a copy of the page with a probe that records each image's ``naturalWidth`` (0 for an
    image that did not load) is opened from the same folder, so relative links resolve as
    they do for the page itself; the copy is removed afterwards."""
    index_html = Path(index_html)
    probe = index_html.with_name(f".probe_{index_html.name}")
    text = index_html.read_text()
    pos = text.rfind("</body>")
    probe.write_text((text[:pos] + _LOAD_PROBE + text[pos:]) if pos >= 0 else text + _LOAD_PROBE)
    try:
        dom = dump_dom(probe, virtual_time_ms=virtual_time_ms)
    finally:
        probe.unlink(missing_ok=True)
    images = []
    for tag in re.findall(r"<img\b[^>]*>", dom):
        src = re.search(r'\bsrc="([^"]*)"', tag)
        width = re.search(r'\bdata-natural-width="(\d+)"', tag)
        images.append((src.group(1) if src else "", int(width.group(1)) if width else 0))
    return dom, images


pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="headless Chromium is not installed (Debian/Ubuntu: apt-get install chromium; or set $CHROMIUM): "
           "the browser tests need a real browser")

STEPS = 200


def _keep(png: Path) -> None:
    keep = os.environ.get("DRAKE_TACTILE_KEEP_SCREENSHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(png, Path(keep) / png.name)


def _readout_at(page: Path, t: float) -> str:
    """The overlay's readout text as the browser rendered it after opening ``page`` at
    ``#t=t``. The page seeks once Meshcat has loaded the animation, which on a loaded machine
    can take longer than the first dump's budget of virtual time: a readout still at t 0 is
    dumped again with more (the readout's time is asserted by the callers)."""
    for budget_ms in (8000, 20000, 40000):
        dom = dump_dom(f"{page}#t={t}", virtual_time_ms=budget_ms)
        m = re.search(r'<div id="replay-readout"[^>]*>(.*?)</div>', dom, re.S)
        assert m, "no readout in the rendered page"
        text = html.unescape(re.sub(r"<[^>]+>", "", m.group(1)))
        if not text.startswith("t 0.00 s"):
            break
    return text


@pytest.fixture(scope="module")
def ball_run(tmp_path_factory):
    """A real (short) run of the experiment with replays and the results page."""
    from drake_tactile.config import ExperimentConfig
    from drake_tactile.experiment import run_experiment
    from drake_tactile.page import write_index
    from drake_tactile.replay import write_replays

    out = tmp_path_factory.mktemp("ball_run")
    config = ExperimentConfig(task="ball", strategies=["pid_low_gain"], trials=1, test_steps=STEPS,
                              test_trajectories=[1.0])
    run_experiment(config, out)
    write_replays(out, ["pid_low_gain"], progress=False)
    write_index(out)
    return out


def test_ball_replay_draws_the_arm_and_the_ball(ball_run, tmp_path):
    page = ball_run / "replays" / "pid_low_gain_traj1_trial0.html"
    shot = replay_screenshot(page, tmp_path / "replay_ball_short.png", t=0.1)
    _keep(shot["png"])
    assert shot["visible"], shot
    # The same page with WebGL switched off shows neither: the pixels counted above are the 3-D view's.
    blank = replay_screenshot(page, tmp_path / "replay_ball_no_webgl.png", t=0.1, extra_args=["--disable-3d-apis"])
    assert blank["arm"] == 0 and blank["object"] == 0, blank


def test_replay_opens_paused_at_the_requested_time(ball_run):
    # The overlay's readout, as the browser rendered it after seeking to t = 0.1 s, against
    # the saved trace's sample at that time.
    page = ball_run / "replays" / "pid_low_gain_traj1_trial0.html"
    text = _readout_at(page, 0.1)
    got = re.match(r"t ([\d.]+) s · mass ([\d.]+) · hand error ([\d.]+) mm", text)
    assert got, text
    with np.load(ball_run / "traces" / "pid_low_gain_traj1_trial0.npz") as d:
        k = int(np.argmin(np.abs(d["t"] - 0.1)))
        mass, err_mm = d["m_true"][k], np.linalg.norm(d["p"][k] - d["p_d"][k]) * 1e3
    assert float(got.group(1)) == pytest.approx(0.1)
    assert float(got.group(2)) == pytest.approx(mass, abs=6e-5)
    assert float(got.group(3)) == pytest.approx(err_mm, abs=6e-3)


def _short_replay_shown(task: str, tmp_path: Path, t: float = 0.15):
    """(page, trace) of a short pid_low_gain trial of ``task``, its replay written and its
    screenshot at ``t`` asserted visible (the 3-D view drew the arm and the object)."""
    from drake_tactile.config import ExperimentConfig
    from drake_tactile.resolve import resolve
    from drake_tactile.trials import run_test_trial
    from drake_tactile.replay import write_replay
    from drake_tactile.strategies import Models

    config = resolve(ExperimentConfig(task=task, test_steps=STEPS))
    _, trace = run_test_trial(config, Models(), "pid_low_gain", config.test_trajectories[0], 0)
    page = write_replay(trace, config, tmp_path / f"{task}.html", title=f"{task} test")
    shot = replay_screenshot(page, tmp_path / f"replay_{task}_short.png", t=t)
    _keep(shot["png"])
    assert shot["visible"], shot
    return page, trace


def test_dumbbell_replay_draws_the_arm_and_both_balls(tmp_path):
    _short_replay_shown("dumbbell", tmp_path)


def test_sliding_weight_replay_draws_the_weight_where_the_trace_has_it(tmp_path):
    # The readout's weight position, as the browser rendered it, against the trace's shift
    # at that time.
    from drake_tactile.tasks import task_spec

    page, trace = _short_replay_shown("sliding_weight", tmp_path)
    text = _readout_at(page, 0.15)
    assert text.startswith("t 0.1"), text  # the frame nearest 0.15 s (0.14 or 0.16)
    got = re.search(r"weight at (\d+) mm", text)
    assert got, text
    # The frame shown is the replay's (50 frames a second) nearest 0.15 s: the weight's
    # position at a sample within one frame of it, rounded to the mm.
    travel = task_spec("sliding_weight").distribution.travel  # the shift is its fraction of the rod
    near = np.abs(trace["t"][:len(trace["shift"])] - 0.15) <= 1 / 50
    mm = trace["shift"][near] * travel * 1e3
    assert mm.min() > 0
    assert mm.min() - 0.5 <= float(got.group(1)) <= mm.max() + 0.5, (got.group(1), mm.min(), mm.max())


def test_results_page_shows_tables_figures_diagrams_and_replays(ball_run, tmp_path):
    import json

    dom, images = page_images(ball_run / "index.html")
    summary = re.search(r'<table id="summary">(.*?)</table>', dom, re.S)
    assert summary, "no summary table"
    n_rows = len(json.loads((ball_run / "metrics.json").read_text())["summary"])
    assert summary.group(1).count("<tr>") == n_rows + 1  # + the header
    assert "pid_low_gain" in summary.group(1)
    expected = {p.name for p in ball_run.glob("*.png")} | {f"diagrams/{p.name}" for p in (ball_run / "diagrams").glob("*.svg")}
    assert expected and {src for src, _ in images} == expected
    assert all(width > 0 for _, width in images), images  # every image loaded
    assert 'href="replays/pid_low_gain_traj1_trial0.html"' in dom
    png = screenshot(ball_run / "index.html", tmp_path / "results_page_short.png", size=(1100, 1400))
    _keep(png)
    img = read_png(png)
    # Measured at this size: 3.9 % non-white pixels; 1.7 % for the same page with its images missing.
    assert pixels_unlike(img, (255, 255, 255), tol=30).mean() > 0.03
