"""The joint-space hold controller service: keeps its arm at the pose it had when the episode
began. It lets the cell run before, or without, the impedance controllers."""

from __future__ import annotations

import numpy as np

from ..control.hold import joint_hold_torque
from ..protocol import COMMAND, STATE, ArmState, Node

__all__ = ["HoldController"]


class HoldController:
    """Answers every state of its arm with the hold torque of that tick.

    ``sent`` (when ``keep_log``) lists ``(tick, tau)`` of every command published, for tests.
    """

    PUBLISHES = (COMMAND,)
    SUBSCRIBES = (STATE,)

    def __init__(self, node: Node, arm: str, keep_log: bool = False):
        self.node = node
        self.arm = arm
        self.episode: int | None = None
        self.q_ref = np.zeros(7)
        self.sent: list[tuple[int, list[float]]] | None = [] if keep_log else None
        self._pub = node.publisher(COMMAND, arm)
        node.subscribe(STATE, self._on_state, arm=arm)
        node.announce()

    def _on_state(self, msg: ArmState) -> None:
        q = np.asarray(msg.q)
        if msg.episode != self.episode:
            self.episode, self.q_ref = msg.episode, q.copy()
        tau = joint_hold_torque(q, np.asarray(msg.dq), self.q_ref).tolist()
        self._pub.put(arm=self.arm, episode=msg.episode, tick=msg.tick, stamp_ns=msg.stamp_ns,
                      tau=tau)
        if self.sent is not None:
            self.sent.append((msg.tick, tau))
