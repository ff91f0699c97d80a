"""The sim's episode controls (``reset``, ``start``, ``stop``, ``shutdown``): the queue the
serve loop runs them from, one at a time, and the stop and shutdown flags.

A ``reset`` asked for while an episode with no end of its own runs (``cell up``'s without
``--ticks``) ends that episode as a stop does, and the reset follows: so ``cell run --join``
drives a cell ``cell up`` keeps stepping.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from typing import TYPE_CHECKING

from pydantic import ValidationError

from ..protocol import EPISODE_CONTROL, EpisodeControl
from ..protocol.messages import EventKind

if TYPE_CHECKING:  # the service owns its controls
    from .service import SimService

__all__ = ["EpisodeControls", "MAX_CONTROLS"]

log = logging.getLogger("compliant_cell.sim")

#: Episode controls waiting at most (a reset and a start are two); more are refused (``flood``).
MAX_CONTROLS = 64


class EpisodeControls:
    """The controls of one sim service (see the module)."""

    def __init__(self, sim: SimService):
        self.sim = sim
        #: The controls for :meth:`serve`; ``None`` only wakes it (:meth:`shutdown_now`).
        self.queue: queue.Queue[EpisodeControl | None] = queue.Queue(MAX_CONTROLS)
        self.stop = threading.Event()  # the running episode ends
        self.shutdown = threading.Event()  # and then the serve loop

    def on_control(self, msg: EpisodeControl) -> None:
        """A control from the bus (any thread)."""
        sim = self.sim
        if msg.action in ("stop", "shutdown"):
            self.stop.set()
        if msg.action == "shutdown":
            self.shutdown.set()
        if msg.action == "reset":
            with sim._cond:
                if self.free_running():  # it gives way to the episode asked for
                    self.stop.set()
        if self.stop.is_set():
            with sim._cond:  # a waiting tick's watchdog ends the episode
                sim._cond.notify_all()
        try:
            self.queue.put_nowait(msg)
        except queue.Full:
            sim.node.rejections.reject("flood", EPISODE_CONTROL.key(sim.node.cell_id),
                                       f"{MAX_CONTROLS} episode controls wait already")

    def free_running(self) -> bool:
        """The running episode has no end of its own (no tick count, not until its outcome:
        ``cell up``'s without ``--ticks``); a reset asked for ends it (under the sim's lock)."""
        ep = self.sim.core.run
        return (ep is not None and ep.summary is None and ep.ticks is None
                and not ep.until_outcome and ep.phase == "episode")

    def reset_waiting(self) -> bool:
        with self.queue.mutex:
            return any(m is not None and m.action == "reset" for m in self.queue.queue)

    def serve(self) -> None:
        """Run the controls until ``shutdown`` (the sim process's main loop)."""
        sim = self.sim
        while not self.shutdown.is_set():
            try:
                msg = self.queue.get(timeout=0.1)
            except queue.Empty:
                continue
            if msg is None:  # shutdown_now's wake-up
                continue
            try:
                if msg.action == "reset":
                    sim.reset_noisy(msg.angle_deg, msg.seed, msg.standoff_m, msg.reset_mode)
                elif msg.action == "start":
                    sim.run_episode(msg.ticks, msg.until_outcome, msg.phase)
            except Exception as err:  # an episode that fails must not kill the cell
                if isinstance(err, ValueError) and not isinstance(err, ValidationError):
                    log.warning("sim: %s refused: %s", msg.action, err)  # an input it cannot take
                else:  # a bug: its traceback
                    log.exception("sim: %s failed", msg.action)
                sim.event(EventKind.FAULT, action=msg.action, error=f"{type(err).__name__}: {err}")
        sim.event(EventKind.SHUTDOWN, **sim.totals())

    def request_shutdown(self) -> None:
        """End the running episode, and :meth:`serve` at its next look at the queue (within
        0.1 s). Safe in a signal handler: it sets flags and notifies a reentrant condition,
        nothing more."""
        self.stop.set()
        self.shutdown.set()
        with self.sim._cond:
            self.sim._cond.notify_all()

    def shutdown_now(self) -> None:
        """:meth:`request_shutdown`, and :meth:`serve` woken at once rather than at its next
        look (a fused cell's close). Not from a signal handler: the queue's lock is not
        reentrant, and the handler may run while :meth:`serve` holds it."""
        self.request_shutdown()
        with contextlib.suppress(queue.Full):  # full: serve's next look sees the flag
            self.queue.put_nowait(None)
