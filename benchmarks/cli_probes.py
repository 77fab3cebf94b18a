#!/usr/bin/env python3
"""The command-line tools tried as a careful new user would: bad values, folders full of
someone's files, a dead scheduler, a truncated file, Ctrl-C, a kill, a read-only cache.

    python benchmarks/cli_probes.py                       # this checkout
    python benchmarks/cli_probes.py --repo /path/to/other/checkout --only out_dot,sigint

Every probe runs in a scratch folder against a fresh ``git clone`` of ``--repo`` (its code on
PYTHONPATH, its own empty cache), never against the checkout itself, so a probe that deletes
a folder deletes only scratch files. Prints a markdown table (probe, command, exit code,
the last line printed on stderr, PASS/FAIL against the contract of drake_tactile/cli.py) and
one JSON line. Needs root for the read-only cache probe (a read-only bind mount); takes
~5 min, most of it the probes that run short trials.
"""

import argparse
import hashlib
import json
import os
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable
QUICK = "--task ball --quick --strategies pid_low_gain"


def tree(root: Path) -> dict:
    out = {}
    for p in sorted(root.rglob("*")):
        if ".git" in p.relative_to(root).parts[:1]:
            continue
        out[p.relative_to(root).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None
    return out


def user_files(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "notes.txt").write_text("my notes\n")
    (folder / "sub").mkdir(exist_ok=True)
    (folder / "sub" / "data.csv").write_text("a,b\n1,2\n")
    return folder


class Probes:
    def __init__(self, repo: Path, scratch: Path):
        self.scratch, self.repo = scratch, repo
        self.clone = scratch / "clone"
        subprocess.run(["git", "clone", "-q", "--local", str(repo), str(self.clone)], check=True)
        self.env = dict(os.environ, PYTHONPATH=str(self.clone), DRAKE_TACTILE_LOG_DIR=str(scratch / "logs"),
                        MPLBACKEND="Agg")
        self.env.pop("LD_PRELOAD", None)

    def tool(self, name: str) -> str:
        return f"{PY} {self.clone / 'experiments' / name}.py"

    def run(self, cmd: str, cwd=None, env=None, timeout=600):
        t0 = time.perf_counter()
        try:
            r = subprocess.run(shlex.split(cmd), cwd=cwd or self.scratch, env=env or self.env, capture_output=True,
                               text=True, timeout=timeout)
            code, err = r.returncode, r.stderr
        except subprocess.TimeoutExpired as exc:
            code, err = "timeout", (exc.stderr or b"").decode() if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        return code, err, time.perf_counter() - t0


def last_line(err: str) -> str:
    lines = [line.strip() for line in err.strip().splitlines() if line.strip()]
    return lines[-1] if lines else ""


def one_line_error(code, err, expect_code=2) -> bool:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    return code == expect_code and len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in err


# ----------------------------------------------------------------------------- the probes
# Each returns (command shown, exit code, line printed, PASS/FAIL, note).


def probe_out_dot(P: Probes):
    project = user_files(P.scratch / "my_project")
    before = tree(project)
    cmd = f"{P.tool('run_diagram')} {QUICK} --out ."
    code, err, _ = P.run(cmd, cwd=project)
    same = tree(project) == before
    return ("cd my_project && run_diagram.py --quick ... --out .", code, last_line(err),
            one_line_error(code, err) and same, f"files byte-identical: {same} (sha256 of every file)")


def probe_out_user_folder(P: Probes):
    folder = user_files(P.scratch / "mine")
    before = tree(folder)
    code, err, _ = P.run(f"{P.tool('run_diagram')} {QUICK} --out {folder}")
    same = tree(folder) == before
    return ("run_diagram.py --quick ... --out mine/ (notes.txt, sub/data.csv)", code, last_line(err),
            one_line_error(code, err) and same, f"files byte-identical: {same}")


def probe_out_home(P: Probes):
    home = user_files(P.scratch / "home")
    before = tree(home)
    env = dict(P.env, HOME=str(home))
    code, err, _ = P.run(f"{P.tool('run_diagram')} {QUICK} --out {home}", env=env)
    same = tree(home) == before
    return ("HOME=scratch/home run_diagram.py --quick ... --out ~", code, last_line(err),
            one_line_error(code, err) and same, f"files byte-identical: {same}")


def probe_out_repo(P: Probes):
    before = tree(P.clone)
    git = (P.clone / ".git").is_dir()
    code, err, _ = P.run(f"{P.tool('run_diagram')} {QUICK} --out {P.clone}")
    same = tree(P.clone) == before and (P.clone / ".git").is_dir() == git
    note = f"files byte-identical: {same}"
    if not same:  # the clone is gone or changed: a new one for the other probes
        note += f" (.git left: {(P.clone / '.git').is_dir()}, files left: {len(tree(P.clone))} of {len(before)})"
        subprocess.run(["rm", "-rf", str(P.clone)])
        subprocess.run(["git", "clone", "-q", "--local", str(P.repo), str(P.clone)], check=True)
    return ("run_diagram.py --quick ... --out <the repository> (a clone)", code, last_line(err),
            one_line_error(code, err) and same, note)


def probe_out_above_git(P: Probes):
    parent = P.scratch / "parent"
    (parent / "project" / ".git").mkdir(parents=True)
    (parent / "project" / "code.py").write_text("x = 1\n")
    before = tree(parent)
    code, err, _ = P.run(f"{P.tool('run_diagram')} {QUICK} --out {parent}")
    same = tree(parent) == before
    return ("run_diagram.py --quick ... --out parent/ (holds project/.git)", code, last_line(err),
            one_line_error(code, err) and same, f"files byte-identical: {same}")


def _set_probe(assignment, *, expect=2, extra=""):
    def probe(P: Probes):
        out = P.scratch / f"out_{hashlib.sha1(assignment.encode()).hexdigest()[:8]}"
        code, err, wall = P.run(f"{P.tool('run_diagram')} {QUICK} {extra} --set '{assignment}' --out {out}")
        ok = one_line_error(code, err) if expect == 2 else (code == expect and "Traceback" not in err)
        if expect == 2:  # nothing written, and the line names the key
            ok = ok and not out.exists() and assignment.split("=")[0] in last_line(err)
        return (f"run_diagram.py --quick ... --set '{assignment}'", code, last_line(err), ok,
                f"{wall:.0f} s; expected exit {expect}" + (", the key named" if expect == 2 else ""))
    probe.__name__ = f"probe_set_{assignment}"
    return probe


def probe_sweep_grid(P: Probes):
    out = P.scratch / "sweep_grid"
    code, err, wall = P.run(f"{P.tool('sweep')} --task ball --strategies pid_low_gain --set test_steps=100 "
                            f"--set test_trajectories=[1.0] --workers 1 --no-progress "
                            f"--set disturbance.duration_s=0.1 --grid 'disturbance.force_N=[1e-1,0,0]' --out {out}")
    return ("sweep.py ... --set disturbance.duration_s=0.1 --grid 'disturbance.force_N=[1e-1,0,0]'", code, last_line(err),
            code == 0 and "Traceback" not in err, f"{wall:.0f} s; expected exit 0 (0.1 N is a valid push)")


def probe_sweep_typo(P: Probes):
    code, err, _ = P.run(f"{P.tool('sweep')} --task ball --grid trials=1 --config typo.yaml --out {P.scratch}/sw")
    return ("sweep.py --config typo.yaml", code, last_line(err), one_line_error(code, err), "")


def probe_sweep_scheduler(P: Probes):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code, err, wall = P.run(f"{P.tool('sweep')} --task ball --grid trials=1 --scheduler tcp://127.0.0.1:{port} "
                            f"--out {P.scratch}/sw2", timeout=120)
    return ("sweep.py --scheduler tcp://127.0.0.1:PORT (nothing listening)", code, last_line(err),
            one_line_error(code, err) and wall < 15, f"{wall:.1f} s")


def probe_replay_truncated(P: Probes):
    run = P.scratch / "run" / "traces"
    run.mkdir(parents=True)
    (run.parent / "config.yaml").write_text("task: ball\n")
    path = run / "truncated.npz"
    path.write_bytes(b"PK\x03\x04" + b"\0" * 20)
    code, err, _ = P.run(f"{P.tool('replay')} --trace {path}")
    return ("replay.py --trace truncated.npz", code, last_line(err), one_line_error(code, err), "")


def probe_sigint(P: Probes):
    out = P.scratch / "out_sigint"
    # 16 trials of 5000 steps: the trial stage outlasts the 3 s wait on a fast machine too
    cmd = (f"{P.tool('run_diagram')} --task ball --quick --strategies pid_low_gain,oracle --set data.workers=2 "
           f"--set test_steps=5000 --trials 8 --out {out}")
    # SIGINT's default action in the tool, as under a terminal (a probe run started in the
    # background inherits it ignored, and Python keeps an ignored SIGINT ignored)
    proc = subprocess.Popen(shlex.split(cmd), cwd=P.scratch, env=P.env, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen, deadline = "", time.time() + 300
    while "[3/4]" not in seen and time.time() < deadline and proc.poll() is None:
        seen += proc.stderr.readline()
    time.sleep(3.0)
    os.killpg(proc.pid, signal.SIGINT)
    rest = proc.stderr.read()
    code = proc.wait(timeout=60)
    clean = "Traceback" not in rest and not out.exists()
    return ("Ctrl-C (SIGINT to the process group) during the trials", code, last_line(rest),
            code == 130 and clean and len([ln for ln in rest.strip().splitlines() if ln.strip()]) <= 2,
            f"traceback printed: {'Traceback' in rest}; results folder written: {out.exists()}")


def probe_readonly_models(P: Probes):
    models = P.clone / ".cache" / "models"
    models.mkdir(parents=True, exist_ok=True)
    ro = subprocess.run(["mount", "--bind", "-o", "ro", str(models), str(models)], capture_output=True)
    if ro.returncode != 0:
        return ("read-only .cache/models", "-", "", False, "not run: cannot make a read-only bind mount (needs root)")
    try:
        code, err, _ = P.run(f"{P.tool('run_diagram')} --task ball --quick --strategies fixed_mass "
                             f"--out {P.scratch}/out_ro")
    finally:
        subprocess.run(["umount", str(models)])
    line = last_line(err)
    ok = code == 2 and str(models) in line and "Traceback" not in err
    tb = err[err.index("Traceback"):][:300].replace("\n", " | ") if "Traceback" in err else ""
    return ("read-only .cache/models (a read-only bind mount)", code, line, ok,
            "the line must name the cache" + (f"; printed: {tb}" if tb else ""))


def probe_empty_model_json(P: Probes):
    code, err, _ = P.run(f"{P.tool('run_diagram')} --task ball --quick --strategies fixed_mass --out {P.scratch}/o1")
    metas = sorted((P.clone / ".cache" / "models").glob("torque*.lwpr.json"))
    if code != 0 or not metas:
        return ("empty .lwpr.json", code, last_line(err), False, "the first run did not leave a cached model")
    metas[0].write_text("")
    code, err, _ = P.run(f"{P.tool('run_diagram')} --task ball --quick --strategies fixed_mass --out {P.scratch}/o2")
    line = next((ln.strip() for ln in err.splitlines() if "unusable" in ln), "")
    return ("an empty cached .lwpr.json", code, line, code == 0 and f"{metas[0]}:" in line,
            "the line must name the .json")


def probe_damaged_cell(P: Probes):
    out = P.scratch / "sweep_cell"
    cmd = (f"{P.tool('sweep')} --task ball --strategies pid_low_gain --set test_steps=50 --set test_trajectories=[1.0] "
           f"--workers 1 --no-progress --grid control.fixed_mass=0.03 --out {out}")
    code, err, _ = P.run(cmd)
    cells = sorted((out / "cells").glob("*.json"))
    if code != 0 or not cells:
        return ("damaged sweep cell", code, last_line(err), False, "the first sweep failed")
    cells[0].write_text(cells[0].read_text()[:40])
    code, err, _ = P.run(cmd)
    line = next((ln.strip() for ln in err.splitlines() if "damaged" in ln), "")
    return ("sweep rerun over a damaged cells/<id>.json", code, line, code == 0 and bool(line), "")


def probe_sigkill_orphans(P: Probes):
    cmd = (f"{P.tool('run_diagram')} --task ball --quick --strategies pid_low_gain,oracle --set data.workers=2 "
           f"--set test_steps=5000 --trials 8 --out {P.scratch}/out_kill")
    proc = subprocess.Popen(shlex.split(cmd), cwd=P.scratch, env=P.env, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    seen, deadline = "", time.time() + 300
    while "[3/4]" not in seen and time.time() < deadline and proc.poll() is None:
        seen += proc.stderr.readline()
    time.sleep(2.0)

    def session():
        ps = subprocess.run(["ps", "-o", "pid,stat", "--no-headers", "-g", str(proc.pid)], capture_output=True,
                            text=True).stdout.split("\n")
        return [p for p in ps if p.strip() and p.split()[1][0] != "Z"]

    before = len(session())  # the tool and its pool's processes, while the trials run
    proc.kill()
    proc.wait()
    t0, alive, first = time.time(), [], None
    while time.time() - t0 < 30:
        alive = session()
        first = first if first is not None else alive
        if not alive:
            break
        time.sleep(0.2)
    wall = time.time() - t0
    return ("SIGKILL of run_diagram during the trials", -9, f"{len(alive)} process(es) left after {wall:.1f} s",
            before > 2 and not alive and wall < 2.0,
            f"pool workers must stop with the parent (within 2 s); {before} process(es) before the kill, "
            f"first seen after: {first}")


def probe_modes(P: Probes):
    out = P.scratch / "sweep_modes"
    old = os.umask(0o022)
    try:
        code, err, _ = P.run(f"{P.tool('sweep')} --task ball --strategies fixed_mass --set test_steps=50 "
                             f"--set test_trajectories=[1.0] --set data.max_steps=200 --set learning.torque.n_epochs=1 "
                             f"--workers 1 --no-progress --grid control.fixed_mass=0.03 --out {out}")
    finally:
        os.umask(old)
    files = [out / "sweep.json", *sorted((out / "cells").glob("*.json"))[:1],
             *sorted((P.clone / ".cache" / "data").rglob("*.npz"))[:1],
             *sorted((P.clone / ".cache" / "models").glob("*.npz"))[:1]]
    modes = {f.name[:24]: oct(f.stat().st_mode & 0o777) for f in files if f.exists()}
    ok = code == 0 and len(modes) == 4 and all(m == "0o644" for m in modes.values())
    return ("file modes under umask 022 (sweep.json, a cell, a data file, a model)", code,
            ", ".join(f"{k}: {v}" for k, v in modes.items()), ok, "expected 0o644")



# ---------------------------------------------------------------------------- bounds, files, pool, messages
# Resource probes run under a small memory limit and a short timeout, and their process group
# is killed after it: a tool without its bound is stopped, never a real runaway.

LIMITED = "prlimit --as=4000000000 --nproc=400 --"
"""4 GB of address space and 400 processes for the resource probes."""


def _quick_run(P: Probes, task: str = "ball") -> Path:
    """A finished quick run of pid_low_gain and dynamics (traces, config.yaml), made once."""
    out = P.scratch / f"run_{task}"
    if not (out / "metrics.json").is_file():
        code, err, _ = P.run(f"{P.tool('run_diagram')} --task {task} --quick --strategies pid_low_gain,dynamics "
                             f"--out {out}")
        if code != 0:
            raise RuntimeError(f"the quick {task} run failed ({code}): {last_line(err)}")
    return out


def _trace(P: Probes, task: str = "ball") -> Path:
    return sorted((_quick_run(P, task) / "traces").glob("dynamics_*.npz"))[0]


def _run_group(P: Probes, cmd: str, timeout: float, cwd=None):
    """``cmd`` in its own process group, killed (the whole group) after ``timeout`` s;
    (exit code or "timeout", stderr, wall s, peak RSS [MB] of the group's processes)."""
    proc = subprocess.Popen(shlex.split(cmd), cwd=cwd or P.scratch, env=P.env, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    t0, peak, err = time.perf_counter(), 0.0, ""
    while proc.poll() is None and time.perf_counter() - t0 < timeout:
        ps = subprocess.run(["ps", "-o", "rss=", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()
        peak = max(peak, sum(int(x) for x in ps) / 1024)
        time.sleep(0.2)
    code = proc.poll()
    if code is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        code = "timeout"
    err = proc.stderr.read()
    return code, err, time.perf_counter() - t0, peak


def probe_replay_fps_huge(P: Probes):
    trace = _trace(P)
    code, err, wall, peak = _run_group(P, f"{LIMITED} {P.tool('replay')} --trace {trace} --fps 1e9 "
                                          f"--out {P.scratch}/x.html", timeout=60)
    return ("replay.py --trace T --fps 1e9 --out x.html", code, last_line(err),
            one_line_error(code, err) and wall < 20 and peak < 1024,
            f"{wall:.1f} s, peak {peak:.0f} MB (a bound, checked before any work)")


def probe_replay_fps_inf(P: Probes):
    code, err, wall, peak = _run_group(P, f"{LIMITED} {P.tool('replay')} --trace {_trace(P)} --fps inf "
                                          f"--out {P.scratch}/x.html", timeout=60)
    return ("replay.py --trace T --fps inf", code, last_line(err), one_line_error(code, err) and "--fps" in err,
            f"{wall:.1f} s, peak {peak:.0f} MB")


def probe_sweep_workers_huge(P: Probes):
    target = P.scratch / "a_file"
    target.write_text("mine\n")
    code, err, wall, peak = _run_group(P, f"{LIMITED} {P.tool('sweep')} --task ball --strategies pid_low_gain "
                                          f"--grid trials=1 --workers 10000 --out {target}", timeout=30)
    same = target.read_text() == "mine\n"
    return ("sweep.py ... --workers 10000 --out FILE", code, last_line(err),
            one_line_error(code, err) and "--workers" in err and wall < 15 and peak < 1024 and same,
            f"{wall:.1f} s, peak {peak:.0f} MB, the file byte-identical: {same}")


def probe_sweep_out_file_w1(P: Probes):
    target = P.scratch / "b_file"
    target.write_text("mine\n")
    code, err, wall, peak = _run_group(P, f"{P.tool('sweep')} --task ball --strategies pid_low_gain --grid trials=1 "
                                          f"--workers 1 --out {target}", timeout=120)
    same = target.read_text() == "mine\n"
    return ("sweep.py ... --workers 1 --out FILE", code, last_line(err),
            one_line_error(code, err) and wall < 8 and same, f"{wall:.1f} s (refused before any work: < 8 s)")


def probe_trials_huge(P: Probes):
    out = P.scratch / "out_trials"
    code, err, wall, _ = _run_group(P, f"{P.tool('run_diagram')} {QUICK} --trials 100000 --out {out}", timeout=60)
    return ("run_diagram.py --quick ... --trials 100000", code, last_line(err),
            one_line_error(code, err) and "trials" in last_line(err) and not out.exists(), f"{wall:.1f} s")


def probe_masses_huge(P: Probes):
    code, err, wall, _ = _run_group(P, f"{P.tool('collect_data')} --task ball --masses 1e9 --set data.max_steps=50 "
                                       f"--out {P.scratch}/data_huge", timeout=60)
    return ("collect_data.py --masses 1e9", code, last_line(err),
            one_line_error(code, err) and "--masses" in err and not (P.scratch / "data_huge").exists(),
            f"{wall:.1f} s")


def probe_push_after_end(P: Probes):
    out = P.scratch / "out_push_end"
    code, err, wall = P.run(f"{P.tool('run_diagram')} {QUICK} --set disturbance.start_s=100 "
                            f"--set disturbance.force_N=[0.3,0,0] --set disturbance.duration_s=0.1 --out {out}")
    return ("run_diagram.py --quick ... --set disturbance.start_s=100 (a 0.4 s trial)", code, last_line(err),
            one_line_error(code, err) and "disturbance.start_s" in err and not out.exists(), f"{wall:.1f} s")


def _model_files(P: Probes, pattern: str) -> list[Path]:
    return sorted((P.clone / ".cache" / "models").glob(pattern))


def _eval_probe(content: str, label: str):
    def probe(P: Probes):
        _quick_run(P)
        evals = _model_files(P, "torque*.eval_*.json")
        if not evals:
            return (label, "-", "", False, "the quick run left no evaluation file")
        evals[0].write_text(content)
        out = P.scratch / f"out_eval_{hashlib.sha1(content.encode()).hexdigest()[:6]}"
        code, err, _ = P.run(f"{P.tool('run_diagram')} --task ball --quick --strategies pid_low_gain,dynamics "
                             f"--out {out}")
        line = next((ln.strip() for ln in err.splitlines() if "unusable" in ln and evals[0].name in ln), "")
        metrics = json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").is_file() else {}
        whole = [v.get("nmse_whole_trajectory") for v in metrics.get("regression", {}).values()]
        finite = bool(whole) and all(isinstance(w, list) and all(isinstance(x, float) for x in w) for w in whole)
        return (label, code, line or last_line(err), code == 0 and bool(line) and finite,
                f"reported and recomputed: {bool(line)}; every nmse_whole_trajectory finite: {finite}")
    probe.__name__ = "probe_eval_" + label
    return probe


def probe_nan_data(P: Probes):
    """A cached recording whose torques are 1e200 times too large, its digest updated: the
    first run names it as damaged and records it again (it then finishes, page included);
    the second finds everything cached and recomputes nothing (no retrain loop)."""
    import io

    import numpy as np

    # A cache of its own, so that every recording in it is one this command reads.
    env = dict(P.env, DRAKE_TACTILE_CACHE=str(P.scratch / "nan_cache"))
    cmd = f"{P.tool('run_diagram')} --task ball --quick --strategies pid_low_gain,dynamics"
    code, err, _ = P.run(f"{cmd} --out {P.scratch}/out_nan_first", env=env)
    if code != 0:
        return ("torques x 1e200 in a cached recording", code, last_line(err), False, "the first run failed")
    files = sorted((P.scratch / "nan_cache" / "data").glob("ball_m0.0050_*.npz"))
    if not files:
        return ("torques x 1e200 in a cached recording", "-", "", False, "no cached recording")
    path = files[0]
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["tau"] = arrays["tau"] * 1e200
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["npz_sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    meta["bytes"] = len(buf.getvalue())
    path.with_suffix(".json").write_text(json.dumps(meta))
    runs = []
    for k in range(2):
        runs.append(P.run(f"{cmd} --out {P.scratch}/out_nan{k}", env=env))
    (c1, e1, _), (c2, e2, _) = runs
    named = next((ln.strip() for ln in e1.splitlines() if path.name in ln and "again" in ln), "")
    redone = [ln.strip() for ln in e2.splitlines() if "unusable" in ln or "again" in ln or "retrain" in ln]
    ok = c1 == 0 and c2 == 0 and bool(named) and not redone and "Traceback" not in e1 + e2
    return ("a cached recording with torques x 1e200 (digest updated), run twice", [c1, c2], named or last_line(e1),
            ok, f"named and recorded again in the first run: {bool(named)}; recomputed in the second: {redone[:1]}")


def probe_replay_tmp_symlink(P: Probes):
    trace = _trace(P)
    folder = P.scratch / "symlinked"
    folder.mkdir(exist_ok=True)
    victim = folder / "victim.txt"
    victim.write_text("precious\n")
    (folder / "x.html.tmp").symlink_to(victim)
    code, err, _ = P.run(f"{P.tool('replay')} --trace {trace} --out {folder / 'x.html'}")
    out = folder / "x.html"
    intact = victim.read_text() == "precious\n"
    regular = out.is_file() and not out.is_symlink()
    return ("replay.py --out x.html with x.html.tmp -> victim.txt", code, last_line(err), code == 0 and intact and regular,
            f"victim byte-identical: {intact}; x.html a regular file: {regular}")


def probe_replay_out_dir(P: Probes):
    folder = user_files(P.scratch / "a_folder")
    before = tree(folder.parent)
    code, err, wall = P.run(f"{P.tool('replay')} --trace {_trace(P)} --out {folder}")
    same = tree(folder.parent) == before
    return ("replay.py --out DIR (an existing folder)", code, last_line(err), one_line_error(code, err) and same,
            f"{wall:.1f} s; nothing left beside it: {same}")


def probe_replay_out_foreign(P: Probes):
    notes = P.scratch / "notes.txt"
    notes.write_text("my notes\n")
    code, err, _ = P.run(f"{P.tool('replay')} --trace {_trace(P)} --out {notes}")
    same = notes.read_text() == "my notes\n"
    return ("replay.py --out notes.txt (a file that is not a replay)", code, last_line(err),
            one_line_error(code, err) and same, f"notes.txt byte-identical: {same}")


def probe_out_symlink(P: Probes):
    target = P.scratch / "link_target"
    target.mkdir()
    link = P.scratch / "LINK"
    link.symlink_to(target)
    code, err, _ = P.run(f"{P.tool('run_diagram')} {QUICK} --out {link}")
    left = sorted(p.name for p in P.scratch.iterdir() if p.name.startswith((".LINK", ".link_target")))
    ok = code == 0 and link.is_symlink() and (target / "metrics.json").is_file() and not left
    return ("run_diagram.py --quick ... --out LINK (a symlink to an empty folder)", code, last_line(err), ok,
            f"LINK still a link: {link.is_symlink()}; the run in its target: {(target / 'metrics.json').is_file()}; "
            f"left behind: {left}")


def probe_lwpr_save_mode(P: Probes):
    script = ("import os, sys, numpy as np; os.umask(0o022); from drake_tactile.lwpr import LWPR; "
              "m = LWPR(n_epochs=1).fit(np.random.default_rng(0).random((50, 2)), np.zeros(50)); "
              "m.save(sys.argv[1]); print(oct(os.stat(sys.argv[1]).st_mode & 0o777))")
    path = P.scratch / "model.lwpr.npz"
    r = subprocess.run([PY, "-c", script, str(path)], env=P.env, capture_output=True, text=True, timeout=120)
    mode = r.stdout.strip()
    return ("LWPR.save under umask 022", r.returncode, mode or last_line(r.stderr), mode == "0o644", "expected 0o644")


def _signal_early(sig, label, delays=(0.1, 0.4, 0.8, 1.2, 1.8, 2.5)):
    """``sig`` at several moments after the run's first line, while its pool starts and its
    workers import (each moment one run): every run must end with one line and exit 130."""
    def once(P: Probes, delay: float):
        out = P.scratch / f"out_early_{sig}_{delay:g}"
        cmd = f"{P.tool('run_diagram')} --task ball --quick --strategies pid_low_gain --set data.workers=2 --out {out}"
        proc = subprocess.Popen(shlex.split(cmd), cwd=P.scratch, env=P.env, stderr=subprocess.PIPE, text=True,
                                start_new_session=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        seen, deadline = "", time.time() + 120
        while "running with" not in seen and time.time() < deadline and proc.poll() is None:
            seen += proc.stderr.readline()
        time.sleep(delay)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # Ctrl-C: the whole foreground process group
        else:
            proc.send_signal(sig)
        rest = proc.stderr.read()
        code = proc.wait(timeout=60)
        lines = [ln for ln in rest.splitlines() if ln.strip() and not ln.startswith(" ")]  # notes are indented
        leftovers = sorted(p.name for p in P.scratch.iterdir() if p.name.startswith(f".{out.name}"))
        ok = code == 130 and "Traceback" not in rest and len(lines) == 1 and not leftovers and not out.exists()
        return ok, code, lines, leftovers, "Traceback" in rest

    def probe(P: Probes):
        runs = [(d, *once(P, d)) for d in delays]
        bad = [r for r in runs if not r[1]]
        last = runs[-1] if not bad else bad[0]
        return (label, last[2], last[3][-1] if last[3] else "", not bad,
                f"{len(runs) - len(bad)} of {len(runs)} runs clean (signal {', '.join(f'{d:g}' for d in delays)} s "
                f"after the first line)" + ("" if not bad else f"; at {bad[0][0]:g} s: exit {bad[0][2]}, "
                f"{len(bad[0][3])} lines ({' / '.join(ln[:50] for ln in bad[0][3][:3])}), traceback {bad[0][5]}, "
                f"left {bad[0][4]}"))
    probe.__name__ = f"probe_early_{sig}"
    return probe


def probe_sighup(P: Probes):
    out = P.scratch / "out_hup"
    cmd = (f"{P.tool('run_diagram')} --task ball --quick --strategies pid_low_gain,oracle --set data.workers=1 "
           f"--set test_steps=3000 --trials 4 --out {out}")
    proc = subprocess.Popen(shlex.split(cmd), cwd=P.scratch, env=P.env, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    seen, deadline = "", time.time() + 300
    while "[3/4]" not in seen and time.time() < deadline and proc.poll() is None:
        seen += proc.stderr.readline()
    time.sleep(1.0)
    proc.send_signal(signal.SIGHUP)
    rest = proc.stderr.read()
    code = proc.wait(timeout=60)
    leftovers = sorted(p.name for p in P.scratch.iterdir() if p.name.startswith(f".{out.name}"))
    return ("SIGHUP during the trials (the terminal closed)", code, last_line(rest),
            code == 130 and not leftovers and not out.exists() and "Traceback" not in rest, f"left behind: {leftovers}")


def probe_replay_mismatch(P: Probes):
    trace = _trace(P, "dumbbell")
    config = _quick_run(P, "ball") / "config.yaml"
    code, err, _ = P.run(f"{P.tool('replay')} --trace {trace} --config {config} --out {P.scratch}/mm.html")
    return ("replay.py --trace <dumbbell trace> --config <ball config.yaml>", code, last_line(err),
            one_line_error(code, err) and not (P.scratch / "mm.html").exists(), "")


def probe_claims_realistic_ideal(P: Probes):
    run = _quick_run(P)
    code, err, _ = P.run(f"{P.tool('claims_table')} {run} --realistic {run}")
    return ("claims_table.py A --realistic A (A: ideal sensing)", code, last_line(err),
            one_line_error(code, err) and "--realistic" in err, "")


def probe_claims_twice(P: Probes):
    run = _quick_run(P)
    code, err, _ = P.run(f"{P.tool('claims_table')} {run} {run}")
    return ("claims_table.py A A", code, last_line(err), one_line_error(code, err) and "twice" in err, "")


def probe_compare_disjoint(P: Probes):
    code, err, _ = P.run(f"{P.tool('compare_runs')} {_quick_run(P, 'ball')} {_quick_run(P, 'dumbbell')}")
    return ("compare_runs.py BALL DUMBBELL", code, last_line(err), one_line_error(code, err), "")


def probe_config_duplicate_key(P: Probes):
    cfg = P.scratch / "dup.yaml"
    cfg.write_text("task: ball\nseed: 1\nseed: 2\n")
    code, err, _ = P.run(f"{P.tool('run_diagram')} --config {cfg} --check")
    return ("run_diagram.py --config (seed: 1, then seed: 2)", code, last_line(err),
            one_line_error(code, err) and "seed" in err and "duplicate" in err.lower(), "")


def _config_not_file(kind):
    def probe(P: Probes):
        if kind == "folder":
            target = P.scratch / "cfg_dir"
            target.mkdir(exist_ok=True)
        elif kind == "fifo":
            target = P.scratch / "cfg_fifo"
            if not target.exists():
                os.mkfifo(target)
        else:
            target = Path(kind)
        code, err, wall = P.run(f"{P.tool('run_diagram')} --config {target} --check", timeout=30)
        line = last_line(err)
        return (f"run_diagram.py --config {kind}", code, line,
                one_line_error(code, err) and "not found" not in line and wall < 15, f"{wall:.1f} s")
    probe.__name__ = f"probe_config_{kind}"
    return probe


def probe_out_under_file(P: Probes):
    f = P.scratch / "F"
    f.write_text("x\n")
    code, err, _ = P.run(f"{P.tool('run_diagram')} {QUICK} --out {f}/sub")
    line = last_line(err)
    return ("run_diagram.py --quick ... --out F/sub (F a file)", code, line,
            one_line_error(code, err) and "File exists" not in line and "not a folder" in line, "")


def probe_sweep_grid_empty(P: Probes):
    code, err, _ = P.run(f"{P.tool('sweep')} --task ball --grid 'sensing.tactile_noise_std=' --out {P.scratch}/sw3")
    return ("sweep.py --grid 'sensing.tactile_noise_std='", code, last_line(err),
            one_line_error(code, err) and "sensing.tactile_noise_std" in err, "")


def probe_inspect_masses(P: Probes):
    code, err, _ = P.run(f"{P.tool('inspect_maps')} --task ball --masses abc")
    return ("inspect_maps.py --masses abc", code, last_line(err), one_line_error(code, err) and "--masses" in err, "")

PROBES = {
    "out_dot": probe_out_dot, "out_user_folder": probe_out_user_folder, "out_home": probe_out_home,
    "out_repo": probe_out_repo, "out_above_git": probe_out_above_git,
    "test_steps": _set_probe("test_steps=-5"), "schedule_start": _set_probe("schedule.start=-0.5"),
    "object_loss_nan": _set_probe("control.object_loss_m=nan"),
    "force_1e-1": _set_probe("disturbance.force_N=[1e-1,0,0]", expect=0, extra="--set disturbance.duration_s=0.1"),
    "force_1e9": _set_probe("disturbance.force_N=[1e9,0,0]"),
    "force_nan": _set_probe("disturbance.force_N=[nan,0,0]"),
    "sweep_grid": probe_sweep_grid, "sweep_typo": probe_sweep_typo, "sweep_scheduler": probe_sweep_scheduler,
    "replay_truncated": probe_replay_truncated, "sigint": probe_sigint,
    "readonly_models": probe_readonly_models, "empty_model_json": probe_empty_model_json,
    "trajectory_names": _set_probe("test_trajectories=[big]"),
    "damaged_cell": probe_damaged_cell, "sigkill_orphans": probe_sigkill_orphans, "modes": probe_modes,
    "replay_fps_huge": probe_replay_fps_huge, "replay_fps_inf": probe_replay_fps_inf,
    "sweep_workers_huge": probe_sweep_workers_huge, "sweep_out_file_w1": probe_sweep_out_file_w1,
    "trials_huge": probe_trials_huge, "masses_huge": probe_masses_huge, "push_after_end": probe_push_after_end,
    "nan_data": probe_nan_data, "eval_json_list": _eval_probe("[]", "cached evaluation file holding []"),
    "eval_json_nan": _eval_probe('{"nmse": [NaN, NaN, NaN]}', "cached evaluation file holding NaNs"),
    "replay_tmp_symlink": probe_replay_tmp_symlink, "replay_out_dir": probe_replay_out_dir,
    "replay_out_foreign": probe_replay_out_foreign, "out_symlink": probe_out_symlink,
    "lwpr_save_mode": probe_lwpr_save_mode,
    "sigint_early": _signal_early(signal.SIGINT, "Ctrl-C while the pool starts"),
    "sigterm_early": _signal_early(signal.SIGTERM, "SIGTERM while the pool starts"),
    "sighup": probe_sighup, "replay_mismatch": probe_replay_mismatch,
    "claims_realistic_ideal": probe_claims_realistic_ideal, "claims_twice": probe_claims_twice,
    "compare_disjoint": probe_compare_disjoint, "config_duplicate_key": probe_config_duplicate_key,
    "config_folder": _config_not_file("folder"), "config_fifo": _config_not_file("fifo"),
    "config_dev_zero": _config_not_file("/dev/zero"), "config_dev_null": _config_not_file("/dev/null"),
    "out_under_file": probe_out_under_file, "sweep_grid_empty": probe_sweep_grid_empty,
    "inspect_masses": probe_inspect_masses,
}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repo", default=str(Path(__file__).resolve().parent.parent),
                   help="the checkout to probe (cloned; default: this one)")
    p.add_argument("--only", help="comma-separated probe names (default: all): " + ", ".join(PROBES))
    args = p.parse_args()
    names = [n.strip() for n in args.only.split(",")] if args.only else list(PROBES)
    unknown = [n for n in names if n not in PROBES]
    if unknown:
        print(f"error: unknown probes {unknown}; valid: {', '.join(PROBES)}", file=sys.stderr)
        return 2
    commit = subprocess.run(["git", "-C", args.repo, "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    rows = []
    with tempfile.TemporaryDirectory(prefix="cli_probes-") as tmp:
        P = Probes(Path(args.repo), Path(tmp))
        for name in names:
            print(f"probe {name} ...", file=sys.stderr, flush=True)
            try:
                cmd, code, line, ok, note = PROBES[name](P)
            except Exception as err:  # noqa: BLE001 - a probe that breaks is a FAIL row
                cmd, code, line, ok, note = name, "-", f"{type(err).__name__}: {err}", False, "probe raised"
                if not P.clone.exists():
                    subprocess.run(["git", "clone", "-q", "--local", args.repo, str(P.clone)], check=True)
            rows.append({"probe": name, "command": cmd, "exit": code, "line": line, "pass": bool(ok), "note": note})
    print(f"commit {commit}\n")
    print("| probe | command | exit | line printed | verdict | note |\n| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        line = r["line"].replace("|", "\\|")
        line = line if len(line) < 160 else line[:157] + "..."
        print(f"| {r['probe']} | `{r['command']}` | {r['exit']} | {line} | {'PASS' if r['pass'] else 'FAIL'} | "
              f"{r['note']} |")
    print(json.dumps({"commit": commit, "passed": sum(r["pass"] for r in rows), "probes": len(rows), "rows": rows}))
    return 0 if all(r["pass"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
