"""The wire: keys, messages, codec and the in-memory bus."""

from __future__ import annotations

import json

import pytest

from compliant_cell.protocol import (
    COMMAND,
    STATE,
    TOPICS,
    ArmState,
    BadMessage,
    BusConfig,
    JointTorqueCommand,
    MemoryHub,
    Node,
    alive_key,
    decode,
    encode,
    key_matches,
)

Q = [0.1, -0.2, 0.3, -1.5, 0.0, 1.9, 0.7]


def _state(**over):
    fields = dict(sender="sim", arm="master", episode=1, tick=5, q=Q, dq=[0.0] * 7,
                  tau_applied=[0.0] * 7, tau_commanded=[0.0] * 7, wrench_ext=[0.0] * 6,
                  flange_pos=[0.5, 0.0, 0.9],
                  flange_quat=[1.0, 0.0, 0.0, 0.0])
    fields.update(over)
    return fields


def test_keys_are_versioned_and_per_cell():
    assert STATE.key("c1", "master") == "cell/c1/v1/master/state"
    assert COMMAND.keys("c1") == ["cell/c1/v1/master/command", "cell/c1/v1/slave/command"]
    assert alive_key("c1", "sim") == "cell/c1/v1/alive/sim"
    with pytest.raises(ValueError, match="needs an arm"):
        STATE.key("c1")
    with pytest.raises(ValueError, match="invalid cell id"):
        STATE.key("a/b", "master")
    assert len({t.name for t in TOPICS}) == len(TOPICS)


def test_round_trip_is_lossless():
    msg = ArmState(**_state(q=[0.1 + 1e-17, 1 / 3, 2.0 ** -40, -1e300, 0.0, 1.9, 0.7]))
    back = decode(encode(msg), ArmState)
    assert back == msg
    assert json.loads(encode(msg))["schema"] == 1


@pytest.mark.parametrize("payload, reason", [
    (b"\x00\xffnot json", "malformed"),
    (b"[1, 2, 3]", "malformed"),
    (json.dumps(_state(q=Q[:6])).encode(), "wrong_length"),
    (json.dumps(_state(q=Q + [0.0])).encode(), "wrong_length"),
    (json.dumps(_state()).replace("0.3", "NaN").encode(), "non_finite"),
    (json.dumps(_state()).replace("0.3", "Infinity").encode(), "non_finite"),
    (json.dumps({**_state(), "schema": 2}).encode(), "schema_version"),
    (json.dumps({**_state(), "bogus": 1}).encode(), "invalid"),
    (json.dumps(_state(arm="left")).encode(), "invalid"),
    # strict: no string or boolean is taken for a number
    (json.dumps(_state(tick="12")).encode(), "invalid"),
    (json.dumps({**_state(), "schema": True}).encode(), "schema_version"),
    (json.dumps(_state(q=[True] + Q[1:])).encode(), "invalid"),
    (json.dumps(_state(q=["0.1"] + Q[1:])).encode(), "invalid"),
    (json.dumps(_state(episode=1.0)).encode(), "invalid"),
    # nesting beyond the parser's bound
    (json.dumps(_state())[:-1].encode() + b', "x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}",
     "malformed"),
])
def test_decode_names_the_reason(payload, reason):
    with pytest.raises(BadMessage) as err:
        decode(payload, ArmState)
    assert err.value.reason == reason


def test_a_node_refuses_large_payloads_unread_and_its_callbacks_cannot_raise():
    hub = MemoryHub()
    node, other = Node(hub.transport(), "c", "master"), Node(hub.transport(), "c", "sim")
    got = []

    def callback(msg):
        got.append(msg)
        raise RuntimeError("a bug in a service")

    node.subscribe(STATE, callback, arm="master")
    put = other.transport.declare_publisher(STATE.key("c", "master"))
    good = json.dumps(_state()).encode()
    put(good + b" " * STATE.max_bytes)
    put(good)  # decoded, delivered; what the callback raises is counted, not raised
    assert len(got) == 1
    assert node.rejections.snapshot() == {"callback_error": 1, "too_large": 1}


def test_key_matching():
    assert key_matches("cell/a/**", "cell/a/v1/master/state")
    assert key_matches("cell/a/v1/alive/*", "cell/a/v1/alive/sim")
    assert not key_matches("cell/a/v1/alive/*", "cell/b/v1/alive/sim")
    assert not key_matches("cell/a/v1/*", "cell/a/v1/master/state")


