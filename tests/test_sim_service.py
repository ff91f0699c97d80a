"""Sim service logic on the in-memory bus: lockstep, rejections, eviction, realtime."""

from __future__ import annotations

import json
import queue
import threading

import numpy as np
import pytest

from compliant_cell.protocol import COMMAND, EVENTS, STATE, ArmState, EventKind, MemoryHub, Node
from compliant_cell.services.fused import FusedCell
from compliant_cell.sim_cell.physics import Cell
from compliant_cell.sim_cell.service import SimConfig, SimService
from compliant_cell.sim_cell.summary import ArmCounts, EpisodeSummary


@pytest.fixture(scope="module")
def cell():
    return Cell()  # one compiled model for the module; every episode resets it


def _bad_inputs(cell_id: str, tick: int) -> list[tuple[str, bytes]]:
    """One sample of every kind of bad command, for the master's key, at ``tick``."""
    key = COMMAND.key(cell_id, "master")
    good = {"schema": 1, "seq": 0, "tick": tick, "stamp_ns": 0, "sender": "master",
            "arm": "master", "tau": [0.0] * 7}

    def cmd(**over):
        return (key, json.dumps({**good, **over}).encode())

    return [
        (key, b"\x00garbage{"),
        cmd(tau=[1.0] * 6),
        (key, json.dumps(good).replace("[0.0, 0.0", "[NaN, 0.0", 1).encode()),
        (key, json.dumps(good).replace("[0.0, 0.0", "[Infinity, 0.0", 1).encode()),
        cmd(tick=max(0, tick - 50)),
        cmd(tick=tick + 10_000),
        cmd(episode=10_000),
        cmd(sender="intruder", tau=[50.0] * 7),
        cmd(schema=7),
    ]


#: Rejections per sabotaged tick (NaN and infinity are both non-finite).
EXPECTED = {"malformed": 1, "wrong_length": 1, "non_finite": 2, "stale_tick": 1,
            "future_tick": 1, "future_episode": 1, "unknown_sender": 1, "schema_version": 1}


def _run(cell, tmp_path, name, sabotage: bool, then: int = 0):
    """An episode of 400 ticks (``sabotage``: bad commands at ticks 100 and 101): its summary,
    its tick log, and the summary of ``then`` ticks of a second one (``None``: none)."""
    rec = str(tmp_path / f"{name}.npz")
    fused = FusedCell(SimConfig(tick_log=rec, wait_for_controllers_s=1.0), cell_id="t")
    fused.sim.cell = cell
    if sabotage:
        raw = fused.hub.transport()

        def on_state(key: str, data: bytes) -> None:
            tick = json.loads(data)["tick"]
            if tick in (100, 101):
                for k, payload in _bad_inputs("t", tick):
                    raw.declare_publisher(k)(payload)

        raw.subscribe(STATE.key("t", "master"), on_state)
    summary = fused.run(400)
    log = dict(np.load(rec))  # before a second episode writes its own
    again = fused.run(then) if then else None
    fused.close()
    return summary, log, again


def test_lockstep_applies_each_controllers_command_of_that_tick(cell, tmp_path):
    summary, log, _ = _run(cell, tmp_path, "clean", sabotage=False)
    for arm in ("master", "slave"):
        assert summary.arms[arm] == ArmCounts(applied=400, held=0, deadline_misses=0,
                                              evicted=None)
        np.testing.assert_array_equal(log[f"{arm}/cmd_tick"], log[f"{arm}/tick"])
        np.testing.assert_array_equal(log[f"{arm}/cmd_seq"], np.arange(400))


def test_bad_commands_are_counted_and_never_applied(cell, tmp_path):
    clean, clean_log, _ = _run(cell, tmp_path, "clean", sabotage=False)
    dirty, dirty_log, next_one = _run(cell, tmp_path, "dirty", sabotage=True, then=20)
    assert dirty.rejections == {k: 2 * n for k, n in EXPECTED.items()}  # two ticks
    assert next_one.rejections == {}  # an episode's own: none in the next one
    assert dirty.qpos == clean.qpos and dirty.qvel == clean.qvel
    np.testing.assert_array_equal(dirty_log["master/tau_applied"], clean_log["master/tau_applied"])
    assert dirty.arms["master"].applied == 400


