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
                            f"--grid 'disturbance.force_N=[1e-1,0,0]' --out {out}")
    return ("sweep.py ... --grid 'disturbance.force_N=[1e-1,0,0]'", code, last_line(err),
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


PROBES = {
    "out_dot": probe_out_dot, "out_user_folder": probe_out_user_folder, "out_home": probe_out_home,
    "out_repo": probe_out_repo, "out_above_git": probe_out_above_git,
    "test_steps": _set_probe("test_steps=-5"), "schedule_start": _set_probe("schedule.start=-0.5"),
    "object_loss_nan": _set_probe("control.object_loss_m=nan"),
    "force_1e-1": _set_probe("disturbance.force_N=[1e-1,0,0]", expect=0),
    "force_1e9": _set_probe("disturbance.force_N=[1e9,0,0]"),
    "force_nan": _set_probe("disturbance.force_N=[nan,0,0]"),
    "sweep_grid": probe_sweep_grid, "sweep_typo": probe_sweep_typo, "sweep_scheduler": probe_sweep_scheduler,
    "replay_truncated": probe_replay_truncated, "sigint": probe_sigint,
    "readonly_models": probe_readonly_models, "empty_model_json": probe_empty_model_json,
    "trajectory_names": _set_probe("test_trajectories=[big]"),
    "damaged_cell": probe_damaged_cell, "sigkill_orphans": probe_sigkill_orphans, "modes": probe_modes,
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
