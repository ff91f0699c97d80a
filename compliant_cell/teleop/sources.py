"""Where a leader's motions come from: a scripted person, a recorded trajectory, a keyboard.

Every source is a :class:`LeaderSource`: the leader service calls :meth:`~LeaderSource.step`
every leader period with the follower's latest status (its commanded wrench and pose error)
and F/T reading (what a force-feedback device renders to the person), and publishes the
relative motion it returns (tool frame of the target; m, rad). The registry :data:`SOURCES`
names them.
"""

from __future__ import annotations

import os
import sys
import threading
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..protocol import ControllerStatus

#: Ticks from the status a leader step reacts to until the follower applies it (50 ms at 1 kHz:
#: a teleoperation link's delay, and slack for the processes on a loaded machine).
LATENCY = 10

__all__ = ["LeaderStep", "LeaderSource", "ScriptedTeacher", "TeacherModel", "TEACHER_RANGES",
           "ReplaySource",
           "KeyboardSource", "KEYMAP", "SOURCES", "make_source"]


@dataclass(frozen=True)
class LeaderStep:
    """One leader step: ``delta`` (6: m along, rad about the tool axes) and whether the
    demonstration is over (``done`` with ``why``)."""

    delta: np.ndarray
    done: bool = False
    why: str = ""


class LeaderSource(Protocol):
    """A source of leader motions.

    ``step`` is called once per leader period with the follower's status, its latest F/T
    reading ``ft`` (environment wrench on the tool, tool frame, N and N m) and the period (s),
    and returns the motion to apply; once it returns ``done``, it is not called again. It must
    return finite values; the follower refuses steps beyond its jump limit anyway."""

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float) -> LeaderStep: ...


def _follower_stiffness() -> tuple[float, float]:
    """The demonstration's follower gains (``control.gains.CELL_GAINS``, what
    ``teleop.demo.demo_params`` gives the master)."""
    from ..control.gains import CELL_GAINS

    return float(CELL_GAINS.stiff_k_f), float(CELL_GAINS.stiff_k_theta)


#: The ranges within which a careful person's hand varies (:class:`TeacherModel`'s fields):
#: deliberate hand speed in fine insertion, a few mm/s (m/s); physiological tremor, 8-12 Hz
#: and 0.05-0.2 mm at the hand (m). Typical figures, not measured ones; a robustness study
#: (``cell robustness``) draws its teachers from them.
TEACHER_RANGES: dict[str, tuple[float, float]] = {
    "speed": (0.005, 0.011),
    "tremor_m": (5e-5, 2e-4),
    "tremor_hz": (8.0, 12.0),
}


@dataclass(frozen=True)
class TeacherModel:
    """A person demonstrating the paper's insertion by teleoperation, as a hand model.

    The hand pushes the peg along the tool z axis at an uneven speed with pauses, never harder
    than ``push_limit``; it yields to the contact forces and torques the device renders from
    the follower's F/T sensor, like a relaxed grip (an admittance with time constant
    ``yield_tau_s`` against the follower's stiffness, no faster than ``max_yield_speed``),
    except about the peg's own axis, which a person does not twist; and it trembles. It does
    not feel less than ``feel`` (N, N m). Stuck (pushing near its limit without progress for
    ``stuck_s``), it backs off ``back_off`` and pushes again, as people do to free a wedged
    peg; after ``retries`` of those it gives up. The figures are typical of a careful person, not
    measured ones: physiological tremor is 8-12 Hz and about a tenth of a millimetre at the
    hand; deliberate hand speeds in fine insertion are a few mm/s.
    """

    speed: float = 0.008  # m/s, mean intended speed along z
    speed_variation: float = 0.3  # relative spread of the slowly varying speed
    pause_rate_hz: float = 0.12  # pauses per second
    pause_s: tuple[float, float] = (0.3, 1.0)
    push_limit: float = 10.0  # N: the hand stops advancing above this push
    yield_tau_s: float = 0.03  # s
    feel: tuple[float, float] = (0.3, 0.01)  # N, N m: smallest force, torque the hand yields to
    #: A hand gives way at most this fast (m/s, rad/s): its corrective motions are a few cm/s,
    #: however hard the contact kicks (at the wedge's release the F/T peaks at tens of N).
    max_yield_speed: tuple[float, float] = (0.03, np.deg2rad(20.0))
    #: The follower's stiffness (N/m, N m/rad): the controllers' own constants, read from
    #: where they are defined.
    stiffness: tuple[float, float] = field(default_factory=lambda: _follower_stiffness())
    tremor_hz: float = 8.7
    tremor_m: float = 1e-4
    tremor_rad: float = np.deg2rad(0.05)
    travel: float = 0.055  # m along z the person means to push (standoff + insertion)
    stuck_s: float = 2.0  # s
    back_off: float = 0.002  # m
    retries: int = 10
    max_s: float = 90.0


