"""The learner service: learns from each finished demonstration and gives both controllers the
result.

On ``demo/recorded`` it reads the file (the recorder's path: a shared file system, as on one
machine or a mounted volume), learns (``learner.method``), builds each arm's parameters for a
configuration (E by default: both arms compliant at the tooltip; the master's matrices are used
unchanged for the slave, each in its own tool frame, paper section III-B), pushes them to both
controllers and waits for each acknowledgement, then publishes the result with its report on
``learner/result``. A result the learner warns about (the demonstration does not determine the
parameters well: ``Learned.warnings``) is published with ``ok`` false and the reasons, and not
pushed, unless the service was started with ``push_uncertain`` (``cell learner
--push-uncertain``); a demonstration that never touched is not learned from at all.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ..control.gains import CELL_GAINS, Gains
from ..control.presets import CONFIGS, arm_params
from ..protocol import (
    DEMO_RECORDED,
    LEARNED,
    PARAMS,
    PARAMS_ACK,
    BusConfig,
    DemoRecorded,
    Node,
    ParamsAck,
    open_node,
    serve_until_signal,
)
from ..protocol.errors import UserError
from ..protocol.messages import ARMS
from .report import learn_file

__all__ = ["LearnerService", "LearnerConfig", "learner_main"]

log = logging.getLogger("compliant_cell")


class LearnerService:
    PUBLISHES = (LEARNED, PARAMS)
    SUBSCRIBES = (DEMO_RECORDED, PARAMS_ACK)

    #: Demonstrations waiting to be learned at most; more are refused (``flood``).
    MAX_JOBS = 8

    def __init__(self, node: Node, config: str = "E", ack_timeout_s: float = 30.0,
                 push_uncertain: bool = False, data_dir: str | os.PathLike = ".",
                 gains: Gains = CELL_GAINS):
        if config not in CONFIGS:
            raise UserError(f"unknown configuration {config!r}: one of {', '.join(CONFIGS)}")
        self.config = CONFIGS[config]
        #: The controller settings the learned axes are pushed with (``cell learner --gains``).
        self.gains = gains
        self.ack_timeout_s = ack_timeout_s
        #: Push a result the learner warns about (it does not determine the parameters well).
        self.push_uncertain = push_uncertain
        #: Only files inside it are read: a path from the wire names no other file.
        self.data_dir = Path(data_dir).resolve()
        self._jobs: queue.Queue[DemoRecorded | None] = queue.Queue(self.MAX_JOBS)
        self._node = node
        self._cond = threading.Condition()
        self._acks: list[ParamsAck] = []
        # versions of this service's own: above any client's counter, increasing over restarts
        self._version = int(time.time() * 1000) % 2**31
        self._pub = node.publisher(LEARNED)
        self._params = {arm: node.publisher(PARAMS, arm) for arm in ARMS}
        node.subscribe(DEMO_RECORDED, self._on_recorded)
        for arm in ARMS:
            node.subscribe(PARAMS_ACK, self._on_ack, arm=arm)
        node.announce()
        self._worker = threading.Thread(target=self._run, daemon=True)
        self._worker.start()

    def _on_recorded(self, job: DemoRecorded) -> None:
        try:
            self._jobs.put_nowait(job)
        except queue.Full:
            self._node.rejections.reject("flood", DEMO_RECORDED.key(self._node.cell_id),
                                         f"{self.MAX_JOBS} demonstrations wait already")

    def _inside(self, path: str) -> Path | None:
        """``path`` (relative to the data directory, or absolute) if it is inside it."""
        real = (self.data_dir / path).resolve()
        return real if real.is_relative_to(self.data_dir) else None

    def _on_ack(self, ack: ParamsAck) -> None:
        with self._cond:
            self._acks.append(ack)
            self._cond.notify_all()

    def _wait_ack(self, arm: str, version: int) -> ParamsAck | None:
        deadline = time.monotonic() + self.ack_timeout_s
        with self._cond:
            while True:
                found = next((a for a in self._acks if a.arm == arm and a.version == version),
                             None)
                left = deadline - time.monotonic()
                if found or left <= 0:
                    return found
                self._cond.wait(left)

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            self.handle(job)

    def handle(self, job: DemoRecorded) -> None:
        path = self._inside(job.path)
        if path is None:  # said without looking at it: nothing about files outside leaks
            log.warning("learner: refused %r: not inside %s", job.path, self.data_dir)
            self._pub.put(path=job.path, ok=False,
                          error="refused: the path is not inside the cell's data directory")
            return
        try:
            result = learn_file(str(path))
            axes = result.axes()
        except ValueError as err:  # unreadable file, no contact, nothing to learn
            log.warning("learner: %s", err)
            self._pub.put(path=job.path, ok=False, error=str(err))
            return
        learned = result.learned
        summary = learned.summary()
        if learned.warnings and not self.push_uncertain:
            why = "; ".join(learned.warnings)
            log.warning("learner: %s does not determine the parameters well, not pushed "
                        "(--push-uncertain pushes anyway): %s", job.path, why)
            self._pub.put(path=job.path, ok=False, learned=summary, pushed={},
                          error=f"not pushed: the demonstration does not determine the "
                                f"parameters well: {why}")
            return
        pushed = {}
        for arm in ARMS:
            self._version += 1
            fields = arm_params(self.config, arm, axes, self.gains)
            self._params[arm].put(arm=arm, version=self._version, **fields)
            ack = self._wait_ack(arm, self._version)
            pushed[arm] = ack or ParamsAck(
                sender="learner", arm=arm, version=self._version, accepted=False,
                reason=f"no answer in {self.ack_timeout_s:g} s")
        ok = all(p.accepted for p in pushed.values())
        log.info("learner: %s -> direction %s, pushed: %s", job.path, learned.direction,
                 {a: p.accepted for a, p in pushed.items()})
        self._pub.put(path=job.path, ok=ok, learned=summary, pushed=pushed,
                      error="" if ok else "a controller did not accept the parameters")

    def close(self) -> None:
        self._jobs.put(None)
        self._worker.join(5)


@dataclass(frozen=True)
class LearnerConfig:
    """The learner process: the paper's configuration whose arms get the learned parameters,
    whether results the learner warns about are pushed anyway, the only directory it reads
    demonstrations in, and the controller settings the parameters are made with."""

    config: str = "E"
    push_uncertain: bool = False
    data_dir: str = "."
    gains: Gains = CELL_GAINS


def learner_main(bus: BusConfig, cfg: LearnerConfig) -> int:
    node = open_node(bus, "learner")

    def serve(stop: threading.Event) -> None:
        service = LearnerService(node, cfg.config, push_uncertain=cfg.push_uncertain,
                                 data_dir=cfg.data_dir, gains=cfg.gains)
        log.info("learner: waiting for demonstrations (configuration %s)", cfg.config)
        stop.wait()
        service.close()

    try:
        serve_until_signal(serve)
    finally:
        node.close()
    return 0