class _Master:
    """A scripted controller for the master: ``tau(tick)`` is its command at each tick
    (``None``: it stays silent); at ``vanish_at`` it drops its liveliness token."""

    def __init__(self, hub: MemoryHub, tau, vanish_at: int | None = None):
        self.node = Node(hub.transport(), "t", "master")
        self.pub = self.node.publisher(COMMAND, "master")
        self.tau, self.vanish_at = tau, vanish_at
        self.node.subscribe(STATE, self.on_state, arm="master")
        self.node.announce()

    def on_state(self, msg: ArmState) -> None:
        if msg.tick == self.vanish_at:
            self.node.close()
            return
        tau = self.tau(msg.tick)
        if tau is not None:
            self.pub.put(arm="master", tick=msg.tick, tau=tau)


@pytest.mark.parametrize("vanish", [True, False])
def test_a_vanished_or_silent_controller_is_a_fault_that_holds_the_cell(cell, vanish):
    hub = MemoryHub()
    from compliant_cell.controllers.hold import HoldController

    HoldController(Node(hub.transport(), "t", "slave"), "slave")
    _Master(hub, lambda tick: [0.0] * 7 if tick < 50 else None, vanish_at=50 if vanish else None)
    sim = SimService(Node(hub.transport(), "t", "sim"),
                     SimConfig(evict_after_s=0.3, deadline_s=0.1), cell=cell)
    from compliant_cell.sim_cell.initial import InitialCondition

    sim.reset(InitialCondition())
    q0 = cell.data.qpos[cell.arms["master"].qpos].copy()
    summary = sim.run_episode(300)
    master, slave = summary.arms["master"], summary.arms["slave"]
    # the tick after the master's last command holds both arms, and the episode ends on it
    assert master.applied == 50 and master.held == 1
    assert slave.applied == 50 and slave.held == 1
    assert summary.ticks == 51
    assert summary.outcome.outcome == "fault"
    assert summary.fault.arm == "master" and summary.fault.held_tick == 50
    assert ("liveliness" in summary.fault.reason) == vanish
    assert np.abs(cell.data.qpos[cell.arms["master"].qpos] - q0).max() < 0.01
    if vanish:  # a controller that comes back drives the next episode from its first tick
        HoldController(Node(hub.transport(), "t", "master"), "master")
        sim.reset(InitialCondition())
        again = sim.run_episode(100)
        assert again.fault is None and again.arms["master"].applied == 100


def test_a_controller_gone_after_the_last_tick_ends_nothing(cell, monkeypatch):
    """A controller that stops as the episode does (its liveliness lost after the last tick,
    before the summary: ``cell up`` stopped with Ctrl-C) is no fault of that episode, and the
    summary is whole."""
    hub = MemoryHub()
    from compliant_cell.controllers.hold import HoldController
    from compliant_cell.sim_cell.initial import InitialCondition

    HoldController(Node(hub.transport(), "t", "slave"), "slave")
    master = HoldController(Node(hub.transport(), "t", "master"), "master")
    sim = SimService(Node(hub.transport(), "t", "sim"), SimConfig(), cell=cell)
    finish = SimService._finish

    def gone_first(self):
        master.node.close()  # its token drops: the sim hears of it before it sums up
        finish(self)

    monkeypatch.setattr(SimService, "_finish", gone_first)
    sim.reset(InitialCondition())
    summary = sim.run_episode(20)
    assert summary.ticks == 20 and summary.fault is None
    assert summary.arms["master"].applied == 20 and summary.arms["master"].held == 0


def test_a_free_running_episode_gives_way_to_an_episode_asked_for():
    """``cell up`` without ``--ticks`` steps an episode with no end of its own; a client's
    reset (``cell run --join``) ends it as a stop does, and its own episode runs next, its
    summary its own (not the ``finished`` of the episode that gave way)."""
    fused = FusedCell(SimConfig(wait_for_controllers_s=5.0))
    fused.serve_in_thread()
    try:
        client = fused.client()
        client.control("reset", angle_deg=0.0)
        client.control("start")  # no tick count, not until the outcome
        first = client.wait_event(EventKind.STARTED, timeout=30).episode
        summary = client.run_episode(25, 4.0, timeout=60)
        ended = client.wait_event(EventKind.FINISHED, timeout=5, episode=first)
        assert ended.detail["ticks"] >= 1
        assert summary.ticks == 25
        assert [e.episode for e in client.events if e.kind == EventKind.FINISHED] == [
            first, first + 1]
        # and one asked for while the free-running one still waits to start (or has just)
        client.control("reset", angle_deg=0.0)
        client.control("start")
        client.control("reset", angle_deg=0.0)
        client.control("start", ticks=10)
        last = client.wait_event(EventKind.FINISHED, timeout=30, episode=first + 3)
        client.wait_event(EventKind.FINISHED, timeout=5, episode=first + 2)
        assert last.detail["ticks"] == 10
    finally:
        fused.close()


