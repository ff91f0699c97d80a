"""``cell up``: start every service of the cell as its own process and supervise them.

It reports each service's liveliness as it appears and vanishes, optionally runs one episode,
and stops all processes cleanly on Ctrl-C, at the end of the episode, or as soon as one of them
dies (exit code 1 then).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import IO

from ..protocol import (
    BusConfig,
    Node,
    Unreachable,
    endpoint_in_use,
    free_loopback_endpoint,
    open_node,
    serve_until_signal,
)
from ..protocol.acl import ensure_keys
from ..protocol.errors import UserError
from ..sim_cell.client import LOST_GRACE_S, CellClient, CellLost, CellTimeout
from ..sim_cell.summary import EpisodeSummary
from .lifeline import die_with_parent
from .placement import lockstep_placement

__all__ = ["ServiceSpec", "SERVICES", "CORE", "service", "Supervisor", "UpConfig", "up_main",
           "print_summary", "cell_processes", "joined_cell"]


@dataclass(frozen=True)
class ServiceSpec:
    """One process of the cell: its service name and its ``cell`` sub-command.

    This table is the one source of the cell's services: ``cell up`` starts them from it and
    ``cell compose`` writes ``docker-compose.yml`` from it (a test checks the committed file
    is what it writes)."""

    name: str
    args: tuple[str, ...]
    role: str
    #: ``cell up`` starts it: ``always``, ``record`` (with ``--record``), or ``never`` (a
    #: deployment's part that ``cell up`` does otherwise: the sim is its router, and it runs
    #: the episodes a teleoperation service would).
    up: str = "always"
    #: In ``cell up``, the process that listens on the cell's endpoint and routes (one hop
    #: less than a router of its own: 694 against 590 lockstep ticks/s, bench/lockstep.py).
    listens: bool = False
    #: Further arguments when the whole cell is deployed (``cell up``, compose), not when
    #: ``cell run`` or ``cell demo`` start only what they need.
    deployed_args: tuple[str, ...] = ()
    #: Compose: start once these are healthy.
    after: tuple[str, ...] = ()
    #: Compose: it runs to completion instead of serving.
    one_shot: bool = False

    def __post_init__(self) -> None:
        if self.up not in ("always", "record", "never"):
            raise ValueError(f"{self.name}: up must be always, record or never, not {self.up}")


#: The cell's services, in start order. File arguments are relative to the working directory
#: (compose: the ``/data`` volume).
SERVICES: tuple[ServiceSpec, ...] = (
    ServiceSpec("router", ("router",), "the Zenoh router every service connects to", up="never"),
    ServiceSpec("sim", ("sim",), "MuJoCo physics of both arms, peg and hole; the episode clock",
                listens=True, after=("router",)),
    ServiceSpec("master", ("controller", "--arm", "master"),
                "Cartesian impedance controller of the master arm",
                deployed_args=("--status-every", "1"), after=("sim",)),
    ServiceSpec("slave", ("controller", "--arm", "slave"),
                "Cartesian impedance controller of the slave arm", after=("sim",)),
    ServiceSpec("learner", ("learner",),
                "learns from each recorded demonstration, pushes the parameters to both arms",
                after=("master", "slave")),
    ServiceSpec("dashboard", ("dashboard", "--save", "cell.rrd"),
                "records everything to a Rerun file", up="record", after=("router",)),
    ServiceSpec("teleop", ("demo", "--join", "--out", "demo.arrows"),
                "the scripted teacher's demonstration of the master, recorded", up="never",
                after=("learner",), one_shot=True),
)
#: What a cell needs to run an episode (``cell run``, ``cell demo``).
CORE = ("sim", "master", "slave")


def service(name: str) -> ServiceSpec:
    for spec in SERVICES:
        if spec.name == name:
            return spec
    raise UserError(f"no service {name!r}: one of {', '.join(s.name for s in SERVICES)}")


@dataclass(frozen=True)
class UpConfig:
    bus: BusConfig
    ticks: int | None = None
    angle_deg: float = 0.0
    mode: str = "lockstep"
    start_timeout_s: float = 60.0
    #: Further arguments per service name (e.g. the sim's scene options).
    extra_args: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: Print what the supervisor does (``cell up``); quiet for ``cell run``.
    verbose: bool = True
    #: Also start the dashboard, recording to this ``.rrd``.
    record: str | None = None
    #: Only these services (``cell run``, ``cell demo``: :data:`CORE`), without the
    #: deployment's further arguments; ``None``: what ``cell up`` starts.
    only: tuple[str, ...] | None = None
    #: Services left for the user to start (their place stays free: ``cell up --without``).
    without: tuple[str, ...] = ()
    #: Pin the sim and the controllers to CPUs of their own (:mod:`.placement`).
    pin: bool = False

    def __post_init__(self) -> None:
        for name in (*(self.only or ()), *self.without):
            service(name)
        if "sim" in self.without:
            raise UserError("the sim cannot be left out: it is the router of a cell up")

    def services(self) -> tuple[ServiceSpec, ...]:
        if self.only is not None:
            chosen = [s for s in SERVICES if s.name in self.only]
        else:
            chosen = [s for s in SERVICES
                      if s.up == "always" or (s.up == "record" and self.record is not None)]
        return tuple(s for s in chosen if s.name not in self.without)


def _command(spec: ServiceSpec, cfg: UpConfig) -> list[str]:
    endpoint = ",".join(cfg.bus.connect)
    args = spec.args
    if spec.name == "dashboard" and cfg.record is not None:
        args = ("dashboard", "--save", cfg.record)
    if cfg.only is None:
        args = (*args, *spec.deployed_args)
    cpus = lockstep_placement().get(spec.name) if cfg.pin else None
    argv = [sys.executable, "-m", "compliant_cell.cli", *(("--cpus", cpus) if cpus else ()),
            *args, "--cell-id", cfg.bus.cell_id,
            "--keys", cfg.bus.keys or "off", *cfg.extra_args.get(spec.name, ())]
    if spec.listens:
        argv += ["--listen", endpoint, "--connect", "", "--mode", "router",
                 "--time-mode", cfg.mode]
    else:
        argv += ["--connect", endpoint, "--listen", "", "--mode", "client"]
    return argv


#: One writer at a time on the launcher's streams: its own lines (from its main thread and its
#: session's callback threads) and its children's, which it forwards (:func:`_forward`).
_WRITING = threading.Lock()


def _say(text: str, stream: str = "stdout") -> None:
    """Write ``text`` to ``sys.<stream>`` as whole lines (a newline added if it has none), in one
    write under :data:`_WRITING`. ``print`` writes a line and its newline in two, and with
    Python unbuffered (``PYTHONUNBUFFERED``, as containers run it) another thread's or
    process's line lands between them: ``... master[up] master: alive``."""
    with _WRITING:
        out = getattr(sys, stream)
        out.write(text if text.endswith("\n") else text + "\n")
        out.flush()


