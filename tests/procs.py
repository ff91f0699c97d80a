"""Start real service processes for integration tests, and always stop them."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

from compliant_cell.protocol import BusConfig, free_loopback_endpoint, open_node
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
            raise AssertionError(f"{self.name} did not stop on SIGINT in {timeout} s") from None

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
