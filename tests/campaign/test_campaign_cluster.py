"""amb-campaign against a cluster the user runs: `dask scheduler` and two `dask worker` processes
started here on 127.0.0.1, used through --scheduler. The same rows as sequential amb-drop; a
worker killed during a task, a driver interrupted (Ctrl-C) or killed (crash) leave exactly one
row per drop; an unreachable scheduler is a clear error within the timeout, not a hang."""
import json
import os
import re
import signal
import socket
import subprocess
import time

import pytest
from distributed import Client

from amb_plant.campaign.cli import main

from conftest import BIN, SMALL, assert_rows_match_reference, read_rows, run_cmd, write_spec


def _stop(proc, signalled=False):
    if proc.poll() is None:
        if not signalled:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """(address, client) of a scheduler and two single-threaded workers (with nannies)."""
    d = tmp_path_factory.mktemp("dask_cluster")
    sched_file = d / "scheduler.json"
    logs = [open(d / f"{n}.log", "w") for n in ("scheduler", "worker1", "worker2")]
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file)],
                              stdout=logs[0], stderr=subprocess.STDOUT, cwd=d)]
    client = None
    try:
        deadline = time.monotonic() + 120
        while not sched_file.exists():
            assert procs[0].poll() is None, (d / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "scheduler did not start"
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in (1, 2):
            procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0",
                                           "--name", f"w{i}"], stdout=logs[i], stderr=subprocess.STDOUT, cwd=d))
        client = Client(address, timeout=30)
        client.wait_for_workers(2, timeout=180)
        yield address, client
    finally:
        if client is not None:
            client.close()
        # the workers first, both told at once and then waited for (their graceful stops overlap
        # instead of taking their turns), then the scheduler
        for p in procs[1:]:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            _stop(p, signalled=p is not procs[0])
        for f in logs:
            f.close()


def test_same_campaign_through_the_scheduler_equals_sequential_amb_drop(cluster, reference, tmp_path):
    address, client = cluster
    spec = write_spec(tmp_path / "small.yaml", SMALL)
    run = run_cmd(["amb-campaign", "run", spec, "--out", tmp_path / "out", "--scheduler", address])
    assert run.returncode == 0, run.stderr
    assert f"dask scheduler {address}, 2 workers" in run.stderr
    rows = read_rows(tmp_path / "out")
    assert_rows_match_reference(rows, reference)
    workers = set(client.scheduler_info()["workers"])
    assert {r["worker"].split()[-1] for r in rows} <= workers


def _executing(client):
    """{worker address: keys executing there now}, asked of each worker."""
    def executing(dask_worker):
        return [ts.key for ts in dask_worker.state.tasks.values() if ts.state == "executing"]
    return {w: keys for w, keys in client.run(executing).items() if keys}