def test_realtime_holds_an_arm_without_fresh_commands(cell):
    hub = MemoryHub()
    from compliant_cell.controllers.hold import HoldController
    from compliant_cell.sim_cell.initial import InitialCondition

    HoldController(Node(hub.transport(), "t", "slave"), "slave")
    sim = SimService(Node(hub.transport(), "t", "sim"),
                     SimConfig(mode="realtime", wait_for_controllers_s=0.2), cell=cell)
    sim.reset(InitialCondition())
    summary = sim.run_episode(200)
    assert summary.arms["master"].held == 200
    slave = summary.arms["slave"]
    assert slave.applied + slave.held == 200
    # answered in-line: every command answers the tick it is applied at
    assert slave.applied == 200, slave
    assert summary.wall_s >= 0.195  # paced by the wall clock: 1 ms a tick, never faster


def test_sim_config_rejects_bad_values():
    with pytest.raises(ValueError, match="mode"):
        SimConfig(mode="fast")
    with pytest.raises(ValueError, match="unknown arms"):
        SimConfig(controllers={"left": "x"})
    with pytest.raises(ValueError, match="deadline_s"):
        SimConfig(deadline_s=0)


@pytest.mark.parametrize("tau, why", [([87.5] + [0.0] * 6, "torque limit: joint 1"),
                                      ([0.0] * 4 + [1.5, 0.0, 0.0], "torque-rate limit: joint 5")])
def test_a_command_beyond_the_pandas_limits_is_a_fault_not_clipped(cell, tau, why):
    from compliant_cell.controllers.hold import HoldController
    from compliant_cell.sim_cell.initial import InitialCondition

    hub = MemoryHub()
    HoldController(Node(hub.transport(), "t", "slave"), "slave")
    _Master(hub, lambda tick: tau if tick >= 20 else [0.0] * 7)  # jumps at tick 20
    sim = SimService(Node(hub.transport(), "t", "sim"), SimConfig(), cell=cell)
    sim.reset(InitialCondition())
    summary = sim.run_episode(100)
    assert summary.outcome.outcome == "fault" and why in summary.fault.reason
    assert summary.ticks == 21 and summary.arms["master"].applied == 20
    assert summary.arms["master"].held == 1 and summary.arms["slave"].held == 1


def test_the_sensing_noise_drawn_in_blocks_is_the_noise_drawn_each_state():
    """The sim draws its sensing noise a block of states at a time: across a block's end the
    numbers are those of drawing each state's, per arm 7 joint values then 6 F/T values."""
    from compliant_cell.sim_cell.noise import _FT_NOISE_SCALE, SensingNoise

    joint, ft = 2e-5, 0.05
    noise = SensingNoise(7, joint, ft)
    reference = np.random.default_rng([7, 0x5E45])
    for _ in range(SensingNoise.BLOCK + 3):
        for q_noise, ft_noise in noise.draw():  # per arm
            q = reference.normal(0.0, joint, 7)
            w = reference.normal(0.0, 1.0, 6) * (ft * _FT_NOISE_SCALE)
            assert q_noise.tolist() == q.tolist()
            assert ft_noise.tolist() == w.tolist()


class _Lagging:
    """A controller of the master that answers each state from a thread of its own, as one
    over a network does, holding its answers from tick ``hold_at`` of episode 1 on until
    :attr:`release` is set (:attr:`holding` says it got there): its commands are on their way
    when the episode is taken over. :attr:`answered` lists the states it answered, each once
    the sim has had its command (the in-memory bus delivers in the put)."""

    def __init__(self, hub: MemoryHub, hold_at: int):
        self.node = Node(hub.transport(), "t", "master")
        self.pub = self.node.publisher(COMMAND, "master")
        self.hold_at = hold_at
        self.holding, self.release = threading.Event(), threading.Event()
        self.answered: list[tuple[int, int]] = []  # (episode, tick) of each command sent
        self._answered = threading.Condition()
        self._states: queue.Queue[ArmState] = queue.Queue()
        self.node.subscribe(STATE, self._states.put, arm="master")
        threading.Thread(target=self._answer, daemon=True).start()
        self.node.announce()

    def _answer(self) -> None:
        while True:
            msg = self._states.get()
            if msg.episode == 1 and msg.tick >= self.hold_at and not self.release.is_set():
                self.holding.set()
                self.release.wait()
            self.pub.put(arm="master", episode=msg.episode, tick=msg.tick, tau=[0.0] * 7)
            with self._answered:
                self.answered.append((msg.episode, msg.tick))
                self._answered.notify_all()

    def wait_answered(self, episode: int, tick: int, timeout: float = 30.0) -> bool:
        """Wait until the state of ``tick`` of ``episode`` has been answered."""
        with self._answered:
            return self._answered.wait_for(lambda: (episode, tick) in self.answered, timeout)


