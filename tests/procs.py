"""Start real service processes for integration tests, and always stop them."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

from compliant_cell.protocol import BusConfig, free_loopback_endpoint, open_node
from compliant_cell.services.launcher import CORE, service
from compliant_cell.services.placement import lockstep_placement
from compliant_cell.sim_cell.client import CellClient

CELL = [sys.executable, "-m", "compliant_cell.cli"]


def free_port() -> int:
    return int(free_loopback_endpoint().rsplit(":", 1)[1])


class Proc:
    """A child process whose output lines are collected on a thread."""

    def __init__(self, argv: list[str], name: str, env: dict[str, str] | None = None,
                 cwd: str | None = None):
        self.name = name
        env = {**os.environ, **(env or {}), "PYTHONUNBUFFERED": "1"}
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, env=env, start_new_session=True, cwd=cwd)
        self.lines: queue.Queue[str] = queue.Queue()
        self.output: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.output.append(line)
            self.lines.put(line)

    def expect(self, text: str, timeout: float = 60.0) -> str:
        """Wait for an output line containing ``text``."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"{self.name}: no line with {text!r} in {timeout} s:\n"
                                   + "".join(self.output[-30:]))
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            if text in line:
                return line

    def stop(self, timeout: float = 15.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
        try:
            return self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.p.pid, signal.SIGKILL)
            self.p.wait()
            raise AssertionError(f"{self.name} did not stop on SIGINT in {timeout} s; its "
                                 f"output:\n{self.text()}") from None

    def text(self) -> str:
        return "".join(self.output)


@contextmanager
def processes(*specs: tuple[str, list[str]]):
    """Start ``(name, argv)`` processes; stop them all (reverse order) on exit."""
    procs: dict[str, Proc] = {}
    try:
        for name, argv in specs:
            procs[name] = Proc(argv, name)
        yield procs
    finally:
        for proc in reversed(list(procs.values())):
            try:
                proc.stop()
            except AssertionError:
                pass


@contextmanager
def client(endpoint: str, cell_id: str, name: str = "tester", user: str | None = None):
    """A client session (authenticated as ``user``; default: the operator) and its node."""
    node = open_node(BusConfig(cell_id=cell_id, mode="client", connect=(endpoint,), user=user),
                     name)
    try:
        yield CellClient(node), node
    finally:
        node.close()


def joins(endpoint: str, cell_id: str) -> list[str]:
    """The bus flags of a process that joins the cell ``cell_id`` at ``endpoint`` (a client)."""
    return ["--cell-id", cell_id, "--connect", endpoint, "--listen", "", "--mode", "client"]


@dataclass(frozen=True)
class ProcessCell:
    """A cell of service processes (:func:`process_cell`): where it is, and its processes by
    name (stopped at the end with the cell, those added here too)."""

    endpoint: str
    cell_id: str
    procs: dict[str, Proc]

    @property
    def joins(self) -> list[str]:
        """The bus flags of a further process of this cell."""
        return joins(self.endpoint, self.cell_id)

    def client(self, name: str = "tester", user: str | None = None):
        """:func:`client` of this cell."""
        return client(self.endpoint, self.cell_id, name, user)


@contextmanager
def process_cell(cell_id: str, *, kind: str | None = None, sim: Sequence[str] = (),
                 arms: Mapping[str, Sequence[str]] | None = None, pin: bool = False,
                 **more: Sequence[str]) -> Iterator[ProcessCell]:
    """The sim and both arms' controllers (the launcher's ``CORE``) as processes of the cell
    ``cell_id`` on a free loopback port: the sim listens there (the cell's router), the rest
    join it as clients; each from its line of the launcher's service table, authenticated with
    the test run's credentials (``CELL_KEYS``). Stops them all on exit (:func:`processes`).

    ``kind``: the controllers' ``--kind``; ``sim``: further sim flags; ``arms``: further flags
    per arm; ``pin``: each on its CPUs of ``cell up --pin`` (``--cpus``); ``more``: further
    services of the table by name with their flags (``learner=["--data-dir", d]``), started
    after the controllers. Nothing is waited for: a client's ``wait_services`` does that."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cpus = lockstep_placement() if pin else {}
    specs = []
    for name in (*CORE, *more):
        argv = [*CELL, *(("--cpus", cpus[name]) if name in cpus else ()), *service(name).args]
        if name == "sim":
            argv += ["--cell-id", cell_id, "--listen", endpoint, "--connect", "",
                     "--mode", "router", *sim]
        elif name in CORE:
            argv += [*(("--kind", kind) if kind else ()), *joins(endpoint, cell_id),
                     *(arms or {}).get(name, ())]
        else:
            argv += [*joins(endpoint, cell_id), *more[name]]
        specs.append((name, argv))
    with processes(*specs) as procs:
        yield ProcessCell(endpoint, cell_id, procs)
