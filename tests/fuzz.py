"""Hostile samples for the wire: each a mutation of a valid message that no strict receiver may
accept (so a fuzzed run must equal the unfuzzed one), and who may put them on which key."""

from __future__ import annotations

import json
import random

from compliant_cell.protocol import (
    COMMAND,
    DEMO_RECORDED,
    EPISODE_CONTROL,
    EVENTS,
    LEADER,
    PARAMS,
    PARAMS_ACK,
    STATE,
    TOOLTIP,
    Topic,
    encode,
)
from compliant_cell.protocol.messages import (
    ArmState,
    DemoRecorded,
    EpisodeControl,
    Event,
    ImpedanceParams,
    JointTorqueCommand,
    LeaderTarget,
    ParamsAck,
    ToolPose,
)

Z7 = [0.0] * 7
EYE = [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 100.0]]


def _valid(topic: Topic, arm: str | None, tick: int) -> dict:
    """A valid message of ``topic`` as a JSON object."""
    a = {"arm": arm} if arm else {}
    msg = {
        "command": lambda: JointTorqueCommand(sender=arm, episode=1, tick=tick, tau=Z7, **a),
        "episode_control": lambda: EpisodeControl(sender="operator", action="stop"),
        "state": lambda: ArmState(sender="sim", tick=tick, episode=1, q=Z7, dq=Z7,
                                  tau_applied=Z7, tau_commanded=Z7, wrench_ext=[0.0] * 6,
                                  flange_pos=[0.0] * 3, flange_quat=[1.0, 0, 0, 0], **a),
        "params": lambda: ImpedanceParams(sender="operator", version=1, k_f=EYE, k_theta=EYE,
                                          **a),
        "leader": lambda: LeaderTarget(sender="operator", episode=1, delta=[0.0] * 6, **a),
        "tooltip": lambda: ToolPose(sender=arm, tick=tick, episode=1, pos=[0.0] * 3,
                                    quat=[1.0, 0, 0, 0], **a),
        "demo_recorded": lambda: DemoRecorded(sender="operator", path="demo.arrows", rows=1),
        "params_ack": lambda: ParamsAck(sender=arm, version=1, accepted=True, **a),
        "events": lambda: Event(sender="sim", kind="finished"),
    }[topic.name]()
    return json.loads(encode(msg))


def _first_float_list(obj: dict) -> str | None:
    return next((k for k, v in obj.items() if isinstance(v, list) and v
                 and isinstance(v[0], float)), None)


def mutations(topic: Topic, arm: str | None, tick: int, rng: random.Random) -> bytes:
    """One invalid sample for ``topic``: a random kind of mutation of a valid one."""
    good = _valid(topic, arm, tick)
    text = json.dumps(good)

    def over(**fields):
        return json.dumps({**good, **fields}).encode()

    floats = _first_float_list(good)
    kinds = [
        lambda: b"\x00" + rng.randbytes(rng.randint(0, 300)),
        lambda: text[:rng.randint(1, len(text) - 1)].encode(),
        lambda: over(tick=str(tick)),  # a number as a string
        lambda: over(seq=True),  # a boolean as a number
        lambda: over(schema=True),
        lambda: over(schema=2),
        lambda: over(zz=1),  # an unknown field
        lambda: json.dumps({k: v for k, v in good.items() if k != "sender"}).encode(),
        lambda: text.replace('"stamp_ns": 0', '"stamp_ns": NaN').encode(),
        lambda: over(sender="x" * 65),
        lambda: over(tick=-1),
        lambda: json.dumps([good]).encode(),  # not an object
        lambda: (text[:-1] + ', "n": ' + "[" * 3000 + "]" * 3000 + "}").encode(),  # nesting
        lambda: text.encode() + b" " * (topic.max_bytes + rng.randint(1, 4096)),  # too large
    ]
    if arm:
        kinds.append(lambda: over(arm="left"))
    if floats:
        kinds += [lambda: over(**{floats: [True] + good[floats][1:]}),
                  lambda: over(**{floats: good[floats] + [0.0]}),
                  lambda: over(**{floats: ["1.0"] + good[floats][1:]})]
    return rng.choice(kinds)()


#: Every key a running sim, controllers and learner subscribe to, and the role allowed to put
#: there (the fuzzer holds each role's credentials: the access control lets it through, so it
#: is validation that must refuse).
FUZZED = [(COMMAND, "master", "master"), (COMMAND, "slave", "slave"),
          (EPISODE_CONTROL, None, "operator"),
          (STATE, "master", "sim"), (STATE, "slave", "sim"),
          (PARAMS, "master", "operator"), (PARAMS, "slave", "operator"),
          (LEADER, "master", "operator"), (LEADER, "slave", "operator"),
          (TOOLTIP, "master", "master"), (TOOLTIP, "slave", "slave"),
          (DEMO_RECORDED, None, "operator"),
          (PARAMS_ACK, "master", "master"), (PARAMS_ACK, "slave", "slave"),
          (EVENTS, None, "sim")]
