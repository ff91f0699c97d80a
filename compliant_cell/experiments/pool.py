"""Episodes handed to ``cell worker`` processes over Zenoh: the machinery of ``cell sweep`` and
``cell paper``.

A :class:`WorkerPool` opens the coordinating session (a router on a free loopback port, or the
given endpoint, so workers on other machines can join), starts ``jobs`` local workers, and runs
lists of :class:`Job`: one at a time per worker, a job whose worker vanishes or does not answer
within ``job_timeout_s`` given to another. Each result depends only on its job, so what a run
returns does not depend on how many workers there are or which ran what.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from ..protocol import (
    SWEEP_JOB,
    SWEEP_RESULT,
    BusConfig,
    SweepResult,
    free_loopback_endpoint,
    open_node,
)
from ..services.worker import job_fields
from .episode import EpisodeRequest

__all__ = ["Job", "WorkerPool"]


@dataclass(frozen=True)
class Job:
    """An episode to run, and whether to return its ground truth over time (depth,
    misalignment, contact force) too."""

    request: EpisodeRequest
    trajectory: bool = False


class WorkerPool:
    def __init__(self, jobs: int = 2, bus: BusConfig | None = None,
                 job_timeout_s: float = 900.0, start_timeout_s: float = 120.0):
        if jobs < 0:
            raise ValueError(f"--jobs must be >= 0, got {jobs}")
        self.bus = bus or BusConfig(cell_id=f"pool{int(time.time() * 1000) % 10**8}",
                                    mode="router", listen=(free_loopback_endpoint(),))
        self.job_timeout_s = job_timeout_s
        self._cond = threading.Condition()
        self._results: list[SweepResult] = []
        self.alive: set[str] = set()
        self._next = 0
        self.node = open_node(self.bus, "sweep")
        self.node.subscribe(SWEEP_RESULT, self._on_result)
        self.node.watch_services(self._on_alive)
        self._pub = self.node.publisher(SWEEP_JOB)
        endpoint = ",".join(self.bus.listen or self.bus.connect)
        self.local = [subprocess.Popen(
            [sys.executable, "-m", "compliant_cell.cli", "worker", "--cell-id", self.bus.cell_id,
             "--connect", endpoint, "--listen", "", "--mode", "client",
             "--name", f"worker-local-{i}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
            for i in range(jobs)]
        with self._cond:
            if not self._cond.wait_for(lambda: len(self.alive) >= max(1, jobs),
                                       timeout=start_timeout_s):
                self.close()
                raise RuntimeError(f"no sweep worker came up in {start_timeout_s:g} s")

    def _on_result(self, r: SweepResult) -> None:
        with self._cond:
            self._results.append(r)
            self._cond.notify_all()

    def _on_alive(self, service: str, up: bool) -> None:
        if service.startswith("worker"):
            with self._cond:
                (self.alive.add if up else self.alive.discard)(service)
                self._cond.notify_all()

    def run(self, jobs: Iterable[Job],
            on_result: Callable[[Job, dict, str], Iterable[Job]] | None = None,
            progress: Callable[[int], None] | None = None) -> list[tuple[Job, dict]]:
        """Run ``jobs``; ``on_result(job, result, worker)`` may return further jobs to run.
        Returns every (job, result) in the order they finished."""
        pending = list(jobs)
        running: dict[int, tuple[Job, str, float]] = {}
        done: list[tuple[Job, dict]] = []
        with self._cond:
            seen = len(self._results)
        while pending or running:
            with self._cond:
                self._cond.wait(0.2)
                new, seen = self._results[seen:], len(self._results)
                alive = set(self.alive)
            for r in new:
                if r.job not in running:
                    continue  # answered after it was given to another
                job, worker, _ = running.pop(r.job)
                if not r.ok:
                    raise RuntimeError(f"{worker} could not run {job}: {r.error}")
                done.append((job, r.result))
                if on_result is not None:
                    pending.extend(on_result(job, r.result, worker))
                if progress is not None:
                    progress(len(done))
            now = time.monotonic()
            for key, (job, worker, since) in list(running.items()):
                if worker not in alive or now - since > self.job_timeout_s:
                    running.pop(key)
                    pending.insert(0, job)
            idle = sorted(alive - {w for _, w, _ in running.values()})
            while pending and idle:
                job, worker = pending.pop(0), idle.pop(0)
                running[self._next] = (job, worker, now)
                self._pub.put(job=self._next, worker=worker, trajectory=job.trajectory,
                              **job_fields(job.request))
                self._next += 1
        return done

    def close(self) -> None:
        self.node.close()
        for p in self.local:
            p.terminate()
        for p in self.local:
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
