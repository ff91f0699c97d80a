"""``cell demo``: record a teleoperated demonstration in the cell.

The sim and both impedance controllers start as processes (the master reporting its status at
every tick, for the recording), or with ``--join`` the cell already up is used (``cell up``,
compose: the ``teleop`` service); this process hosts the leader (so a keyboard source has the
terminal) and the recorder. The master follows the leader, stiff at its wrist, the CoC the paper
learns at; the slave holds stiff at its tooltip. The episode ends when the leader says so, and
the file is closed; Ctrl-C closes it too, and a crash leaves every batch written so far.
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

from ..control.presets import ArmSetup, Configuration, arm_params
from ..control.workpieces import TOOLTIP_OFFSETS
from ..learner.demo_file import DemoWriter
from ..protocol import ARMS, BusConfig, EventKind, Node
from ..services.fused import FusedCell
from ..services.launcher import cell_processes, joined_cell
from ..teleop.leader import LeaderService
from ..teleop.recorder import DemoRecorder
from ..teleop.sources import ScriptedTeacher, TeacherModel, make_source

__all__ = ["DemoConfig", "DEMONSTRATION", "demo_params", "record_demo", "print_summary"]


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
    #: Run the cell in this process on the in-memory bus (:class:`FusedCell`): the same
    #: demonstration tick for tick, without processes (a robustness study's many demos).
    fused: bool = False
    #: The scripted teacher's hand (``None``: :class:`TeacherModel`'s defaults).
    teacher: TeacherModel | None = None

    def __post_init__(self) -> None:
        if self.source == "replay" and not self.replay:
            raise ValueError("--source replay needs --replay FILE")
        if self.source != "replay" and self.replay:
            raise ValueError("--replay FILE is only for --source replay")
        if self.teacher is not None and self.source != "scripted":
            raise ValueError("a teacher model is only for --source scripted")
        if self.fused and self.join:
            raise ValueError("--fused runs a cell of its own: not with --join")
        if self.fused and self.mode != "lockstep":
            raise ValueError("--fused runs in lockstep (a keyboard needs --time-mode realtime "
                             "over processes)")
        out = Path(self.out)
        if not out.parent.is_dir():
            raise ValueError(f"cannot write {out}: no directory {out.parent}")


#: The demonstration's set-up: the master stiff at its wrist and not moving by itself (the
#: leader moves its target), the slave stiff at its tooltip.
DEMONSTRATION = Configuration("demo", "master stiff at the wrist following the leader, slave "
                              "stiff", ArmSetup("wrist"), ArmSetup("tooltip"))


def demo_params() -> dict[str, dict]:
    """Each arm's impedance parameters during a demonstration (:data:`DEMONSTRATION`)."""
    return {arm: arm_params(DEMONSTRATION, arm) for arm in ARMS}


@contextmanager
def _cell(cfg: DemoConfig):
    """(supervisor, client): a cell of the demo's own, or the one joined (no supervisor: a
    stand-in that never reports a death)."""
    if cfg.fused:
        fused = FusedCell(cell_id=f"demo{os.getpid()}", controller="impedance",
                          options={"master": {"status_every": 1}})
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
        {"seed": cfg.seed, "model": cfg.teacher} if cfg.source == "scripted" else {})
    source = make_source(cfg.source, **options)
    if cfg.source == "keyboard":
        source.attach()
    params = demo_params()
    interrupted = threading.Event()
    # Ctrl-C ends the recording cleanly; only a main thread can take signals (a Dask worker
    # runs this in a thread of its own, and its nanny stops it)
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set()) if main else None
    try:
        with _cell(cfg) as (sup, client):
            cell_id, transport = client.node.cell_id, client.node.transport
            meta = {"source": cfg.source, "seed": cfg.seed, "angle_deg": cfg.angle_deg,
                    "standoff_m": cfg.standoff_m, "replay": cfg.replay, "arm": "master",
                    "coc": "wrist", "params": params, "tooltip_offsets": TOOLTIP_OFFSETS,
                    "teacher": (asdict(source.m) if isinstance(source, ScriptedTeacher)
                                else None),
                    "control_rate_hz": 1000.0, "time_mode": cfg.mode, "cell_id": cell_id,
                    "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
            leader = LeaderService(Node(transport, cell_id, "leader"), source,
                                   lockstep=cfg.mode == "lockstep")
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
                ended = (leader.why if leader.done.is_set() else "interrupted (Ctrl-C)"
                         if interrupted.is_set() else
                         f"{sup.dead[0]} died:\n{sup.tail(sup.dead[0])}" if sup.died.is_set()
                         else f"timed out after {cfg.timeout_s:g} s")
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
    return {"file": cfg.out, "rows": writer.rows, "ended": ended, "episode": episode,
            "interrupted": interrupted.is_set(),
            "gaps": recorder.gaps, "leader_steps": leader.steps,
            "leader_late": recorder.leader_late, "leader_off_schedule": leader.off_schedule,
            "duration_s": writer.rows / 1000.0,
            "outcome": (finished.get("outcome") or {}).get("outcome"),
            "rejections": finished.get("rejections")}


def print_summary(summary: dict) -> None:
    print(f"[demo] {summary['rows']} samples ({summary['duration_s']:.1f} s) in "
          f"{summary['file']}: {summary['ended']}")
    print(f"[demo] sim's view of the episode: {summary['outcome'] or 'undecided'}; "
          f"gaps {summary['gaps']}, leader steps {summary['leader_steps']} "
          f"({summary['leader_late']} late, {summary['leader_off_schedule']} off schedule)")
