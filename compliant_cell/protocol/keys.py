"""Key expressions of the cell, as data.

Each :class:`Topic` names one key pattern under ``cell/<cell_id>/v<version>/`` and the message
type it carries. Services declare what they publish and subscribe as lists of topics (their
``PUBLISHES`` and ``SUBSCRIBES``), so the whole dataflow can be checked without connecting
(``tests/test_topology.py``), and the access-control roles written from them
(:mod:`.acl`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .errors import UserError
from .messages import (
    ARMS,
    SCHEMA_VERSION,
    ArmState,
    CellTruth,
    Clock,
    ControllerStatus,
    DemoRecorded,
    EpisodeControl,
    Event,
    ImpedanceParams,
    JointMotion,
    JointTorqueCommand,
    LeaderTarget,
    LearnedParams,
    Message,
    ParamsAck,
    ToolPose,
)

__all__ = [
    "Topic",
    "TOOLTIP",
    "MOTION",
    "STATE",
    "COMMAND",
    "CLOCK",
    "EPISODE_CONTROL",
    "EVENTS",
    "PARAMS",
    "PARAMS_ACK",
    "STATUS",
    "TRUTH",
    "TELEMETRY",
    "LEADER",
    "DEMO_RECORDED",
    "LEARNED",
    "TOPICS",
    "alive_key",
    "alive_pattern",
    "validate_cell_id",
]

_CELL_ID = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


def validate_cell_id(cell_id: str) -> str:
    """Return ``cell_id`` if it is a single key chunk of letters, digits, ``_`` or ``-``."""
    if not _CELL_ID.match(cell_id):
        raise UserError(
            f"invalid cell id {cell_id!r}: use 1-64 letters, digits, '_' or '-' (no '/', '*')"
        )
    return cell_id


@dataclass(frozen=True)
class Topic:
    """A key pattern relative to ``cell/<id>/v<version>/`` and the type it carries.

    ``pattern`` may hold ``{arm}``; :meth:`key` fills it.
    """

    name: str
    pattern: str
    message: type[Message]
    version: int = SCHEMA_VERSION
    #: Publishers wait rather than drop a sample on a congested link (the control path);
    #: ``False`` for observers' streams, which may lose samples rather than slow the loop.
    lossless: bool = True
    #: Largest payload (bytes) a subscriber decodes; a larger one is refused unread
    #: (``too_large``). About 10x the largest sample measured here: an arm state is 0.8 KB,
    #: parameters 0.6 KB, an episode's ``finished`` event 1.7 KB.
    max_bytes: int = 8192
    #: Who publishes it and who listens (``docs/wire.md``'s table of keys).
    flow: str = ""

    @property
    def per_arm(self) -> bool:
        return "{arm}" in self.pattern

    def key(self, cell_id: str, arm: str | None = None) -> str:
        if self.per_arm:
            if arm not in ARMS:
                raise ValueError(f"topic {self.name!r} needs an arm, one of {ARMS}; got {arm!r}")
            rel = self.pattern.format(arm=arm)
        elif arm is not None:
            raise ValueError(f"topic {self.name!r} is not per arm; got arm={arm!r}")
        else:
            rel = self.pattern
        return f"cell/{validate_cell_id(cell_id)}/v{self.version}/{rel}"

    def keys(self, cell_id: str) -> list[str]:
        """Every concrete key of this topic in one cell."""
        if self.per_arm:
            return [self.key(cell_id, arm) for arm in ARMS]
        return [self.key(cell_id)]


STATE = Topic("state", "{arm}/state", ArmState,
              flow="sim -> that arm's controller")
COMMAND = Topic("command", "{arm}/command", JointTorqueCommand,
                flow="that arm's controller -> sim")
CLOCK = Topic("clock", "clock", Clock,
              flow="sim -> anyone (every 10 ticks)")
EPISODE_CONTROL = Topic("episode_control", "episode/control", EpisodeControl,
                        flow="a client (launcher, `cell run`, you) -> sim")
EVENTS = Topic("events", "events", Event, max_bytes=65536,
               flow="sim -> anyone")

PARAMS = Topic("params", "{arm}/params", ImpedanceParams,
               flow="a client, the learner -> that arm's controller")
PARAMS_ACK = Topic("params_ack", "{arm}/params/ack", ParamsAck,
                   flow="that arm's controller -> anyone")
STATUS = Topic("status", "{arm}/status", ControllerStatus,
               flow="that arm's controller -> anyone (every 10 ticks)")
#: The arm states again, every ``clock_every`` ticks (10): for observers (dashboards), so that
#: they need not receive the 1 kHz stream (measured: that alone slowed lockstep by 15-25 % on
#: 2 cores).
TELEMETRY = Topic("telemetry", "{arm}/telemetry", ArmState, lossless=False,
                  flow="sim -> observers (the state, every 10 ticks)")
#: Ground truth lives under ``truth/``: what a real cell could not measure.
TRUTH = Topic("truth", "truth/cell", CellTruth, lossless=False,
              flow="sim -> dashboards only (ground truth: no controller may subscribe)")

#: Teleoperation: a leader's relative target motions for one arm's controller.
LEADER = Topic("leader", "{arm}/leader", LeaderTarget,
               flow="a teleoperation leader -> that arm's controller")
DEMO_RECORDED = Topic("demo_recorded", "demo/recorded", DemoRecorded,
                      flow="the recorder (`cell demo`) -> the learner")
LEARNED = Topic("learned", "learner/result", LearnedParams, max_bytes=262144,
                flow="the learner -> anyone")
#: An arm's tooltip pose, for the other arm's CoC (configuration F).
TOOLTIP = Topic("tooltip", "{arm}/tooltip", ToolPose,
                flow="that arm's controller -> the other arm's (with `publish_tooltip`)")
#: A reset by motion: joint waypoints for one arm's controller.
MOTION = Topic("motion", "{arm}/motion", JointMotion,
               flow="an orchestrator (`cell run --reset motion`) -> that arm's controller")

TOPICS: tuple[Topic, ...] = (STATE, COMMAND, CLOCK, EPISODE_CONTROL, EVENTS, PARAMS, PARAMS_ACK,
                             STATUS, TRUTH, TELEMETRY, LEADER, DEMO_RECORDED, LEARNED,
                             TOOLTIP, MOTION)


def alive_key(cell_id: str, service: str) -> str:
    """Liveliness token key announcing ``service`` in ``cell_id``."""
    return f"cell/{validate_cell_id(cell_id)}/v{SCHEMA_VERSION}/alive/{service}"


def alive_pattern(cell_id: str) -> str:
    return f"cell/{validate_cell_id(cell_id)}/v{SCHEMA_VERSION}/alive/*"
