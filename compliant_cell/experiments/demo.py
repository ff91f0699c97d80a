"""``cell demo``: record a teleoperated demonstration in the cell.

The sim and both impedance controllers start as processes (the master reporting its status at
every tick, for the recording), or with ``--join`` the cell already up is used (``cell up``,
compose: the ``teleop`` service), or with ``fused`` they run in this process: a scripted or
replayed leader in lockstep on the sweep path (:class:`DirectCell`), a keyboard on the in-memory
bus (:class:`FusedCell`; in real time too: the keyboard's default, where no message crosses a
process, so a leader step is never late however few the cores); this process hosts the leader
(so a keyboard source has the terminal) and the recorder. The master follows the leader, stiff
at its wrist, the CoC the paper learns at; the slave holds stiff at its tooltip. The episode
ends when the leader says so, and the file is closed; Ctrl-C closes it too, and a crash leaves
every batch written so far.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace

from ..control.gains import CELL_GAINS, Gains
from ..control.presets import ArmSetup, Configuration, arm_params
from ..control.workpieces import TOOLTIP_OFFSETS
from ..learner.demo_file import DemoWriter
from ..protocol import ARMS, BusConfig, EventKind, MemoryHub, Node
from ..protocol.errors import UserError
from ..services.direct import DirectCell
from ..services.fused import FusedCell
from ..services.launcher import cell_processes, joined_cell
from ..sim_cell.service import SimConfig
from ..teleop.leader import LeaderService
from ..teleop.recorder import DemoRecorder
from ..teleop.sources import (
    LATENCY,
    HandModel,
    KeyboardSource,
    ScriptedTeacher,
    TeacherModel,
    make_source,
)

__all__ = ["DemoConfig", "DEMONSTRATION", "demo_params", "record_demo", "summary_lines",
           "print_summary"]


@dataclass(frozen=True)
class DemoConfig:
    out: str
    source: str = "scripted"
    angle_deg: float = 6.0
    seed: int = 0
    standoff_m: float = 0.02
    replay: str | None = None
    mode: str = "lockstep"
    bus: BusConfig | None = None
    timeout_s: float = 900.0
    #: Record on the cell already up at ``bus`` (``cell up``, compose) instead of starting one;
    #: its master must publish its status every tick (``cell up`` starts it so).
    join: bool = False
    #: Run the cell in this process: in lockstep with a scripted or replayed leader on the
    #: sweep path (:class:`DirectCell`, the leader and the recorder on an in-memory bus), the
    #: same demonstration tick for tick, without processes (a robustness study's many demos);
    #: otherwise on the in-memory bus (:class:`FusedCell`): a keyboard's, whose leader then
    #: answers every status within its tick.
    fused: bool = False
    #: The scripted teacher's hand (``None``: :class:`TeacherModel`'s defaults).
    teacher: TeacherModel | None = None
    #: The keyboard's hand (:class:`HandModel`: it gives way to the contact; ``False``: keys
    #: only, the target stiff).
    hand: bool = True
    #: The controller settings of both arms while it records (:func:`demo_params`). The
    #: scripted teacher's and the keyboard's hand models assume the cell's stiffness
    #: (``HandModel.follower_stiffness``).
    gains: Gains = CELL_GAINS

    def __post_init__(self) -> None:
        if self.source == "replay" and not self.replay:
            raise UserError("--source replay needs --replay FILE")
        if self.source != "replay" and self.replay:
            raise UserError("--replay FILE is only for --source replay")
        if self.teacher is not None and self.source != "scripted":
            raise UserError("a teacher model is only for --source scripted")
        if self.fused and self.join:
            raise UserError("--fused runs a cell of its own: not with --join")
        if not self.hand and self.source != "keyboard":
            raise UserError("--no-hand is only for --source keyboard")
        out = Path(self.out)
        if not out.parent.is_dir():
            raise UserError(f"cannot write {out}: no directory {out.parent}")


#: The demonstration's set-up: the master stiff at its wrist and not moving by itself (the
#: leader moves its target), the slave stiff at its tooltip.
DEMONSTRATION = Configuration("demo", "master stiff at the wrist following the leader, slave "
                              "stiff", ArmSetup("wrist"), ArmSetup("tooltip"))


def demo_params(gains: Gains = CELL_GAINS) -> dict[str, dict]:
    """Each arm's impedance parameters during a demonstration (:data:`DEMONSTRATION`) with
    ``gains``."""
    return {arm: arm_params(DEMONSTRATION, arm, gains=gains) for arm in ARMS}


@contextmanager
def _cell(cfg: DemoConfig):
    """(supervisor, client): a cell of the demo's own, or the one joined (no supervisor: a
    stand-in that never reports a death)."""
    if cfg.fused:
        fused = FusedCell(SimConfig(mode=cfg.mode), cell_id=f"demo{os.getpid()}",
                          controller="impedance", options={"master": {"status_every": 1}})
        fused.serve_in_thread()
        try:
            yield _NO_SUPERVISOR, fused.client("demo")
        finally:
            fused.close()
        return
    if not cfg.join:
        with cell_processes(cfg.bus, "demo", mode=cfg.mode,
                            extra_args={"master": ("--status-every", "1")}) as cell:
            yield cell
        return
    with joined_cell(cfg.bus, "teleop") as client:
        yield _NO_SUPERVISOR, client


#: A supervisor's stand-in for a cell this process does not supervise: never reports a death.
_NO_SUPERVISOR = SimpleNamespace(died=threading.Event(), dead=None, tail=lambda _: "")


def record_demo(cfg: DemoConfig, progress=print) -> dict:
    """Run one demonstration and write it to ``cfg.out``; return its summary (``interrupted``:
    Ctrl-C ended it, the file holds what came before)."""
    options = {"path": cfg.replay} if cfg.source == "replay" else (
        {"seed": cfg.seed, "model": cfg.teacher} if cfg.source == "scripted" else
        {"hand": HandModel() if cfg.hand else None})
    source = make_source(cfg.source, **options)
    if cfg.source == "keyboard":
        source.attach()
    params = demo_params(cfg.gains)
    interrupted = threading.Event()
    # Ctrl-C ends the recording cleanly; only a main thread can take signals (a Dask worker
    # runs this in a thread of its own, and its nanny stops it)
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set()) if main else None
    try:
        if cfg.fused and cfg.mode == "lockstep" and not isinstance(source, KeyboardSource):
            return _record_direct(cfg, source, params, interrupted, progress)
        with _cell(cfg) as (sup, client):
            cell_id, transport = client.node.cell_id, client.node.transport
            meta = _meta(cfg, source, params, cell_id)
            leader = LeaderService(Node(transport, cell_id, "leader"), source,
                                   lockstep=cfg.mode == "lockstep",
                                   watch_state=isinstance(source, KeyboardSource))
            with DemoWriter(cfg.out, meta) as writer:
                recorder = DemoRecorder(Node(transport, cell_id, "recorder"), writer,
                                        end_tick=lambda: leader.final_tick)
                mark = client.mark()
                episode = client.reset(cfg.angle_deg, cfg.seed, cfg.standoff_m)
                leader.arm_for(episode)
                recorder.start(episode)
                client.start_with(episode, params)
                progress(f"[demo] recording episode {episode} from the {cfg.source} leader "
                         f"to {cfg.out}")
                deadline = time.monotonic() + cfg.timeout_s
                while not (leader.done.is_set() or interrupted.is_set() or sup.died.is_set()):
                    if time.monotonic() > deadline:
                        break
                    leader.done.wait(0.2)
                ended = _ended(cfg, leader, interrupted, sup)
                if leader.done.is_set():  # let the follower apply the last target first
                    recorder.wait_tick(leader.last_apply_tick, timeout=10.0)
                client.control("stop")
                finished = (client.wait_event(EventKind.FINISHED, timeout=30, after=mark,
                                              episode=episode).detail
                            if not sup.died.is_set() else {})
                recorder.stop()
            recorder.announce_file(ended)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    return _summary(cfg, writer, recorder, leader, ended, episode, interrupted, finished)


def _ended(cfg: DemoConfig, leader: LeaderService, interrupted: threading.Event,
           sup=_NO_SUPERVISOR) -> str:
    """Why the demonstration ended (``sup``: the cell's supervisor, if it has one)."""
    return (leader.why if leader.done.is_set() else "interrupted (Ctrl-C)"
            if interrupted.is_set() else
            f"{sup.dead[0]} died:\n{sup.tail(sup.dead[0])}" if sup.died.is_set()
            else f"timed out after {cfg.timeout_s:g} s")


def _summary(cfg: DemoConfig, writer: DemoWriter, recorder: DemoRecorder,
             leader: LeaderService, ended: str, episode: int, interrupted: threading.Event,
             finished: dict) -> dict:
    """:func:`record_demo`'s summary; ``finished``: the episode's summary as the sim's
    ``finished`` event carries it (``EpisodeSummary.to_json``; empty: none came)."""
    return {"file": cfg.out, "rows": writer.rows, "ended": ended, "episode": episode,
            "interrupted": interrupted.is_set(),
            "gaps": recorder.gaps, "leader_steps": leader.steps,
            "leader_late": recorder.leader_late, "leader_off_schedule": leader.off_schedule,
            "duration_s": writer.rows / 1000.0,
            "outcome": (finished.get("outcome") or {}).get("outcome"),
            "rejections": finished.get("rejections"), "time_mode": cfg.mode,
            "cell": "fused" if cfg.fused else "joined" if cfg.join else "processes",
            "ticks": finished.get("ticks"), "wall_s": finished.get("wall_s"),
            "deadline_misses": {arm: a.get("deadline_misses")
                                for arm, a in (finished.get("arms") or {}).items()}}


def _meta(cfg: DemoConfig, source, params: dict[str, dict], cell_id: str) -> dict:
    """The demonstration file's description of itself."""
    return {"source": cfg.source, "seed": cfg.seed, "angle_deg": cfg.angle_deg,
            "standoff_m": cfg.standoff_m, "replay": cfg.replay, "arm": "master",
            "coc": "wrist", "params": params, "tooltip_offsets": TOOLTIP_OFFSETS,
            "teacher": asdict(source.m) if isinstance(source, ScriptedTeacher) else None,
            "hand": (asdict(source.hand) if isinstance(source, KeyboardSource)
                     and source.hand is not None else None),
            "fused": cfg.fused,
            "control_rate_hz": 1000.0, "time_mode": cfg.mode, "cell_id": cell_id,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def _record_direct(cfg: DemoConfig, source, params: dict[str, dict],
                   interrupted: threading.Event, progress) -> dict:
    """A fused lockstep demonstration of a scripted or replayed leader on the sweep path
    (:class:`~..services.direct.DirectCell`): the sim's and both controllers' cores in this
    thread, the master's states and statuses of every tick published on an in-memory bus to
    the leader and the recorder, the leader's targets back to the master from there. The
    same file, row for row, as over processes (``tests/test_demo.py``); the episode ends with
    the tick of the leader's last target."""
    hub = MemoryHub(messages=True)
    cell_id = f"demo{os.getpid()}"

    def node(service: str) -> Node:
        return Node(hub.transport(), cell_id, service)

    cell = DirectCell(SimConfig(mode=cfg.mode), listeners=node("sim"))
    leader = LeaderService(node("leader"), source, lockstep=True)
    deadline = time.monotonic() + cfg.timeout_s
    with DemoWriter(cfg.out, _meta(cfg, source, params, cell_id)) as writer:
        recorder = DemoRecorder(node("recorder"), writer, end_tick=lambda: leader.final_tick)

        def started(episode: int) -> None:
            leader.arm_for(episode)
            recorder.start(episode)
            progress(f"[demo] recording episode {episode} from the {cfg.source} leader to "
                     f"{cfg.out}")

        def stop() -> bool:
            return (interrupted.is_set() or time.monotonic() > deadline
                    or (leader.done.is_set() and recorder.last_tick >= leader.last_apply_tick))

        summary = cell.run(params, cfg.angle_deg, cfg.seed, until_outcome=False,
                           standoff=cfg.standoff_m, started=started, stop=stop)
        recorder.stop()
    ended = _ended(cfg, leader, interrupted)
    recorder.announce_file(ended)
    return _summary(cfg, writer, recorder, leader, ended, cell.core.episode, interrupted,
                    summary.to_json())


#: A demonstration's late leader steps above this share (%) are a schedule not kept: the
#: summary says so and why.
LATE_SHARE_PCT = 1.0


def summary_lines(summary: dict) -> list[str]:
    """The summary of :func:`record_demo` for a person: what was recorded, and how well the
    cell kept its schedule, each count with what it means."""
    steps, late = summary["leader_steps"], summary["leader_late"]
    share = 100.0 * late / steps if steps else 0.0
    lines = [f"{summary['rows']} samples ({summary['duration_s']:.1f} s) in {summary['file']}: "
             f"{summary['ended']}",
             f"sim's view of the episode: {summary['outcome'] or 'undecided'}",
             f"leader steps {steps}, {late} late ({share:.1f} %), "
             f"{summary['leader_off_schedule']} off schedule: a late step reached the follower "
             f"after the tick it was for ({LATENCY} ticks after the status it answers) and was "
             f"applied at once; an off-schedule one answered a later status than its own",
             f"gaps {summary['gaps']}: ticks with no row in the file (their state or status "
             f"never reached the recorder)"]
    if summary["time_mode"] == "lockstep":
        lines.append("lockstep: the follower holds each tick until its target is there, so no "
                     "step can be late and the run repeats tick for tick")
    elif summary.get("ticks") and summary.get("wall_s"):
        sim_s = summary["ticks"] / 1000.0
        misses = sum(n or 0 for n in summary["deadline_misses"].values())
        lines.append(f"real time, cell {summary['cell']}: {sim_s:.1f} s simulated in "
                     f"{summary['wall_s']:.1f} s, {misses} controller deadline misses (a tick "
                     f"that held an arm or applied an older command)")
    if share > LATE_SHARE_PCT or (summary["gaps"] and summary["cell"] != "fused"):
        lines.append(f"{share:.1f} % of the leader's steps came late and {summary['gaps']} ticks "
                     f"are missing: the round trip from the follower's status through this "
                     f"process to its next target took longer than the link's {LATENCY} ticks, "
                     f"and the recorder fell behind the 1 kHz streams (processes competing for "
                     f"this machine's cores); the keys then reach the arm later than they should "
                     f"and the file does not repeat. A cell fused in this process (the keyboard's "
                     f"default) answers every status within its tick")
    return lines


def print_summary(summary: dict) -> None:
    for line in summary_lines(summary):
        print(f"[demo] {line}")