def _forward(pipe: IO[bytes], stream: str) -> None:
    """Copy a child's output to the launcher's ``stream`` line by line (:func:`_say`) until the
    child closes it; a last line without its newline gets one."""
    with pipe:
        for line in pipe:
            try:
                _say(line.decode(errors="replace"), stream)
            except (OSError, ValueError):  # the launcher's stream is closed: read on, so the
                pass  # child never blocks on a full pipe


class Supervisor:
    """Starts :data:`SERVICES` as child processes and notices when one dies."""

    def __init__(self, cfg: UpConfig):
        self.cfg = cfg
        self.procs: dict[str, subprocess.Popen] = {}
        self.died = threading.Event()
        self.dead: tuple[str, int] | None = None
        #: Quiet children write to these (deleted at exit), so a death can be explained.
        self.logs: dict[str, IO[str]] = {}
        #: A verbose launcher's threads forwarding its children's output (:func:`_forward`).
        self._forwarders: list[threading.Thread] = []

    def tail(self, name: str, lines: int = 15) -> str:
        """The last output lines of a quiet child (``""`` for a verbose launcher's: its
        output went out as it came)."""
        log_file = self.logs.get(name)
        if log_file is None:
            return ""
        log_file.flush()
        log_file.seek(0)
        return "".join(log_file.readlines()[-lines:])

    def start(self) -> None:
        """Start the services. A verbose launcher's children write to pipes it forwards to its
        own stdout and stderr a whole line at a time (their lines and its own share those
        streams), unbuffered so that each line comes as it is written."""
        for spec in self.cfg.services():
            if self.cfg.verbose:
                out, env = subprocess.PIPE, {**os.environ, "PYTHONUNBUFFERED": "1"}
            else:
                out, env = tempfile.TemporaryFile("w+"), None
                self.logs[spec.name] = out
            p = self.procs[spec.name] = subprocess.Popen(
                _command(spec, self.cfg), start_new_session=True, stdout=out, stderr=out,
                env=env, preexec_fn=die_with_parent())
            if self.cfg.verbose:
                for pipe, stream in ((p.stdout, "stdout"), (p.stderr, "stderr")):
                    forwarder = threading.Thread(target=_forward, args=(pipe, stream),
                                                 name=f"{spec.name}-{stream}", daemon=True)
                    forwarder.start()
                    self._forwarders.append(forwarder)
                _say(f"[up] started {spec.name} (pid {p.pid})")
        threading.Thread(target=self._watch, daemon=True).start()

    def _watch(self) -> None:
        while not self.died.is_set():
            for name, p in self.procs.items():
                if p.poll() is not None:
                    self.dead = (name, p.returncode)
                    self.died.set()
                    return
            time.sleep(0.1)

    def wait_up(self, client: CellClient, timeout: float,
                names: tuple[str, ...] | None = None) -> bool:
        """Wait until every service's (or ``names``') liveliness token is seen; ``False`` if one
        of the processes died first. Raises :class:`CellTimeout` after ``timeout`` seconds."""
        names = names if names is not None else [s.name for s in self.cfg.services()]
        deadline = time.monotonic() + timeout
        while not self.died.is_set():
            try:
                client.wait_services(names, timeout=0.5)
                return True
            except CellTimeout:
                if time.monotonic() > deadline:
                    raise CellTimeout(f"not every service came up in {timeout:.0f} s "
                                      f"(alive: {sorted(client.alive)})") from None
        return False

    def stop(self, timeout: float = 10.0) -> None:
        self.died.set()
        for p in self.procs.values():
            if p.poll() is None:  # SIGTERM: a child still importing ends quietly on it, one
                p.send_signal(signal.SIGTERM)  # running stops cleanly (every service's handler)
        deadline = time.monotonic() + timeout
        for name, p in self.procs.items():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _say(f"[up] {name} did not stop in {timeout:.0f} s: killed")
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for forwarder in self._forwarders:  # the children's last lines (the sim's exit line)
            forwarder.join(max(0.1, deadline - time.monotonic()))


