"""The demonstration recorder: joins the follower's state and its controller's status tick by
tick into rows of a :class:`~.demo_file.DemoWriter`.

It needs the controller's status at every tick (``cell controller --status-every 1``, which
``cell demo`` sets): missing ticks are counted as gaps, never invented.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from ..control import ArmKinematics
from ..control.workpieces import TOOLTIP_OFFSETS
from ..learner.demo_file import DemoWriter
from ..protocol import DEMO_RECORDED, STATE, STATUS, ArmState, ControllerStatus, Node

__all__ = ["DemoRecorder"]


class DemoRecorder:
    REORDER = 50  # ticks
    PUBLISHES = (DEMO_RECORDED,)
    SUBSCRIBES = (STATE, STATUS)

    def __init__(self, node: Node, writer: DemoWriter, arm: str = "master",
                 coc: str = "wrist", end_tick: Callable[[], int | None] | None = None):
        """``end_tick``: the last tick to record, once known (a lockstep leader's final
        tick, ``LeaderService.final_tick``): the file then ends there, whenever the recording
        is stopped, and one demonstration gives the same rows each time it runs."""
        self.writer, self.arm, self.coc = writer, arm, coc
        self._end_tick = end_tick or (lambda: None)
        self.kin = ArmKinematics(TOOLTIP_OFFSETS[arm])
        self.episode: int | None = None
        self.gaps = 0
        self.wrong_coc = 0
        self.last_tick = -1  # the last tick written
        self.leader_late = 0  # the follower's count of leader targets that came late
        self._states: dict[int, ArmState] = {}
        self._statuses: dict[int, ControllerStatus] = {}
        self._next: int | None = None
        self._total_prev = np.zeros(6)
        self._t0: int | None = None
        self._lock = threading.Lock()
        self._written = threading.Condition(self._lock)  # notified as each tick is written
        self.recording = False
        self._pub_done = node.publisher(DEMO_RECORDED)
        node.subscribe(STATE, self._on_state, arm=arm)
        node.subscribe(STATUS, self._on_status, arm=arm)

    def start(self, episode: int) -> None:
        with self._lock:
            self.episode, self.recording = episode, True

    def wait_tick(self, tick: int, timeout: float) -> bool:
        """Wait until ``tick`` is written (or ``timeout`` s pass); True if it was."""
        with self._written:
            return self._written.wait_for(lambda: self.last_tick >= tick, timeout)

    def stop(self) -> None:
        with self._lock:
            self.recording = False
            self.writer.flush()

    def announce_file(self, ended: str) -> None:
        """Tell the cell (a learner) that the file is complete."""
        self._pub_done.put(path=str(self.writer.path.resolve()), rows=self.writer.rows,
                           ended=ended)

    def _on_state(self, msg: ArmState) -> None:
        with self._lock:
            if self.recording and msg.episode == self.episode:
                self._states[msg.tick] = msg
                self._drain()
                if len(self._states) > 4 * self.REORDER:  # no status comes for these ticks
                    del self._states[min(self._states)]

    def _on_status(self, st: ControllerStatus) -> None:
        with self._lock:
            if not self.recording or st.episode != self.episode:
                return
            if st.coc != self.coc:
                self.wrong_coc += 1
                return
            self._statuses[st.tick] = st
            self._drain()

    def _drain(self) -> None:
        """Write every tick whose state and status are both here, in tick order. State and
        status travel different paths and may arrive in either order; a tick still incomplete
        once ``REORDER`` later ticks are complete is a gap."""
        while True:
            ready = sorted(set(self._states) & set(self._statuses))
            if not ready:
                return
            tick = ready[0]
            if self._next is not None and tick > self._next and len(ready) < self.REORDER:
                return  # an earlier tick may still arrive
            if self._next is not None and tick > self._next:
                self.gaps += tick - self._next
            for old in [t for t in self._states if t < tick]:
                del self._states[old]
            for old in [t for t in self._statuses if t < tick]:
                del self._statuses[old]
            state, status = self._states.pop(tick), self._statuses.pop(tick)
            self._next = tick + 1
            end = self._end_tick()
            if end is None or tick <= end:
                self._write(state, status)

    def _write(self, state: ArmState, st: ControllerStatus) -> None:
        if self._t0 is None:
            self._t0 = state.stamp_ns
        q, dq = np.asarray(state.q), np.asarray(state.dq)
        self.kin.update(q)
        x, r = self.kin.pose(self.coc)
        twist = self.kin.jacobian(self.coc) @ dq
        total = np.asarray(st.leader_total)
        wrench_cmd = np.asarray(st.wrench_cmd)
        self.writer.append({
            "tick": st.tick, "t": (state.stamp_ns - self._t0) / 1e9, "q": q, "dq": dq,
            "tau": state.tau_applied, "pos": x, "quat": state.flange_quat,
            "twist": np.concatenate([r.T @ twist[:3], r.T @ twist[3:]]),
            "wrench_est": -wrench_cmd, "wrench_ft": state.wrench_ext,
            "wrench_cmd": wrench_cmd, "leader_delta": total - self._total_prev,
            "leader_total": total,
        })
        self._total_prev = total
        self.last_tick, self.leader_late = st.tick, st.leader_late
        self._written.notify_all()