def _serving(cell, make_master, **config):
    """A sim serving episode controls on a thread of its own (as the sim process does), the
    slave driven by a hold controller and the master by ``make_master(hub)``, and a client:
    ``(master, sim, client)``. Deadlines are long: the tests hold commands back themselves."""
    from compliant_cell.controllers.hold import HoldController
    from compliant_cell.sim_cell.client import CellClient

    hub = MemoryHub()
    HoldController(Node(hub.transport(), "t", "slave"), "slave")
    master = make_master(hub)
    sim = SimService(Node(hub.transport(), "t", "sim"),
                     SimConfig(deadline_s=60.0, wait_for_controllers_s=5.0, **config), cell=cell)
    threading.Thread(target=sim.serve, daemon=True).start()
    return master, sim, CellClient(Node(hub.transport(), "t", "tester"))


@pytest.mark.parametrize("mode, hold_at", [("lockstep", 30), ("lockstep", 0), ("realtime", 30)])
def test_commands_on_their_way_when_a_reset_takes_over_are_no_ones_fault(cell, mode, hold_at):
    """``cell up``'s free-running episode gives way to ``cell run --join``'s reset while the
    master's commands for the ticks it was sent are still on their way: those answer states
    the reset superseded. They are neither rejections (of that episode, of the next, or at the
    sim's exit) nor a held tick; the next episode runs as usual. At tick 0 the episode that
    gave way has no step at all."""
    master, sim, client = _serving(cell, lambda hub: _Lagging(hub, hold_at), mode=mode)
    try:
        client.control("reset", angle_deg=0.0)
        client.control("start")  # cell up: no tick count
        assert master.holding.wait(30)
        mark = client.mark()
        client.control("reset", angle_deg=0.0)  # cell run --join takes over
        client.wait_event(EventKind.RESET, timeout=30, after=mark, episode=2)
        master.release.set()  # what was on its way arrives
        client.control("start", ticks=20)
        ended = EpisodeSummary.model_validate(
            client.wait_event(EventKind.FINISHED, timeout=30, episode=1).detail)
        joined = EpisodeSummary.model_validate(
            client.wait_event(EventKind.FINISHED, timeout=30, episode=2).detail)
    finally:
        sim.shutdown_now()
    if mode == "lockstep":  # the tick whose command is on its way is not stepped: none held
        assert ended.ticks == hold_at and ended.final_tick == hold_at
        assert ended.arms["master"] == ArmCounts(applied=hold_at, held=0, deadline_misses=0,
                                                 evicted=None)
        assert ended.arms["slave"].held == 0
    assert ended.rejections == {} and joined.rejections == {}
    assert joined.ticks == 20 and joined.fault is None
    assert sim.node.rejections.snapshot() == {}  # the sim's exit line
    assert not [e for e in client.events if e.kind == EventKind.REJECTED]
    if mode == "lockstep":  # dropped, and said so: the one state left unanswered
        assert sim.superseded == {"master": 1}


def test_a_command_on_its_way_when_a_stop_ends_the_episode_is_dropped_before_any_reset(cell):
    """A stop ends a lockstep episode while its tick waits for the master's command; the
    command comes after the episode has ended, before any reset: it is dropped as superseded
    (the episode it names is over), not rejected as a command for a tick not yet out."""
    master, sim, client = _serving(cell, lambda hub: _Lagging(hub, 10))
    try:
        client.control("reset", angle_deg=0.0)
        client.control("start")
        assert master.holding.wait(30)
        client.control("stop")
        ended = EpisodeSummary.model_validate(
            client.wait_event(EventKind.FINISHED, timeout=30, episode=1).detail)
        master.release.set()
        master.wait_answered(1, 10)
    finally:
        sim.shutdown_now()
    assert (1, 10) in master.answered and sim.episode == 1  # no reset since
    assert ended.ticks == 10 and ended.arms["master"].held == 0
    assert sim.superseded == {"master": 1}
    assert sim.node.rejections.snapshot() == {}