@contextmanager
def cell_processes(bus: BusConfig | None, prefix: str, **up_fields
                   ) -> Iterator[tuple[Supervisor, CellClient]]:
    """Start the cell's services as quiet child processes on a free loopback port, in the cell
    ``bus.cell_id`` (or ``<prefix><pid>``); yield the supervisor and a client (service
    ``prefix``) once every service is up; stop them all afterwards. ``up_fields``: further
    :class:`UpConfig` fields. Further nodes can share the client's session
    (``Node(client.node.transport, ...)``)."""
    cell_id = bus.cell_id if bus and bus.cell_id != "default" else f"{prefix}{os.getpid()}"
    up_fields.setdefault("only", CORE + (("dashboard",) if up_fields.get("record") else ()))
    # A cell of its own on a port nobody else knows: credentials of its own too, deleted after.
    keys_tmp = None if bus is not None and bus.keys is None else tempfile.TemporaryDirectory(
        prefix="cell-keys-")
    keys = None if keys_tmp is None else ensure_keys(keys_tmp.name).as_posix()
    up = UpConfig(bus=BusConfig(cell_id=cell_id, connect=(free_loopback_endpoint(),), keys=keys),
                  verbose=False, **up_fields)
    sup = Supervisor(up)
    sup.start()
    node: Node | None = None
    try:
        try:  # a service that dies at start-up ends the wait (its sim's router never comes)
            node = open_node(replace(up.bus, mode="client"), prefix, abandon=sup.died.is_set)
        except Unreachable:
            node = None
        client = CellClient(node) if node is not None else None
        if client is None or not sup.wait_up(client, timeout=120):
            raise CellLost(f"{sup.dead[0]} exited with code {sup.dead[1]} at start-up:\n"
                           f"{sup.tail(sup.dead[0])}")
        client.needs = {s.name for s in up.services()}
        try:
            yield sup, client
        except CellLost:
            if sup.dead:  # say why
                _say(f"{sup.dead[0]} exited with code {sup.dead[1]}:\n{sup.tail(sup.dead[0])}",
                     "stderr")
            raise
    finally:
        if node is not None:
            node.close()
        sup.stop()
        if keys_tmp is not None:
            keys_tmp.cleanup()


