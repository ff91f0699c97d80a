"""A keyboard demonstration as a person gives it: ``cell demo --source keyboard`` on a
pseudo-terminal, keys typed into it, its status lines read back from it.

The person pushes in along tool z only (``w`` four times: 8 mm/s), watches the status line
until the arm has moved 52 mm (the 20 mm standoff and 32 mm into the hole), stops (space),
waits a second and ends (``q``). No key turns or shifts the tool: the hand the keyboard
leader models (on by default) gives way to the contact, and the learner finds the paper's
result in the recording at 4, 6 and 8 deg. The three demonstrations run at once, each a
real-time cell in its own process (fused: no leader step can be late)."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import re
import signal
import struct
import subprocess
import termios
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant_cell.learner.demo_file import read_demo

from procs import CELL
from test_demo import _angle, _meets_the_paper

pytestmark = pytest.mark.integration

#: The push-in: presses of ``w`` (2 mm/s each), the displacement along tool z at which the
#: person stops (m), and how long (s, simulated) they wait at rest before ending.
PRESSES, STOP_AT, REST_S = 4, 0.052, 1.0
#: A person gives up on a demonstration after this long (s, wall clock); on a jammed one
#: after this long (s, simulated).
PATIENCE_S = 300.0
JAM_S = 25.0

_SNAPSHOT = re.compile(r"\r\x1b\[J")
_TIME = re.compile(r" t\s+([\d.]+) s ")
_MOVED = re.compile(r"moved x\s*([+-][\d.]+) y\s*([+-][\d.]+) z\s*([+-][\d.]+) mm")
_CONTACT = re.compile(r"contact\s+([\d.]+) N:")


@dataclass
class Snapshot:
    """One redraw of the status lines."""

    t: float
    moved: np.ndarray | None  # m, starting tool frame
    contact: float  # N
    blocked: bool

    @classmethod
    def parse(cls, text: str) -> Snapshot | None:
        t, c = _TIME.search(text), _CONTACT.search(text)
        if t is None or c is None:
            return None
        m = _MOVED.search(text)
        return cls(float(t.group(1)),
                   None if m is None else np.array([float(v) for v in m.groups()]) / 1000,
                   float(c.group(1)), "BLOCKED" in text)


@dataclass
class Terminal:
    """``cell demo ARGS`` with a pseudo-terminal for its stdin, stdout and stderr (200
    columns), and what it wrote, read on a thread."""

    args: list[str]
    output: str = ""
    proc: subprocess.Popen | None = None
    _fd: int = -1
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def start(self) -> None:
        fd, tty = pty.openpty()
        fcntl.ioctl(tty, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 200, 0, 0))
        self.proc = subprocess.Popen(CELL + ["demo", *self.args], stdin=tty, stdout=tty,
                                     stderr=tty, start_new_session=True)
        os.close(tty)
        self._fd = fd
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self._fd, 65536)
            except OSError:  # the child closed the terminal (EIO)
                return
            if not chunk:
                return
            with self._lock:
                self.output += chunk.decode(errors="replace")

    def type(self, keys: str) -> None:
        os.write(self._fd, keys.encode())

    def snapshots(self) -> list[Snapshot]:
        with self._lock:
            chunks = _SNAPSHOT.split(self.output)
        return [s for s in map(Snapshot.parse, chunks[1:]) if s is not None]

    def last(self) -> Snapshot | None:
        shots = self.snapshots()
        return shots[-1] if shots else None

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(30)
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _push_in(term: Terminal, deadline: float, jams: bool = False) -> None:
    """The person: waits for the key help, pushes in, watches the line until the arm has
    moved ``STOP_AT`` along z (``jams``: until the line says BLOCKED for a second, or
    ``JAM_S`` have passed), stops, waits ``REST_S``, ends."""

    def wait(until) -> Snapshot | None:
        while time.monotonic() < deadline and term.proc.poll() is None:
            shot = term.last()
            if until(shot):
                return shot
            time.sleep(0.05)
        raise AssertionError(f"the demonstration never got there:\n{term.output[-3000:]}")

    wait(lambda _: "keys:" in term.output and "recording episode" in term.output)
    term.type("w" * PRESSES)
    if jams:
        def held_a_second(shot: Snapshot | None) -> bool:
            shots = term.snapshots()
            since = next((x.t for x in reversed(shots) if not x.blocked), 0.0)
            return shot is not None and (shot.t >= JAM_S or shot.blocked and shot.t - since > 1)

        wait(held_a_second)
    else:
        wait(lambda s: s is not None and s.moved is not None and s.moved[2] >= STOP_AT)
    term.type(" ")
    stopped = term.last().t
    wait(lambda s: s.t >= stopped + REST_S)
    term.type("q")


#: The run with keys only (``--no-hand``) at 8 deg, which jams.
STIFF = "stiff"


@pytest.fixture(scope="module")
def pushed_in(tmp_path_factory):
    """A plain push-in at 4, 6 and 8 deg (seed 5) and one with keys only (:data:`STIFF`),
    the four at once: per run, its terminal, its person's error (``None``), its file and how
    long it took (s)."""
    base = tmp_path_factory.mktemp("keyboard")
    runs = {a: Terminal(["--source", "keyboard", "--angle", str(a), "--seed", "5",
                         "--out", str(base / f"kb{a}.arrows"), "--json"]) for a in (4, 6, 8)}
    runs[STIFF] = Terminal(["--source", "keyboard", "--no-hand", "--angle", "8", "--seed", "5",
                            "--out", str(base / f"kb{STIFF}.arrows"), "--json"])
    t0 = time.monotonic()
    deadline = t0 + PATIENCE_S
    errors: dict[int | str, BaseException] = {}
    took: dict[int | str, float] = {}

    def person(angle: int | str, term: Terminal) -> None:
        try:
            _push_in(term, deadline, jams=angle == STIFF)
            term.proc.wait(max(1.0, deadline - time.monotonic()))
        except BaseException as err:  # the test of this angle reports it
            errors[angle] = err
        took[angle] = time.monotonic() - t0

    try:
        for term in runs.values():
            term.start()
        people = [threading.Thread(target=person, args=item, daemon=True)
                  for item in runs.items()]
        for p in people:
            p.start()
        for p in people:
            p.join(PATIENCE_S + 60)
    finally:
        for term in runs.values():
            term.stop()
    return {a: (term, errors.get(a), base / f"kb{a}.arrows", took.get(a))
            for a, term in runs.items()}


def _run(pushed_in, angle: int | str) -> tuple[Terminal, dict, object, float]:
    term, error, path, took = pushed_in[angle]
    if error is not None:
        raise error
    assert term.proc.returncode == 0, term.output[-3000:]
    summary = json.loads(next(line for line in reversed(term.output.splitlines())
                              if line.startswith("{")))
    return term, summary, path, took


@pytest.mark.parametrize("angle", [4, 6, 8])
def test_a_plain_push_in_at_the_keyboard_teaches_the_papers_result(pushed_in, angle):
    term, summary, path, took = _run(pushed_in, angle)
    assert summary["ended"] == "ended at the keyboard" and summary["cell"] == "fused"
    assert summary["time_mode"] == "realtime" and summary["leader_late"] == 0
    assert summary["gaps"] == 0
    out = subprocess.run(CELL + ["learn", str(path), "--json"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    print(f"{angle} deg: demonstration {took:.0f} s, {summary['duration_s']:.1f} s simulated; "
          f"v_d {_angle(r['direction'], 2):.2f} deg from z, translation "
          f"{[round(_angle(a, 0), 1) for a in r['compliant_translation']]} deg from x, rotation "
          f"{[round(_angle(a, 1), 1) for a in r['compliant_rotation']]} deg from y, desired "
          f"rotation {r['rotation_direction']}")
    assert _meets_the_paper(r), r


@pytest.mark.parametrize("angle", [4, 6, 8])
def test_the_status_line_shows_the_recorded_displacement_and_blocked_only_in_contact(
        pushed_in, angle):
    term, summary, path, _ = _run(pushed_in, angle)
    shots = term.snapshots()
    assert len(shots) > 10
    for shot in shots:
        assert not shot.blocked or shot.contact >= 0.5, shot
    demo = read_demo(path)
    pos, quat = demo.columns["pos"], demo.columns["quat"]
    start = Rotation.from_quat(quat[0], scalar_first=True)
    recorded = start.inv().apply(pos[-1] - pos[0])
    shown = shots[-1].moved
    print(f"{angle} deg: status line {np.round(shown * 1000, 1)} mm, recorded "
          f"{np.round(recorded * 1000, 2)} mm")
    assert np.linalg.norm(shown - recorded) < 0.001
    assert recorded[2] > STOP_AT - 0.001


def test_keys_alone_jam_and_the_line_says_blocked_only_while_contact_holds_the_arm(pushed_in):
    """Without the hand the 8 deg push-in jams: the line says BLOCKED, each time with the
    contact pushing back at the lead cap's bound (80 % of 15 N), and never before the touch."""
    term, summary, path, _ = _run(pushed_in, STIFF)
    assert summary["leader_late"] == 0
    shots = term.snapshots()
    blocked = [s for s in shots if s.blocked]
    assert blocked, "the jammed push never showed BLOCKED"
    assert all(s.contact >= 0.8 * 15.0 for s in blocked), blocked
    touch = next(s.t for s in shots if s.contact >= 0.5)
    assert min(s.t for s in blocked) > touch