class _Late:
    """A controller of the master that answers each state at once but episode 1's from tick
    ``late_tick`` on: :attr:`withheld` says it got there. Its answer to episode 1's state of
    ``late_tick`` comes once episode 2's state of that tick is out, just before that one's
    (a command delayed on its way as a reset took over the episode). :attr:`seq` is the
    ``seq`` of each command sent, by (episode, tick)."""

    def __init__(self, hub: MemoryHub, late_tick: int):
        self.node = Node(hub.transport(), "t", "master")
        self.pub = self.node.publisher(COMMAND, "master")
        self.late_tick = late_tick
        self.withheld = threading.Event()
        self.seq: dict[tuple[int, int], int] = {}
        self._late: ArmState | None = None
        self.node.subscribe(STATE, self._on_state, arm="master")
        self.node.announce()

    def _answer(self, msg: ArmState) -> None:
        sent = self.pub.put(arm="master", episode=msg.episode, tick=msg.tick, tau=[0.0] * 7)
        self.seq[msg.episode, msg.tick] = sent.seq

    def _on_state(self, msg: ArmState) -> None:
        if msg.episode == 1 and msg.tick >= self.late_tick:
            if msg.tick == self.late_tick:
                self._late = msg
            self.withheld.set()
            return
        if msg.episode == 2 and msg.tick == self.late_tick and self._late is not None:
            self._answer(self._late)
            self._late = None
        self._answer(msg)


@pytest.mark.parametrize("mode, late_tick", [("lockstep", 0), ("lockstep", 30),
                                             ("realtime", 0), ("realtime", 30)])
def test_a_late_command_of_the_episode_taken_over_is_never_the_next_ones(cell, tmp_path, mode,
                                                                         late_tick):
    """The command for episode 1's tick ``late_tick`` arrives once episode 2 has published
    that tick: it answers a state the reset superseded, so it is dropped (``superseded``), and
    the tick applies episode 2's own command, taken as usual. A tick number alone cannot tell
    them apart (lockstep at tick 0; realtime in an episode short enough that its own commands
    have not passed the late one's tick)."""
    master, sim, client = _serving(cell, lambda hub: _Late(hub, late_tick), mode=mode,
                                   tick_log=str(tmp_path / "ep{episode}.npz"))
    try:
        client.control("reset", angle_deg=0.0)
        client.control("start")  # cell up: no tick count
        assert master.withheld.wait(30)
        client.control("reset", angle_deg=0.0)  # cell run --join takes over
        client.control("start", ticks=late_tick + 20)
        joined = EpisodeSummary.model_validate(
            client.wait_event(EventKind.FINISHED, timeout=30, episode=2).detail)
    finally:
        sim.shutdown_now()
    log = np.load(tmp_path / "ep2.npz")
    assert log["master/tick"][late_tick] == late_tick
    assert log["master/cmd_tick"][late_tick] == late_tick
    assert log["master/cmd_seq"][late_tick] == master.seq[2, late_tick]  # its own
    assert joined.arms["master"].applied == late_tick + 20 and joined.arms["master"].held == 0
    assert joined.rejections == {} and sim.node.rejections.snapshot() == {}
    assert joined.superseded == {"master": 1} and sim.superseded == {"master": 1}


def test_a_command_naming_an_episode_not_begun_is_rejected(cell):
    """A command of the right tick naming a later episode than the sim's is refused, counted
    as ``future_episode`` with a reason saying so, and the tick waits for the right one."""
    from compliant_cell.controllers.hold import HoldController
    from compliant_cell.sim_cell.initial import InitialCondition

    hub = MemoryHub()
    HoldController(Node(hub.transport(), "t", "slave"), "slave")
    node = Node(hub.transport(), "t", "master")
    ahead = node.publisher(COMMAND, "master")
    events = []
    Node(hub.transport(), "t", "tester").subscribe(EVENTS, events.append)

    def first_ahead(msg: ArmState) -> None:  # before the controller's own answer
        if msg.tick == 5:
            ahead.put(arm="master", episode=msg.episode + 1, tick=msg.tick, tau=[0.0] * 7)

    node.subscribe(STATE, first_ahead, arm="master")
    HoldController(node, "master")
    sim = SimService(Node(hub.transport(), "t", "sim"), SimConfig(), cell=cell)
    sim.reset(InitialCondition())
    summary = sim.run_episode(10)
    assert summary.rejections == {"future_episode": 1} and summary.superseded == {}
    assert summary.arms["master"].applied == 10
    rejected = [e.detail for e in events if e.kind == EventKind.REJECTED]
    assert len(rejected) == 1 and rejected[0]["reason"] == "future_episode"
    assert "episode 2" in rejected[0]["detail"] and "episode 1" in rejected[0]["detail"]
