"""``cell sweep`` in a reduced form: episodes on Dask distributed, the same table and episodes
whatever the number of workers, and nothing lost when a worker is killed mid-sweep. The
cluster of the last test is started with Dask's own commands, as separate processes."""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from procs import CELL, Proc, free_port

pytestmark = pytest.mark.integration

REDUCED = ["--configs", "E", "--reps", "2", "--from", "4", "--to", "4", "--signs", "+,-",
           "--json"]
DASK = str(Path(sys.executable).with_name("dask"))


def _sweep(*args: str) -> dict:
    out = subprocess.run(CELL + ["sweep", *REDUCED, *args], capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "[sweep] 4/4 episodes" in out.stderr  # progress as it goes (plain lines: no tty)
    return json.loads(out.stdout)


def _key(result: dict) -> list:
    return [(x["angle_deg"], x["seed"], x["outcome"], x["metrics"]) for x in result["episodes"]]


@pytest.fixture(scope="module")
def one_worker() -> dict:
    return _sweep("--workers", "1")


def test_a_reduced_sweep_gives_the_same_table_with_one_worker_or_two(one_worker):
    two = _sweep("--workers", "2")
    assert one_worker["configs"] == two["configs"]
    e = one_worker["configs"]["E"]
    assert e["positive"] == 4 and e["negative"] == 4 and e["largest_deg"] == 4  # measured
    assert e["paper_deg"] == 12
    assert _key(one_worker) == _key(two)
    assert sorted((x["angle_deg"], x["seed"]) for x in one_worker["episodes"]) == [
        (-4.0, 0), (-4.0, 1), (4.0, 0), (4.0, 1)]
    assert len({x["worker"] for x in two["episodes"]}) == 2  # both worked


def test_a_worker_killed_mid_sweep_loses_nothing(one_worker, tmp_path):
    assert shutil.which(DASK), "the dask command is missing from the environment"
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = Proc([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                      "--no-dashboard"], "scheduler")
    workers = {name: Proc([DASK, "worker", address, "--nthreads", "1", "--no-nanny",
                           "--no-dashboard", "--name", name], name) for name in ("w0", "w1")}
    try:
        scheduler.expect("Scheduler at", timeout=120)
        for w in workers.values():
            w.expect("Registered to", timeout=180)
        # stdout to a file, stderr to one reader: a second reader of the same pipe
        # (communicate) would race it for lines and close the pipe under it
        out_path = tmp_path / "sweep.json"
        with open(out_path, "w") as out_file:
            sweep = subprocess.Popen(CELL + ["sweep", *REDUCED, "--scheduler", address],
                                     stdout=out_file, stderr=subprocess.PIPE, text=True)
        lines: queue.Queue[str] = queue.Queue()
        err: list[str] = []

        def read() -> None:
            for line in sweep.stderr:
                err.append(line)
                lines.put(line)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        while True:  # the first result: both workers have an episode now
            line = lines.get(timeout=600)
            if "[sweep] 1/" in line:
                break
        os.killpg(workers["w0"].p.pid, signal.SIGKILL)
        sweep.wait(timeout=900)
        reader.join(60)  # the pipe's end follows the process's
        assert sweep.returncode == 0, "".join(err[-50:])
        out = out_path.read_text()
    finally:
        for p in (*workers.values(), scheduler):
            if p.p.poll() is None:
                os.killpg(p.p.pid, signal.SIGKILL)
            p.p.wait(30)
    assert workers["w0"].p.returncode == -signal.SIGKILL
    result = json.loads(out)
    assert result["configs"] == one_worker["configs"]
    assert _key(result) == _key(one_worker)
    by = [x["worker"] for x in result["episodes"]]
    assert by.count("w0") <= 1 and by.count("w1") >= 3, by  # w1 ran what w0 had


def test_bad_sweep_arguments_are_refused_with_a_reason():
    out = subprocess.run(CELL + ["sweep", "--configs", "Q"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "unknown configuration" in out.stderr


def test_a_scheduler_without_workers_is_said_and_given_up_on():
    """``cell sweep --scheduler`` on a scheduler no worker is registered to says so at once and
    gives up after ``--worker-timeout`` (a one-line error, exit 2), instead of printing nothing."""
    import time

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = Proc([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                      "--no-dashboard"], "scheduler")
    try:
        scheduler.expect("Scheduler at", timeout=120)
        sweep = Proc(CELL + ["sweep", "--configs", "E", "--reps", "1", "--scheduler", address,
                             "--worker-timeout", "3"], "sweep")
        said = sweep.expect("no worker", timeout=60)  # before the wait, not after it
        t0 = time.monotonic()
        assert sweep.p.wait(60) == 2
        waited = time.monotonic() - t0
    finally:
        if scheduler.p.poll() is None:
            os.killpg(scheduler.p.pid, signal.SIGKILL)
        scheduler.p.wait(30)
    assert address in said and "3 s" in said, said
    assert 2 < waited < 20, waited
    last = sweep.text().strip().splitlines()[-1]
    assert last.startswith("cell sweep: error:") and "no workers after 3 s" in last, last


def _result(req, outcome: str):
    from compliant_cell.experiments.episode import EpisodeMetrics, EpisodeResult, FinalPose

    arm = {"joint_distance": 0.0, "weighted_joint_distance": 0.0, "max_joint_distance": 0.0,
           "peak_contact_force": 0.0}
    return EpisodeResult(
        outcome=outcome, reason="scripted", config=req.config, angle_deg=req.angle_deg,
        seed=req.seed, metrics=EpisodeMetrics(master=arm, slave=arm, duration_s=1.0,
                                              initial_angle_deg=req.angle_deg, max_depth_mm=0.0,
                                              peak_net_contact_force=0.0),
        final=FinalPose(depth_mm=None, angle_deg=None), initial=None, ticks=1000, params={},
        params_changed=False)


def test_the_sweeps_eta_counts_every_chains_angles_still_to_come(monkeypatch):
    """Scripted outcomes (A fails from 7 deg, B from 5, on the plus side; on the minus side
    both from 6) and a fake clock of one second per episode: at every line the ETA is the
    episodes the chains may still run, an upper bound of what they do run, said to be one."""
    import io
    import re

    from distributed import Client, LocalCluster

    from compliant_cell.experiments import pool as pool_mod
    from compliant_cell.experiments.sweep import SweepConfig, run_sweeps

    fails_from = {("A", 1): 7, ("B", 1): 5, ("A", -1): 6, ("B", -1): 6}

    def scripted(job):
        r = job.request
        sign = 1 if r.angle_deg > 0 else -1
        ok = abs(r.angle_deg) < fails_from[(r.config, sign)]
        return _result(r, "success" if ok else "jam"), "w0"

    monkeypatch.setattr(pool_mod, "run_job", scripted)
    out = io.StringIO()
    finished = []  # the fake clock: one second per finished episode
    progress = pool_mod.Progress("[sweep]", stream=out, clock=lambda: float(len(finished)))
    done = progress.done
    monkeypatch.setattr(progress, "done", lambda what="": (finished.append(what), done(what)))
    cfg = SweepConfig(configs=("A", "B"), reps=2, start=4.0, step=1.0, stop=9.0)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as dask:
        pool = pool_mod.EpisodePool.on(dask)
        (result,) = run_sweeps([cfg], progress, pool)
    lines = out.getvalue().splitlines()
    ran = len(result.episodes)
    # A+: 4-7, B+: 4-5, A-: 4-6, B-: 4-6 deg, 2 repetitions each
    assert ran == 2 * (4 + 2 + 3 + 3) == len(lines)
    etas = []
    for n, line in enumerate(lines, start=1):
        m = re.search(r"(\d+)/(?:at most )?(\d+) episodes, .* ETA (?:<= (\d+) s|-)", line)
        assert ("at most" in line) == (n < len(lines)), line  # the last: none left
        assert m, line
        assert int(m[1]) == n
        etas.append(int(m[3] or 0))
        assert int(m[2]) - n == etas[-1]  # one second an episode: the ETA is what is left
        assert etas[-1] >= ran - n  # never less than what is still run
    # after the first episode: every chain up to 9 deg, 4 chains x 6 angles x 2, less one
    assert etas[0] == 4 * 6 * 2 - 1
    assert etas == sorted(etas, reverse=True) and etas[-1] == 0


def test_a_pool_runs_an_episode_it_ran_before_no_more():
    """An equal job comes back from the pool's record (the result depends only on the job):
    the second run of it submits nothing, and its result is the first's; a job that differs
    (its seed) runs."""
    from compliant_cell.control.gains import CELL_GAINS
    from compliant_cell.experiments.episode import EpisodeRequest
    from compliant_cell.experiments.pool import EpisodePool, Job

    fast = EpisodeRequest("E", 4.0, 0, gains=CELL_GAINS)
    with EpisodePool(1) as pool:
        first = pool.run([Job(fast)])
        submitted = []
        plain = pool.client.submit
        pool.client.submit = lambda *a, **k: submitted.append(a) or plain(*a, **k)
        again = pool.run([Job(EpisodeRequest("E", 4.0, 0, gains=CELL_GAINS))])
        assert submitted == [] and again == first
        other = pool.run([Job(EpisodeRequest("E", 4.0, 1, gains=CELL_GAINS))])
        assert len(submitted) == 1 and other[0][1].seed == 1
