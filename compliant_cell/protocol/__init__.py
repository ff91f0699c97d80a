"""The wire: keys as data, typed messages, one codec, sessions, and an in-memory bus; and how a
service process runs until SIGINT or SIGTERM (:func:`serve_until_signal`)."""

from .bus import Node, Rejections, Transport, TypedPublisher
from .codec import ENCODING, REASONS, BadMessage, decode, encode
from .errors import UserError
from .keys import (
    CLOCK,
    COMMAND,
    DEMO_RECORDED,
    EPISODE_CONTROL,
    EVENTS,
    LEADER,
    LEARNED,
    MOTION,
    PARAMS,
    PARAMS_ACK,
    STATE,
    STATUS,
    TELEMETRY,
    TOOLTIP,
    TOPICS,
    TRUTH,
    Topic,
    alive_key,
    alive_pattern,
    validate_cell_id,
)
from .memory import MemoryHub, MemoryTransport, key_matches
from .messages import (
    ARMS,
    COCS,
    SCHEMA_VERSION,
    ArmState,
    CellTruth,
    Clock,
    ControllerStatus,
    DemoRecorded,
    EpisodeControl,
    Event,
    EventKind,
    ImpedanceParams,
    JointMotion,
    JointTorqueCommand,
    LeaderTarget,
    LearnedParams,
    LearnedSummary,
    Message,
    ParamsAck,
    ToolPose,
)
from .session import (
    BusConfig,
    Unreachable,
    ZenohTransport,
    add_bus_args,
    bus_config_from_args,
    endpoint_in_use,
    free_loopback_endpoint,
    open_node,
)
from .signals import serve_until_signal

__all__ = [
    "UserError",
    "ARMS", "COCS", "ControllerStatus", "ImpedanceParams", "ParamsAck", "PARAMS", "PARAMS_ACK",
    "STATUS", "TELEMETRY", "TRUTH", "CellTruth", "SCHEMA_VERSION", "ArmState", "Clock",
    "EpisodeControl", "Event", "EventKind",
    "JointTorqueCommand", "Message", "ENCODING", "REASONS", "BadMessage", "decode", "encode",
    "CLOCK", "COMMAND", "EPISODE_CONTROL", "EVENTS", "STATE", "TOPICS", "Topic", "alive_key",
    "alive_pattern", "validate_cell_id", "Node", "Rejections", "Transport", "TypedPublisher",
    "MemoryHub", "MemoryTransport", "key_matches", "BusConfig", "ZenohTransport",
    "add_bus_args", "bus_config_from_args", "free_loopback_endpoint",
    "endpoint_in_use", "open_node", "Unreachable", "serve_until_signal",
    "LEADER", "DEMO_RECORDED", "LEARNED", "LeaderTarget", "DemoRecorded", "LearnedParams",
    "LearnedSummary",
    "TOOLTIP", "ToolPose", "MOTION", "JointMotion",
]