#: How long a client joining a cell (``--join``) waits for it (s): for its endpoints to answer
#: and for the services it needs to be alive, together.
JOIN_TIMEOUT_S = 30.0


@contextmanager
def joined_cell(bus: BusConfig, service: str, needs: tuple[str, ...] = CORE
                ) -> Iterator[CellClient]:
    """A client (service ``service``) of a cell that is already up at ``bus`` (``--join``):
    started by ``cell up``, compose, or by hand; waits until ``needs`` are alive. Gives up
    :data:`JOIN_TIMEOUT_S` after it started (:class:`~..protocol.Unreachable` if nothing
    answers, :class:`CellTimeout` naming the services missing if something does)."""
    timeout = JOIN_TIMEOUT_S
    deadline = time.monotonic() + timeout
    node = open_node(bus, service, timeout=timeout)
    try:
        client = CellClient(node)
        try:  # at least a moment: the tokens already there arrive just after the session opens
            client.wait_services(needs, timeout=max(deadline - time.monotonic(), 1.0))
        except CellTimeout:
            missing = sorted(set(needs) - client.alive)
            raise CellTimeout(
                f"the cell at {','.join(bus.connect)} answers, but {', '.join(missing)} "
                f"{'is' if len(missing) == 1 else 'are'} not alive within {timeout:g} s (alive: "
                f"{', '.join(sorted(client.alive)) or 'none'}): is the cell up there, with cell "
                f"id {bus.cell_id!r}?") from None
        client.needs = set(needs)
        yield client
    finally:
        node.close()


def print_summary(summary: EpisodeSummary) -> None:
    _say(f"[up] episode: {summary.ticks} ticks in {summary.wall_s} s "
         f"({summary.ticks_per_s} ticks/s)")
    for arm, s in summary.arms.items():
        late = (f" (late {s.late}, oldest applied {s.max_age_ticks} ticks)"
                if s.late is not None else "")
        _say(f"[up]   {arm:6s} commands applied {s.applied:6d}, held {s.held:6d}, "
             f"deadline misses {s.deadline_misses}{late}, evicted: {s.evicted or 'no'}")
    outcome = summary.outcome
    _say(f"[up]   outcome: {outcome.outcome} ({outcome.reason})" if outcome else
         f"[up]   outcome: undecided after {summary.ticks} ticks (depth "
         f"{summary.metrics.max_depth_mm:.1f} mm at most)")
    if summary.fault:
        f = summary.fault
        _say(f"[up]   FAULT of the {f.arm} arm: {f.reason} (both arms held from tick "
             f"{f.held_tick})")
    _say(f"[up]   rejected samples: {summary.rejections or 'none'}; commands of an episode "
         f"that had ended (superseded, not faults): {summary.superseded or 'none'}; "
         f"MuJoCo warnings: {summary.warnings or 'none'}")