def test_a_worker_killed_during_a_task_leaves_exactly_one_row_per_drop(cluster, tmp_path, capsys):
    """SIGKILL a worker process while it executes a drop: the scheduler runs the drop again on
    a live worker (its nanny restarts the dead one), the driver writes one row for it, and the
    campaign ends complete with one row per drop. Before the kill, `status` shows the drops
    running and the live driver."""
    address, client = cluster
    spec = write_spec(tmp_path / "k.yaml", {"catcher": "sdcb", "seeds": 6, "after_drop_s": 0.3})
    out = tmp_path / "out"
    pids = client.run(os.getpid)
    driver = subprocess.Popen([str(BIN / "amb-campaign"), "run", str(spec), "--out", str(out), "--scheduler",
                               address, "--quiet"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while True:                                   # status sees the live driver and its drops
        assert driver.poll() is None, driver.stderr.read()
        assert time.monotonic() < deadline
        if out.exists():
            assert main(["status", str(out)]) == 0
        text = capsys.readouterr().out
        if re.search(r"running:\s+[1-9]", text):
            break
        time.sleep(0.2)
    assert re.search(rf"running:\s+[1-9]\d*\s+\(driver pid {driver.pid}, dashboard http://127\.0\.0\.1:\d+/status\)",
                     text), text
    victim = key = None
    seen = {}
    while victim is None:
        assert driver.poll() is None, driver.stderr.read()
        assert time.monotonic() < deadline
        now = time.monotonic()
        for w, keys in _executing(client).items():
            for k in keys:
                first = seen.setdefault((w, k), now)
                if now - first >= 0.2 and w in pids:         # well inside the task, not at its end
                    victim, key = w, k
        time.sleep(0.02)
    os.kill(pids[victim], signal.SIGKILL)
    _, err = driver.communicate(timeout=600)
    assert driver.returncode == 0, err
    rows = read_rows(out)
    assert sorted(r["seed"] for r in rows) == list(range(6))
    assert len({r["task_key"] for r in rows}) == 6
    rerun = [r for r in rows if r["task_key"] == key]
    assert len(rerun) == 1
    assert not rerun[0]["worker"].endswith(victim)           # it ran again on another (live) worker
    assert not list((out / "parts").glob("*"))
    assert not list((out / "failed").glob("*"))
    client.wait_for_workers(2, timeout=180)                   # the nanny brought the worker back


@pytest.mark.parametrize("how", ["ctrl-c", "crash"])
def test_an_interrupted_or_killed_driver_loses_no_finished_drop(cluster, tmp_path, how, capsys):
    """Ctrl-C (SIGINT: exit 130, compacts) or a crash (SIGKILL: nothing cleaned up) once the
    first drop is on disk: every finished drop is a whole row, and the same command then runs
    only the others; one row per drop in the end. Sixteen short drops on two workers: each is
    ~0.5-1.1 s once compiled (amb-drop --after-drop 0.05: the levitated start before the cut
    0.95 s, the 0.05 s drop 0.13 s, at load average ~10 on 2 cores), so when the first is written
    >= 14 drops, 3.5-8 s of work, are left and the signal, sent within 20 ms, lands while the
    campaign runs. Forty were run when a drop was taken as ~0.1 s (~2 s left after the first;
    the rerun of the other 39 made each case ~50-100 s); with five (and then eight), the first
    results of a cold worker came in a burst after its numba compile and the campaign finished
    before the signal: the claim was then skipped (later: failed), not checked. Sixteen is twice
    that eight, and a campaign that ends first still fails below (returncode 0)."""
    address, client = cluster
    seeds = list(range(10, 26))
    spec = write_spec(tmp_path / "c.yaml", {"catcher": "sdcb", "seeds": seeds, "after_drop_s": 0.05})
    out = tmp_path / "out"
    cmd = [str(BIN / "amb-campaign"), "run", str(spec), "--out", str(out), "--scheduler", address, "--quiet"]
    # the driver starts with SIGINT ignored, as a background job of a script (or a CI runner) does:
    # Ctrl-C must still interrupt it (it failed so in a clean-clone run started with nohup ... &)
    driver = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True,
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    deadline = time.monotonic() + 300
    while not list(out.glob("parts/drop-*.parquet")):
        assert driver.poll() is None, driver.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    driver.send_signal(signal.SIGINT if how == "ctrl-c" else signal.SIGKILL)
    _, err = driver.communicate(timeout=120)
    assert driver.returncode != 0, "the campaign finished before the signal landed: nothing was interrupted"
    if how == "ctrl-c":
        assert driver.returncode == 130, err
        assert "Run the same command again to go on." in err
    # status in this process, as the killed-worker test asks it (the command's own process start,
    # 5-8 s here, is the local campaign test's: test_campaign_local.py::test_status_counts_the_drops)
    capsys.readouterr()
    assert main(["status", str(out)]) == 0
    status = capsys.readouterr().out
    done = int(status.split("done:")[1].split()[0])
    assert 1 <= done < len(seeds), status
    if how == "crash":
        assert "no driver running" in status
    run = run_cmd(["amb-campaign", "run", spec, "--out", out, "--scheduler", address, "--quiet"])
    assert run.returncode == 0, run.stderr
    assert f"{done} done, {len(seeds) - done} to run" in run.stderr
    rows = read_rows(out)
    assert sorted(r["seed"] for r in rows) == seeds
    assert len({r["task_key"] for r in rows}) == len(seeds)


def test_unreachable_scheduler_is_a_clear_error_not_a_hang(tmp_path):
    """A port nobody listens on (127.0.0.1): exit 3 with one line naming the address and the
    timeout, within the timeout plus start-up. (A 1 s timeout: the refusal comes from the closed
    port at once and the driver retries until the timeout, so its value only sets the wait.)"""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = write_spec(tmp_path / "s.yaml", {"catcher": "sdcb", "seeds": [1], "after_drop_s": 0.05})
    t0 = time.monotonic()
    run = run_cmd(["amb-campaign", "run", spec, "--out", tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{port}",
                   "--connect-timeout", 1], timeout=120)
    elapsed = time.monotonic() - t0
    assert run.returncode == 3, run.stderr
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith(f"amb-campaign: cannot reach the dask scheduler at tcp://127.0.0.1:{port} within 1 s")
    assert elapsed < 60
