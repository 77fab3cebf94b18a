"""drake_tactile/pool.py: the run's one process pool (Dask). In this process for one worker,
a LocalCluster otherwise: the same results, the shared objects sent once, workers that
ignore Ctrl-C and die with a killed tool, and an unreachable scheduler named before any work."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drake_tactile.errors import InputError
from drake_tactile.pool import Pool, check_scheduler

REPO = Path(__file__).resolve().parent.parent


def _affine(x, scale, offset):
    return scale["k"] * x + offset


def _where(_):
    return os.getpid(), signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_one_worker_runs_here_in_order():
    with Pool(1) as pool:
        assert not pool.parallel and pool.size == 1
        assert list(pool.map_unordered(_affine, [3, 1, 2], {"k": 10}, 5)) == [35, 15, 25]
        assert {pid for pid, _ in pool.map_unordered(_where, range(3))} == {os.getpid()}
        with pytest.raises(RuntimeError, match="needs Dask workers"):
            pool.submit(_affine, 1, {"k": 1}, 0)


def test_a_local_cluster_gives_the_same_results_in_its_own_processes():
    items = list(range(12))
    with Pool(2) as pool:
        assert pool.parallel and pool.size == 2
        got = list(pool.map_unordered(_affine, items, {"k": 10}, 5))
        where = list(pool.map_unordered(_where, range(6)))
        assert pool.submit(_affine, 4, {"k": 2}, 1).result() == 9
    assert sorted(got) == [10 * x + 5 for x in items]
    pids = {pid for pid, _ in where}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert all(ignores_sigint for _, ignores_sigint in where)  # Ctrl-C goes to the tool only


def test_bad_worker_counts_are_refused():
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="workers must be an integer >= 1"):
            Pool(bad)


@pytest.mark.parametrize("address, message", [
    ("http://127.0.0.1:8786", "expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1", "expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1:1", "nothing answers at 127.0.0.1:1"),
])
def test_an_unreachable_scheduler_is_named_before_any_work(address, message):
    with pytest.raises(InputError, match=message):
        check_scheduler(address, timeout_s=1.0)
    with pytest.raises(InputError, match=message):
        Pool(2, address).__enter__()


def test_workers_die_with_a_killed_parent(tmp_path):
    """SIGKILL leaves no time to stop a pool: the workers must notice themselves."""
    script = ("import os, time\nfrom drake_tactile.pool import Pool\n"
              "if __name__ == '__main__':\n"
              "    with Pool(2) as pool:\n"
              "        futures = [pool.submit(time.sleep, 60) for _ in range(2)]\n"
              "        pids = pool.client.run(os.getpid).values()\n"
              "        print(' '.join(str(p) for p in pids), flush=True)\n"
              "        time.sleep(60)\n")
    path = tmp_path / "parent.py"
    path.write_text(script)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, str(path)], stdout=subprocess.PIPE, text=True, env=env)
    pids = [int(p) for p in proc.stdout.readline().split()]
    assert len(pids) == 2
    assert all(Path(f"/proc/{p}").exists() for p in pids)
    proc.kill()
    proc.wait()
    deadline = time.time() + 5.0
    while time.time() < deadline and any(Path(f"/proc/{p}").exists() for p in pids):
        time.sleep(0.1)
    assert not any(Path(f"/proc/{p}").exists() for p in pids)


def _masks(_):
    status = dict(line.split(":", 1) for line in open("/proc/self/status") if line.startswith(("SigBlk", "SigIgn")))
    return {k: int(v.strip(), 16) for k, v in status.items()}


def test_a_client_without_the_pools_credentials_is_refused():
    # Any local process could otherwise run code in the workers (Client(address).run(f)).
    import ssl

    from distributed import Client
    from distributed.security import Security

    with Pool(2) as pool:
        address = pool.client.scheduler.address
        assert address.startswith("tls://")
        assert pool.submit(_affine, 4, {"k": 2}, 1).result() == 9  # the pool itself works
        with pytest.raises(Exception):  # plain TCP to the TLS port: the handshake fails
            Client(address.replace("tls://", "tcp://"), timeout="3s")
        # TLS without the pool's certificates: a fresh CA of its own, which the scheduler does not trust
        with pytest.raises((OSError, ssl.SSLError, TimeoutError)):
            Client(address, security=Security.temporary(), timeout="3s")
        assert pool.submit(_affine, 1, {"k": 1}, 1).result() == 2  # still serving its own client


def test_workers_start_with_ctrl_c_held_and_sigterm_free():
    # The pool starts with SIGINT, SIGTERM and SIGHUP blocked (a Ctrl-C meanwhile reaches
    # no worker while it imports); each worker then ignores SIGINT and lets SIGTERM (its
    # death with the parent) and SIGHUP through again.
    with Pool(2) as pool:
        masks = list(pool.map_unordered(_masks, range(2)))
        here = _masks(None)
    bit = {s: 1 << (int(s) - 1) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    for m in masks:
        assert m["SigIgn"] & bit[signal.SIGINT]
        assert not m["SigBlk"] & (bit[signal.SIGTERM] | bit[signal.SIGHUP])
    assert not here["SigBlk"] & (bit[signal.SIGINT] | bit[signal.SIGTERM] | bit[signal.SIGHUP])  # the tool's own