def test_memory_bus_delivers_validates_and_counts():
    hub = MemoryHub()
    a, b = Node(hub.transport(), "c", "master"), Node(hub.transport(), "c", "sim")
    got = []
    b.subscribe(COMMAND, got.append, arm="master")
    a.publisher(COMMAND, "master").put(arm="master", tick=3, tau=[0.5] * 7)
    assert [m.tick for m in got] == [3] and got[0].sender == "master" and got[0].seq == 0
    raw = a.transport.declare_publisher(COMMAND.key("c", "master"))
    raw(b"{")
    raw(encode(JointTorqueCommand(sender="master", arm="slave", tau=[0.0] * 7)))
    assert len(got) == 1
    assert b.rejections.snapshot() == {"malformed": 1, "wrong_arm": 1}


def test_memory_bus_liveliness_history_and_loss():
    hub = MemoryHub()
    seen = []
    sim = Node(hub.transport(), "c", "sim")
    ctl = Node(hub.transport(), "c", "master")
    ctl.announce()
    sim.watch_services(lambda s, alive: seen.append((s, alive)))
    assert seen == [("master", True)]  # tokens present before the watch are reported
    ctl.close()
    assert seen[-1] == ("master", False)


def test_bus_config_rejects_bad_values():
    with pytest.raises(ValueError, match="mode"):
        BusConfig(mode="mesh")
    with pytest.raises(ValueError, match="endpoint"):
        BusConfig(connect=("localhost",))
    with pytest.raises(ValueError, match="not found"):
        BusConfig(config_file="/nonexistent.json5")


def test_the_wire_reference_is_the_models_and_their_schemas_check_real_samples():
    """``docs/wire.md`` is what ``cell schema`` writes from the models, and a message's JSON
    Schema (``cell schema TYPE``, for a client in any language) accepts what the cell sends
    and refuses what the decoder refuses."""
    from pathlib import Path

    import jsonschema

    from compliant_cell.protocol.reference import json_schema, markdown, message_types
    from compliant_cell.sim_cell.physics import Cell

    doc = Path(__file__).parent.parent / "docs" / "wire.md"
    assert doc.read_text() == markdown(), "docs/wire.md is stale: cell schema > docs/wire.md"
    for cls in message_types():
        assert f"## {cls.__name__}" in markdown()
    check = jsonschema.Draft202012Validator(json_schema(ArmState))
    fields = Cell().sense_lists("master")
    sample = json.loads(encode(ArmState(sender="sim", arm="master", episode=1, tick=3,
                                        **fields)))
    check.validate(sample)
    assert sample["schema"] == 1  # the wire's name of the header's version
    for bad in ({**sample, "q": sample["q"][:6]}, {**sample, "extra": 1},
                {**sample, "tick": "3"}, {**sample, "schema": 2}):
        assert not check.is_valid(bad)
        with pytest.raises(BadMessage):
            decode(json.dumps(bad).encode(), ArmState)


def test_a_zenoh_session_closes_after_its_running_callbacks_and_opens_with_a_deadline():
    """Real sessions on loopback: ``close`` lets a callback that is still working finish (its
    put goes out, nothing raises: a controller stopped mid-tick printed a traceback) and starts
    no other; ``open_node`` gives up on an endpoint that does not answer at its deadline."""
    import threading
    import time

    from compliant_cell.protocol import Unreachable, ZenohTransport, free_loopback_endpoint
    from compliant_cell.protocol.session import open_node

    ep = free_loopback_endpoint()
    router = ZenohTransport(BusConfig(cell_id="t", mode="router", listen=(ep,), keys=None))
    other = ZenohTransport(BusConfig(cell_id="t", mode="client", connect=(ep,), keys=None))
    try:
        answers, inside, errors = [], threading.Event(), []
        router.subscribe("t/answer", lambda key, data: answers.append(data))
        reply = other.declare_publisher("t/answer")

        def slow(key: str, data: bytes) -> None:
            inside.set()
            time.sleep(0.5)  # the transport is closed meanwhile
            try:
                reply(b"done")
            except Exception as err:  # noqa: BLE001 - what the test looks for
                errors.append(err)

        other.subscribe("t/ask", slow)
        ask = router.declare_publisher("t/ask")
        deadline = time.monotonic() + 10
        while not inside.wait(0.1):  # asked until the subscription has reached the router
            assert time.monotonic() < deadline
            ask(b"go")
        t0 = time.monotonic()
        other.close()
        assert time.monotonic() - t0 >= 0.3  # it waited for the callback
        assert not errors
        deadline = time.monotonic() + 5
        while not answers and time.monotonic() < deadline:
            time.sleep(0.05)
        assert answers == [b"done"]
    finally:
        router.close()
    nowhere = free_loopback_endpoint()
    t0 = time.monotonic()
    with pytest.raises(Unreachable, match="nothing answers"):
        open_node(BusConfig(cell_id="t", mode="client", connect=(nowhere,), keys=None), "x",
                  timeout=1.0)
    assert time.monotonic() - t0 < 10
