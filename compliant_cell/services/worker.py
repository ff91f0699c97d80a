"""``cell worker``: runs the episodes a sweep hands it, one at a time, each in a cell of its own.

A worker joins a sweep over Zenoh (the sweep's cell id and endpoint), so workers may run on
other machines. Its episodes run fused (sim and both impedance controllers in the worker's
process on the in-memory bus, a cell id of their own): a lockstep episode there equals, bit for
bit, the same episode over processes, and it spares the wire's cost per tick.
"""

from __future__ import annotations

import logging
import os
import queue
import re
import signal
import socket
import threading
from dataclasses import asdict

from ..protocol import SWEEP_JOB, SWEEP_RESULT, BusConfig, Node, SweepJob, open_node

__all__ = ["SweepWorker", "worker_main", "job_fields", "request_of"]

log = logging.getLogger("compliant_cell")


def job_fields(req) -> dict:
    """The :class:`SweepJob` fields of an ``experiments.episode.EpisodeRequest`` (of its scene,
    the joint friction's switch and scale and the contact friction travel)."""
    from ..experiments.configs import PAPER_AXES

    return {"config": req.config, "angle_deg": req.angle_deg, "seed": req.seed,
            "axes": {} if req.axes == PAPER_AXES else asdict(req.axes),
            "friction": req.scene.friction.enabled, "sensing_noise": req.sensing_noise,
            "scene": {"friction_scale": req.scene.friction.scale,
                      "pvc_friction": req.scene.pvc_friction},
            "gains": asdict(req.gains)}


def request_of(job: SweepJob):
    """The ``EpisodeRequest`` a :class:`SweepJob` carries (the inverse of :func:`job_fields`)."""
    from ..control.gains import Gains
    from ..experiments.configs import PAPER_AXES, Axes
    from ..experiments.episode import EpisodeRequest
    from ..sim_cell.scene import JointFriction, SceneOptions

    a = job.axes
    axes = PAPER_AXES if not a else Axes(
        direction=tuple(a["direction"]), translation=tuple(tuple(x) for x in a["translation"]),
        rotation=tuple(tuple(x) for x in a["rotation"]), speed=a["speed"])
    return EpisodeRequest(config=job.config, angle_deg=job.angle_deg, seed=job.seed, axes=axes,
                          scene=SceneOptions(
                              friction=JointFriction(enabled=job.friction,
                                                     scale=job.scene["friction_scale"]),
                              pvc_friction=job.scene["pvc_friction"]),
                          gains=Gains(**job.gains), sensing_noise=job.sensing_noise)


class SweepWorker:
    PUBLISHES = (SWEEP_RESULT,)
    SUBSCRIBES = (SWEEP_JOB,)

    def __init__(self, node: Node):
        self.node = node
        self.name = node.service
        self.jobs: queue.Queue[SweepJob] = queue.Queue()
        self.done = 0
        self._pub = node.publisher(SWEEP_RESULT)
        node.subscribe(SWEEP_JOB, self._on_job)
        node.announce()

    def _on_job(self, job: SweepJob) -> None:
        if job.worker == self.name:
            self.jobs.put(job)

    def run(self, job: SweepJob) -> None:
        from ..experiments.episode import run_request

        try:
            req = request_of(job)
            truth: list | None = [] if job.trajectory else None
            cell_id = re.sub(r"[^A-Za-z0-9_-]", "-", f"{self.name}-job{job.job}")[-64:]
            result = run_request(req, fused=True, truth=truth, cell_id=cell_id)
            if truth is not None:  # every 10 ticks: t (s), depth (mm), misalignment (deg), N
                result["trajectory"] = [[m.stamp_ns / 1e9, m.depth * 1e3, m.misalignment_deg,
                                         m.contact_force] for m in truth]
        except Exception as err:  # the sweep must hear about it, and the worker go on
            log.exception("%s: job %d failed", self.name, job.job)
            self._pub.put(job=job.job, worker=self.name, ok=False, error=f"{type(err).__name__}: "
                                                                         f"{err}")
            return
        self.done += 1
        self._pub.put(job=job.job, worker=self.name, ok=True, result=result)

    def serve(self, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                job = self.jobs.get(timeout=0.2)
            except queue.Empty:
                continue
            self.run(job)


def default_name() -> str:
    return f"worker-{socket.gethostname()}-{os.getpid()}"


def worker_main(bus: BusConfig, name: str | None = None) -> int:
    node = open_node(bus, name or default_name())
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        worker = SweepWorker(node)
        log.info("%s: waiting for episodes of sweep %r", worker.name, bus.cell_id)
        worker.serve(stop)
    finally:
        node.close()
    return 0