class ScriptedTeacher:
    """:class:`TeacherModel` driven by a seeded random generator (every draw is seeded)."""

    def __init__(self, seed: int = 0, model: TeacherModel | None = None):
        self.m = model or TeacherModel()
        self.rng = np.random.default_rng(seed)
        self.t = 0.0
        self.z = 0.0  # commanded travel along z
        self._slow = 0.0
        self._pause_until = -1.0
        self._phase = self.rng.uniform(0, 2 * np.pi, 6)
        self._blocked_since: float | None = None
        self._best = 0.0
        self._back_until = -1.0
        self.tries = 0

    def _tremor(self, dt: float) -> np.ndarray:
        w = 2 * np.pi * self.m.tremor_hz
        amp = np.array([self.m.tremor_m] * 3 + [self.m.tremor_rad] * 3)
        return amp * (np.sin(w * self.t + self._phase) - np.sin(w * (self.t - dt) + self._phase))

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float) -> LeaderStep:
        m = self.m
        self.t += dt
        wrench = np.asarray(status.wrench_cmd)
        # slowly varying intent (Ornstein-Uhlenbeck, 1 s correlation) and pauses
        self._slow += -self._slow * dt + np.sqrt(2 * dt) * self.rng.normal()
        if self.t >= self._pause_until and self.rng.random() < m.pause_rate_hz * dt:
            self._pause_until = self.t + self.rng.uniform(*m.pause_s)
        paused = self.t < self._pause_until
        speed = 0.0 if paused else m.speed * float(np.clip(1 + m.speed_variation * self._slow,
                                                           0.3, 1.7))
        if self.t < self._back_until:
            speed = -2 * m.speed
        push = wrench[2]
        k_f, k_t = m.stiffness
        delta = np.zeros(6)
        delta[2] = speed * dt - max(0.0, push - m.push_limit) / k_f * (dt / m.yield_tau_s)
        gain = dt / (m.yield_tau_s * np.array([k_f, k_f, k_t, k_t]))
        aside = np.asarray(ft)[[0, 1, 3, 4]]  # the environment's push on the tool
        felt = np.sign(aside) * np.maximum(np.abs(aside) - np.repeat(m.feel, [2, 2]), 0.0)
        give = gain * felt  # go where the contact pushes, as fast as a hand does
        for axes, top in (((0, 1), m.max_yield_speed[0] * dt), ((2, 3), m.max_yield_speed[1] * dt)):
            size = float(np.linalg.norm(give[list(axes)]))
            if size > top:
                give[list(axes)] *= top / size
        delta[[0, 1, 3, 4]] = give
        delta += self._tremor(dt)
        self.z += delta[2]
        progress = self.z - status.pose_error[2]  # where the follower is along z
        if progress > self._best + 0.0005:
            self._best, self._blocked_since = progress, None
        elif push > 0.8 * m.push_limit and self._blocked_since is None:
            self._blocked_since = self.t
        if progress >= m.travel:
            return LeaderStep(delta, True, f"pushed {progress * 1000:.0f} mm along the hole")
        if self._blocked_since is not None and self.t - self._blocked_since >= m.stuck_s:
            if self.tries >= m.retries:
                return LeaderStep(delta, True, f"stuck at {progress * 1000:.0f} mm after "
                                               f"{self.tries} tries")
            self.tries += 1
            self._back_until = self.t + m.back_off / (2 * m.speed)
            self._blocked_since = None
            self._best = progress - m.back_off
        if self.t >= m.max_s:
            return LeaderStep(delta, True, f"gave up after {m.max_s:g} s")
        return LeaderStep(delta)


