"""drake_tactile.allocator: the CLI's re-execution on a faster malloc, and that it leaves the
simulation's numbers unchanged."""

import os
import subprocess
import sys

import pytest

from drake_tactile import allocator
from drake_tactile.allocator import CANDIDATES, find_allocator

# Which candidates this machine has, by looking at the files (not through find_allocator).
INSTALLED = [(name, os.path.join(d, soname)) for name, soname in CANDIDATES for d in allocator._LIB_DIRS
             if os.path.isfile(os.path.join(d, soname))]

PROBE = """
import os, sys
from drake_tactile.allocator import preload_fast_allocator, active_allocator
if __name__ == "__main__":
    print("start", flush=True)
    preload_fast_allocator()
import multiprocessing
def child(_):
    from drake_tactile.allocator import active_allocator
    return active_allocator()
if __name__ == "__main__":
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        kid = pool.map(child, [0])[0]
    print(active_allocator(), kid, os.environ.get("LD_PRELOAD", "-"))
"""


def _probe(tmp_path, choice):
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    env = {k: v for k, v in os.environ.items() if not k.startswith("DRAKE_TACTILE_ALLOCATOR") and k != "LD_PRELOAD"}
    if choice is not None:
        env[allocator.ENV] = choice
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.split("\n")
    return lines.count("start"), lines[-2].split(" "), proc.stderr


def test_choices_and_bad_values():
    assert find_allocator("system") is None
    with pytest.raises(ValueError, match="expected auto, system"):
        find_allocator("tcmallocc")
    with pytest.raises(ValueError, match="no such file"):
        find_allocator("/nonexistent/libfast.so")
    for name, soname in CANDIDATES:
        here = [path for n, path in INSTALLED if n == name]
        if here:
            assert find_allocator(name) == here[0]
        else:
            with pytest.raises(FileNotFoundError, match=soname):
                find_allocator(name)
    assert find_allocator("auto") == (INSTALLED[0][1] if INSTALLED else None)


def test_auto_reexecutes_once_and_children_inherit(tmp_path):
    starts, (parent, child, preload), _ = _probe(tmp_path, None)
    if INSTALLED:
        soname = os.path.basename(INSTALLED[0][1])
        # The script's first line ran twice: before and after the re-execution.
        assert (starts, parent, child, preload) == (2, soname, soname, INSTALLED[0][1])
    else:
        assert (starts, parent, child, preload) == (1, "system", "system", "-")


def test_system_and_bad_choice_do_not_reexecute(tmp_path):
    assert _probe(tmp_path, "system")[:2] == (1, ["system", "system", "-"])
    starts, out, err = _probe(tmp_path, "nosuch")
    assert (starts, out) == (1, ["system", "system", "-"]) and "using the system allocator" in err


STATION = """
import hashlib, sys
from drake_tactile.allocator import preload_fast_allocator, active_allocator
preload_fast_allocator()
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from drake_tactile.config import ExperimentConfig
from drake_tactile.resolve import resolve
from drake_tactile.simulation import run_trial
from drake_tactile.station import make_station
from drake_tactile.trajectories import joint_trajectory
cfg = resolve(ExperimentConfig(task="dumbbell"))
jt = joint_trajectory(cfg.task, cfg.test_trajectories[0], cfg.trajectory)
builder = DiagramBuilder()
station = make_station(builder, cfg.scene, cfg.sensing)
logs = [LogVectorOutput(station.GetOutputPort(p), builder) for p in ("arm.sample", "tactile.s", "arm.torque_measured")]
sim = Simulator(builder.Build())
ctx = sim.get_mutable_context()
hold = station.reset(ctx, jt.q0(), 0.03, seed=7)
station.GetInputPort("arm.actuation").FixValue(station.system.GetMyMutableContextFromRoot(ctx), hold)
sim.Initialize()
run_trial(sim, station, 300, lambda k, t: 0.03 + 1e-5 * k)
digest = hashlib.sha256(b"".join(log.FindLog(ctx).data().tobytes() for log in logs)).hexdigest()
print(active_allocator(), digest)
"""


@pytest.mark.skipif(not INSTALLED, reason="no faster allocator installed (Debian: apt-get install libmimalloc2.0)")
def test_same_numbers_on_either_allocator(tmp_path):
    # 300 noisy steps of the dumbbell station (contact, swing, mass change, every sensing
    # noise): the logged samples, pads and torques are the same bytes on both allocators.
    script = tmp_path / "station.py"
    script.write_text(STATION)
    out = {}
    for choice in ("system", "auto"):
        env = dict(os.environ, **{allocator.ENV: choice})
        env.pop("LD_PRELOAD", None)
        env.pop(allocator._MARK, None)
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        out[choice] = proc.stdout.split()
    assert out["system"][0] == "system" and out["auto"][0] == os.path.basename(INSTALLED[0][1])
    assert out["system"][1] == out["auto"][1]