def _ended_at_start(sup: Supervisor, interrupted: threading.Event) -> int:
    """The cell ended before the launcher reached it: a signal, or a service that died (the
    sim, say, refusing an endpoint in use); stop the rest and say which."""
    if interrupted.is_set():
        _say("[up] interrupted: stopping the cell")
    elif sup.dead:
        name, rc = sup.dead
        _say(f"[up] {name} exited with code {rc} at start-up: stopping the cell\n"
             f"{sup.tail(name)}")
    sup.stop()
    _say("[up] all services stopped")
    return 130 if interrupted.is_set() else 1


def up_main(cfg: UpConfig) -> int:
    taken = endpoint_in_use(cfg.bus.connect)
    if taken:
        _say(f"[up] {taken} is in use (another cell, or another program, listens there): "
             f"nothing started. Give this cell an endpoint of its own, e.g. --connect "
             f"{free_loopback_endpoint()}")
        return 1
    if cfg.bus.keys is not None:
        _say(f"[up] credentials in {ensure_keys(cfg.bus.keys)}/ (a process of your own: "
             f"--keys {cfg.bus.keys} --user ROLE)")
    sup = Supervisor(cfg)  # a signal stops the cell as a service's death does
    return serve_until_signal(lambda interrupted: _up(cfg, sup, interrupted),
                              on_signal=sup.died.set)


def _up(cfg: UpConfig, sup: Supervisor, interrupted: threading.Event) -> int:
    """Start the cell and run what ``cfg`` asks of it until it is done, a service dies or
    ``interrupted``; stop every service."""
    sup.start()  # first: the launcher's own session connects to the sim's router
    try:  # a client that listens nowhere (--listen is the sim's), given up if a service dies
        node = open_node(replace(cfg.bus, mode="client", listen=()), "launcher",
                         abandon=sup.died.is_set)
    except Unreachable:
        return _ended_at_start(sup, interrupted)
    client = CellClient(node)
    node.watch_services(lambda s, alive: _say(f"[up] {s}: {'alive' if alive else 'gone'}"))
    code = 0
    finished = False  # the requested episode ran: the sim's exit after it is expected
    try:
        names = [s.name for s in cfg.services()]
        try:
            up = sup.wait_up(client, cfg.start_timeout_s)
        except CellTimeout as err:
            _say(f"[up] {err}")
            return 1
        if up and cfg.without:
            _say(f"[up] waiting for {', '.join(cfg.without)}, left free for you: connect to "
                 f"{','.join(cfg.bus.connect)} with cell id {cfg.bus.cell_id!r} (see "
                 f"examples/minimal_controller.py)")
            up = sup.wait_up(client, float("inf"), cfg.without)  # until they come, or Ctrl-C
        if up:
            _say(f"[up] cell {cfg.bus.cell_id!r} is up: {', '.join((*names, *cfg.without))}")
            if cfg.ticks is None:
                client.control("reset", angle_deg=cfg.angle_deg)
                client.control("start")
                _say("[up] stepping until Ctrl-C")
                sup.died.wait()
            else:
                result: dict[str, EpisodeSummary] = {}

                def episode() -> None:
                    try:
                        result["summary"] = client.run_episode(cfg.ticks, cfg.angle_deg)
                    except (CellLost, CellTimeout) as err:
                        _say(f"[up] {err}")

                worker = threading.Thread(target=episode, daemon=True)
                worker.start()
                while worker.is_alive() and not sup.died.is_set():
                    worker.join(0.1)
                if not interrupted.is_set():  # a service died: the sim's answer (a fault)
                    worker.join(LOST_GRACE_S + 1.0)
                if result:
                    finished = True
                    print_summary(result["summary"])
                    if result["summary"].outcome and result["summary"].outcome.outcome == "fault":
                        code = 1
                    if sup.procs["sim"].poll() is None:
                        client.control("shutdown")
                        sup.procs["sim"].wait(10)
        if interrupted.is_set():
            _say("[up] interrupted: stopping the cell")
            if cfg.ticks is not None and not finished:  # the episode asked for did not end
                code = 130
        elif sup.dead and not finished:
            name, rc = sup.dead
            _say(f"[up] {name} exited with code {rc}: stopping the cell")
            code = 1
    finally:
        sup.stop()
        node.close()
        _say("[up] all services stopped")
    return code