class ReplaySource:
    """Replays the leader motions of a recorded demonstration, tick for tick of the follower
    (the file's ``leader_total`` column), ending where the recording ends."""

    def __init__(self, path: str, latency: int = LATENCY, every: int = 10):
        from .demo_file import read_demo

        demo = read_demo(path)
        if demo.rows == 0:
            raise ValueError(f"{path}: the recording holds no rows to replay")
        self.ticks = demo.columns["tick"].astype(int)
        self.total = demo.columns["leader_total"]
        self.sent = np.zeros(6)
        self.path, self.latency, self.every = path, latency, every
        self.steps = 0

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float) -> LeaderStep:
        # the k-th step applies at k * every + latency: LeaderService's schedule
        applies = self.steps * self.every + self.latency
        self.steps += 1
        i = int(np.searchsorted(self.ticks, applies, side="right")) - 1
        target = self.total[i] if i >= 0 else np.zeros(6)
        delta = target - self.sent
        self.sent = target.copy()
        done = applies >= self.ticks[-1]
        return LeaderStep(delta, done, f"replayed {self.path} to tick {self.ticks[-1]}"
                          if done else "")


#: key -> (axis 0-5, sign); q or Enter ends, space stops.
KEYMAP = {"w": (2, 1), "s": (2, -1), "d": (0, 1), "a": (0, -1), "r": (1, 1), "f": (1, -1),
          "i": (3, 1), "k": (3, -1), "l": (4, 1), "j": (4, -1), "o": (5, 1), "u": (5, -1)}
KEY_HELP = ("keys: w/s push in/pull out (z)  a/d x  r/f y  i/k about x  j/l about y  "
            "u/o about z  space stop  q end")


@dataclass
class KeyboardSource:
    """A person at a terminal: each key press adds ``speed`` (m/s) or ``turn`` (rad/s) along
    one tool axis (see :data:`KEYMAP`), space stops, ``q`` ends. A line with the felt force
    and the travel is redrawn as it goes. Keys come from :meth:`press` (tests) or, after
    :meth:`attach`, from the terminal."""

    speed: float = 0.002
    turn: float = np.deg2rad(1.0)
    out: object = None
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(6))
    ended: bool = False
    t: float = 0.0
    travel: float = 0.0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _last_draw: float = -1.0

    def press(self, key: str) -> None:
        with self._lock:
            if key in ("q", "\n", "\r", "\x1b"):
                self.ended = True
            elif key == " ":
                self.velocity[:] = 0.0
            elif key.lower() in KEYMAP:
                axis, sign = KEYMAP[key.lower()]
                self.velocity[axis] += sign * (self.speed if axis < 3 else self.turn)

    def attach(self) -> None:
        """Read keys from the terminal in a background thread (cbreak mode, restored at
        exit)."""
        import atexit
        import termios
        import tty

        if not sys.stdin.isatty():
            raise ValueError("the keyboard source needs a terminal (stdin is not a tty)")
        fd = sys.stdin.fileno()
        saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        atexit.register(termios.tcsetattr, fd, termios.TCSADRAIN, saved)
        print(KEY_HELP, file=self.out or sys.stdout, flush=True)

        def read():
            while not self.ended:
                self.press(os.read(fd, 1).decode(errors="ignore"))

        threading.Thread(target=read, daemon=True).start()

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float) -> LeaderStep:
        with self._lock:
            delta = self.velocity * dt
            ended = self.ended
        self.t += dt
        self.travel += delta[2]
        if self.t - self._last_draw >= 0.2:
            self._last_draw = self.t
            w = ft
            print(f"\r t {self.t:6.1f} s  contact {-w[2]:6.2f} N  lateral "
                  f"{np.hypot(w[0], w[1]):5.2f} N  torque {np.linalg.norm(w[3:]):5.2f} N m  "
                  f"travel {self.travel * 1000:6.1f} mm ", end="", file=self.out or sys.stdout,
                  flush=True)
        return LeaderStep(delta, ended, "ended at the keyboard" if ended else "")


#: name -> (factory, description)
SOURCES = {
    "scripted": (ScriptedTeacher, "a seeded model of a person doing the paper's demonstration"),
    "replay": (ReplaySource, "the leader motions of a recorded demonstration file"),
    "keyboard": (KeyboardSource, "a person at this terminal"),
}


def make_source(name: str, **options) -> LeaderSource:
    try:
        factory, _ = SOURCES[name]
    except KeyError:
        raise ValueError(f"unknown leader source {name!r}: one of {', '.join(SOURCES)}") from None
    return factory(**options)
