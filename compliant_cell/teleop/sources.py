"""Where a leader's motions come from: a scripted person, a recorded trajectory, a keyboard.

Every source is a :class:`LeaderSource`: the leader service calls :meth:`~LeaderSource.step`
every leader period with the follower's latest status (its commanded wrench and pose error)
and F/T reading (what a force-feedback device renders to the person), and publishes the
relative motion it returns (tool frame of the target; m, rad). The registry :data:`SOURCES`
names them.
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import ruckig
from scipy.spatial.transform import Rotation

from ..control.gains import CELL_GAINS
from ..control.motion import RAMP_ACCEL, RAMP_JERK
from ..learner.demo_file import read_demo
from ..protocol import ArmState, ControllerStatus
from ..protocol.errors import UserError

#: Ticks from the status a leader step reacts to until the follower applies it (10 ms at 1 kHz:
#: a teleoperation link's delay, and slack for the processes on a loaded machine).
LATENCY = 10

__all__ = ["LeaderStep", "LeaderSource", "HandModel", "ScriptedTeacher", "TeacherModel",
           "TEACHER_RANGES", "ReplaySource",
           "KeyboardSource", "KEYMAP", "SourceKind", "SOURCES", "make_source"]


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
    reading ``ft`` (environment wrench on the tool, tool frame, N and N m), the period (s) and
    the arm's latest state (``None`` unless the leader service watches states: a source that
    shows what the arm did, the keyboard's), and returns the motion to apply; once it returns
    ``done``, it is not called again. It must return finite values; the follower refuses steps
    beyond its jump limit anyway."""

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float,
             state: ArmState | None = None) -> LeaderStep: ...


#: The axes a hand gives way on: along and about tool x and y (not along z, its push, nor
#: about z, the peg's own axis, which a person does not twist).
HAND_AXES = (0, 1, 3, 4)


@dataclass(frozen=True)
class HandModel:
    """A person's hand on a force-feedback master, as an admittance of the leader's target to
    the contact the device renders from the follower's F/T sensor.

    The hand gives way along and about tool x and y (:data:`HAND_AXES`) at the speed of
    ``F / damping``: a relaxed grip moves where the contact pushes it. It feels nothing below
    ``feel`` (N, N m), gives way no faster than ``max_speed`` (m/s, rad/s: a hand's corrective
    motions are a few cm/s, however hard the contact kicks; at the wedge's release the F/T
    peaks at tens of N, and a faster hand kicked the target 5.4 mm in one step, beyond the
    follower's jump limit), and pushes no harder than ``push_limit`` (N): above it, it gives
    way back along z at the same damping. ``stiffness`` (N/m, N m/rad) pulls it back toward
    where the person holds it.

    Where the numbers come from: all are the scripted teacher's (:class:`TeacherModel`, the
    hand the cell's demonstrations were developed with; typical figures, not measured ones).
    Its damping is a time constant ``tau_s`` of 30 ms against the follower's stiffness (1500
    N/m, 100 N m/rad), i.e. 45 N s/m and 3 N m s/rad: several times a human hand's own
    viscosity holding a posture (of order 10 N s/m, Tsuji et al., "Human hand impedance
    characteristics during maintained posture", Biol. Cybern. 1995), as befits a device that
    renders the contact scaled down. Its stiffness is 0: a person teaching compliance goes with
    the contact rather than holding a posture against it (a hand's own posture stiffness, a
    few hundred N/m, Mussa-Ivaldi, Hogan and Bizzi, J. Neurosci. 1985, is about a posture the
    person then moves). Measured on a keyboard push-in at 8 mm/s (6 deg, seed 5): time
    constants of 10 and 100 ms teach the paper's result as 30 ms does, and so does a stiffness
    of 300 N/m and 1 N m/rad (at 4, 6 and 8 deg); at 5 ms the peg slides in under 2.5 N and the
    learner sees no contact to learn from.
    """

    tau_s: float = 0.03  # s
    #: The follower's stiffness the time constant is against (N/m, N m/rad): the cell's gains
    #: (``control.gains.CELL_GAINS``, what ``experiments.demo.demo_params`` gives the master).
    follower_stiffness: tuple[float, float] = (CELL_GAINS.stiff_k_f, CELL_GAINS.stiff_k_theta)
    stiffness: tuple[float, float] = (0.0, 0.0)  # N/m, N m/rad
    feel: tuple[float, float] = (0.3, 0.01)  # N, N m
    max_speed: tuple[float, float] = (0.03, float(np.deg2rad(20.0)))  # m/s, rad/s
    push_limit: float = 10.0  # N

    def __post_init__(self) -> None:
        if not (self.tau_s > 0 and min(self.follower_stiffness) > 0 and min(self.stiffness) >= 0
                and min(self.feel) >= 0 and min(self.max_speed) > 0 and self.push_limit > 0):
            raise ValueError(f"a hand needs tau_s, follower stiffness, max_speed and push_limit "
                            f"> 0, stiffness and feel >= 0: {self}")

    def give(self, ft: np.ndarray, push: float, dt: float,
             held: np.ndarray | None = None) -> np.ndarray:
        """The hand's own motion over ``dt`` (s; 6, tool frame, m and rad): where the contact
        ``ft`` (the environment's wrench on the tool, N and N m) pushes it, and back along z
        by what the follower's ``push`` (its commanded force along tool z, N) exceeds the
        limit by. ``held``: how far the hand has given way so far (6), which its stiffness
        pulls back."""
        k_f, k_t = self.follower_stiffness
        delta = np.zeros(6)
        delta[2] = -(max(0.0, push - self.push_limit) / k_f * (dt / self.tau_s))
        gain = dt / (self.tau_s * np.array([k_f, k_f, k_t, k_t]))
        aside = np.asarray(ft)[list(HAND_AXES)]
        felt = np.sign(aside) * np.maximum(np.abs(aside) - np.repeat(self.feel, [2, 2]), 0.0)
        if held is not None and max(self.stiffness) > 0:
            felt = felt - np.repeat(self.stiffness, [2, 2]) * np.asarray(held)[list(HAND_AXES)]
        give = gain * felt
        for axes, top in (((0, 1), self.max_speed[0] * dt), ((2, 3), self.max_speed[1] * dt)):
            size = float(np.linalg.norm(give[list(axes)]))
            if size > top:
                give[list(axes)] *= top / size
        delta[list(HAND_AXES)] = give
        return delta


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
    ``yield_tau_s`` against the follower's stiffness, no faster than ``max_yield_speed``: its
    :attr:`hand`, the keyboard leader's too), except about the peg's own axis, which a person
    does not twist; and it trembles. It does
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
    #: The hand's figures are :class:`HandModel`'s (one set, the keyboard's hand too):
    push_limit: float = HandModel.push_limit  # N: the hand stops advancing above this push
    yield_tau_s: float = HandModel.tau_s  # s
    feel: tuple[float, float] = HandModel.feel  # N, N m: smallest force, torque it yields to
    #: A hand gives way at most this fast (m/s, rad/s): its corrective motions are a few cm/s,
    #: however hard the contact kicks (at the wedge's release the F/T peaks at tens of N).
    max_yield_speed: tuple[float, float] = HandModel.max_speed
    #: The follower's stiffness (N/m, N m/rad).
    stiffness: tuple[float, float] = HandModel.follower_stiffness
    tremor_hz: float = 8.7
    tremor_m: float = 1e-4
    tremor_rad: float = np.deg2rad(0.05)
    travel: float = 0.055  # m along z the person means to push (standoff + insertion)
    stuck_s: float = 2.0  # s
    back_off: float = 0.002  # m
    retries: int = 10
    max_s: float = 90.0

    @property
    def hand(self) -> HandModel:
        """How the hand gives way to the contact (its yield, feel and push limit)."""
        return HandModel(tau_s=self.yield_tau_s, follower_stiffness=self.stiffness,
                         feel=self.feel, max_speed=self.max_yield_speed,
                         push_limit=self.push_limit)


#: The hand's intended speed stays within this factor of ``TeacherModel.speed`` however the slow
#: intent drifts: it slows and hurries, but neither stops (that is a pause) nor runs away. A
#: choice of this model, not a measurement.
SPEED_FACTOR = (0.3, 1.7)
#: Progress along z (m) that counts as advancing: 0.5 mm, five times the tremor's amplitude, so
#: trembling in place is not progress.
PROGRESS_STEP = 0.0005
#: Pushing above this share of ``TeacherModel.push_limit`` without progress is being blocked (the
#: hand is near its limit; ``stuck_s`` of it and it backs off).
BLOCKED_PUSH = 0.8
#: Backing off, the hand moves at this multiple of its mean speed (a deliberate pull-back).
BACK_OFF_SPEED = 2.0


class ScriptedTeacher:
    """:class:`TeacherModel` driven by a seeded random generator (every draw is seeded)."""

    def __init__(self, seed: int = 0, model: TeacherModel | None = None):
        self.m = model or TeacherModel()
        self.hand = self.m.hand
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

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float,
             state: ArmState | None = None) -> LeaderStep:
        m = self.m
        self.t += dt
        wrench = np.asarray(status.wrench_cmd)
        # slowly varying intent (Ornstein-Uhlenbeck, 1 s correlation) and pauses
        self._slow += -self._slow * dt + np.sqrt(2 * dt) * self.rng.normal()
        if self.t >= self._pause_until and self.rng.random() < m.pause_rate_hz * dt:
            self._pause_until = self.t + self.rng.uniform(*m.pause_s)
        paused = self.t < self._pause_until
        speed = 0.0 if paused else m.speed * float(np.clip(1 + m.speed_variation * self._slow,
                                                           *SPEED_FACTOR))
        if self.t < self._back_until:
            speed = -BACK_OFF_SPEED * m.speed
        push = wrench[2]
        delta = self.hand.give(ft, push, dt)  # go where the contact pushes, as a hand does
        delta[2] += speed * dt
        delta += self._tremor(dt)
        self.z += delta[2]
        progress = self.z - status.pose_error[2]  # where the follower is along z
        if progress > self._best + PROGRESS_STEP:
            self._best, self._blocked_since = progress, None
        elif push > BLOCKED_PUSH * m.push_limit and self._blocked_since is None:
            self._blocked_since = self.t
        if progress >= m.travel:
            return LeaderStep(delta, True, f"pushed {progress * 1000:.0f} mm along the hole")
        if self._blocked_since is not None and self.t - self._blocked_since >= m.stuck_s:
            if self.tries >= m.retries:
                return LeaderStep(delta, True, f"stuck at {progress * 1000:.0f} mm after "
                                               f"{self.tries} tries")
            self.tries += 1
            self._back_until = self.t + m.back_off / (BACK_OFF_SPEED * m.speed)
            self._blocked_since = None
            self._best = progress - m.back_off
        if self.t >= m.max_s:
            return LeaderStep(delta, True, f"gave up after {m.max_s:g} s")
        return LeaderStep(delta)


class ReplaySource:
    """Replays the leader motions of a recorded demonstration, tick for tick of the follower
    (the file's ``leader_total`` column), ending where the recording ends."""

    def __init__(self, path: str, latency: int = LATENCY, every: int = 10):
        demo = read_demo(path)
        if demo.rows == 0:
            raise UserError(f"{path}: the recording holds no rows to replay")
        self.ticks = demo.columns["tick"].astype(int)
        self.total = demo.columns["leader_total"]
        self.sent = np.zeros(6)
        self.path, self.latency, self.every = path, latency, every
        self.steps = 0

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float,
             state: ArmState | None = None) -> LeaderStep:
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


#: The keyboard leader's bounds: the fastest it moves along (m/s) and about (rad/s) each tool
#: axis however many keys are pressed, and how fast its speed may change: the master's line's
#: ramp for translation (``control.motion.RAMP_ACCEL``/``RAMP_JERK``), and for rotation
#: 0.5 rad/s^2 and 10 rad/s^3 (our choice: 5 deg/s is reached in about 0.25 s).
KEY_MAX_SPEED = 0.010
KEY_MAX_TURN = np.deg2rad(5.0)
KEY_TURN_ACCEL, KEY_TURN_JERK = 0.5, 10.0


#: The status line: redrawn every ``DRAW_EVERY_S`` (s); its contact wrench low-passed with time
#: constant ``CONTACT_FILTER_S`` (s, first order), slow enough to read at that refresh (the raw
#: F/T of one step jumps between 0 and 15 N from one refresh to the next as the peg sticks and
#: slips) and quick enough to show a touch within a refresh.
DRAW_EVERY_S = 0.2
CONTACT_FILTER_S = 0.2
#: In contact: the filtered contact force above this (N), five times the F/T's level with
#: nothing touching (0.1 N, measured by the learner on its recordings' first second).
CONTACT_N = 0.5
#: Blocked: the keys ask to move along a direction, the arm's measured progress along it over
#: the last ``BLOCKED_WINDOW_S`` (s) is under ``PROGRESS_STEP``, and the contact pushes back
#: with at least ``BLOCKED_PUSH`` of the push's bound: the hand's push limit, or without a hand
#: the follower's lead cap times its stiffness (15 N: the most a held-back arm pushes with).
BLOCKED_WINDOW_S = 1.0


@dataclass
class KeyboardSource:
    """A person at a terminal: each key press raises or lowers the speed asked for along or
    about one tool axis by ``speed`` (m/s) or ``turn`` (rad/s), at most ``max_speed`` /
    ``max_turn`` (see :data:`KEYMAP`); space asks for rest, ``q`` ends. The leader's speed
    follows what is asked with bounded acceleration and jerk (ruckig's velocity interface, one
    degree of freedom per axis), so a key never makes the target jump.

    The keys give the intent; ``hand`` (on by default, ``None``: keys only) adds what a
    person's hand on a force-feedback device would do with the contact it feels
    (:class:`HandModel`, the scripted teacher's): it gives way to the measured F/T along and
    about x and y and pushes no harder than its limit, so the contact turns and shifts the
    tool while the keys push in. Without it the master's target is stiff: a keyboard renders
    no force, and nothing yields.

    The status lines (redrawn every :data:`DRAW_EVERY_S` on ``out``) show what was
    asked and what the arm did, from what the cell measures: the arm's displacement and turn
    since the start from the follower's reported flange pose (``ArmState``, in the starting
    tool frame), the contact force low-passed over :data:`CONTACT_FILTER_S`, its lateral part
    and its torque about tool x and y (how the contact tilts the tool: the misalignment being
    fought, as the wrist's own sensor tells it), what the hand gave, and ``BLOCKED`` only when
    contact holds the arm back (see :data:`BLOCKED_WINDOW_S`). While attached to a terminal,
    log records are printed above the status line, never over it. Keys come from
    :meth:`press` (tests) or, after :meth:`attach`, from the terminal."""

    speed: float = 0.002
    turn: float = np.deg2rad(1.0)
    max_speed: float = KEY_MAX_SPEED
    max_turn: float = KEY_MAX_TURN
    max_lead: float | None = CELL_GAINS.max_lead
    hand: HandModel | None = field(default_factory=HandModel)
    out: object = None
    #: What the keys ask for, and the leader's own speed (m/s, rad/s per tool axis).
    command: np.ndarray = field(default_factory=lambda: np.zeros(6))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(6))
    ended: bool = False
    t: float = 0.0
    #: As of the last step: the arm's measured displacement (m) and turn (rotation vector,
    #: rad) since the start, in the starting tool frame (``None`` before a state came); the
    #: contact wrench low-passed (N, N m, tool frame); what the hand gave so far (m, rad);
    #: whether contact holds the arm back.
    moved: np.ndarray | None = None
    turned: np.ndarray | None = None
    contact: np.ndarray = field(default_factory=lambda: np.zeros(6))
    given: np.ndarray = field(default_factory=lambda: np.zeros(6))
    blocked: bool = False
    line: str = ""
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _last_draw: float = -1.0
    _drawn: bool = False
    _otg: object = None
    _start: tuple[np.ndarray, Rotation] | None = None
    _trail: deque = field(default_factory=deque)

    def __post_init__(self) -> None:
        if not (0 < self.speed <= self.max_speed and 0 < self.turn <= self.max_turn):
            raise ValueError(f"a key's step must be in (0, max]: speed {self.speed} of "
                            f"{self.max_speed} m/s, turn {self.turn} of {self.max_turn} rad/s")

    def press(self, key: str) -> None:
        with self._lock:
            if key in ("q", "\n", "\r", "\x1b"):
                self.ended = True
            elif key == " ":
                self.command[:] = 0.0
            elif key.lower() in KEYMAP:
                axis, sign = KEYMAP[key.lower()]
                top = self.max_speed if axis < 3 else self.max_turn
                step = self.speed if axis < 3 else self.turn
                self.command[axis] = float(np.clip(self.command[axis] + sign * step, -top, top))

    def attach(self) -> None:
        """Read keys from the terminal in a background thread (cbreak mode, restored at
        exit), and print log records above the status line."""
        import atexit
        import termios
        import tty

        if not sys.stdin.isatty():
            raise UserError("the keyboard source needs a terminal (stdin is not a tty)")
        fd = sys.stdin.fileno()
        saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        atexit.register(termios.tcsetattr, fd, termios.TCSADRAIN, saved)
        root = logging.getLogger()
        handler = _AboveTheLine(self)
        handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
        streams = [h for h in root.handlers if isinstance(h, logging.StreamHandler)]
        for h in streams:
            root.removeHandler(h)
        root.addHandler(handler)
        atexit.register(lambda: [root.removeHandler(handler)] + [root.addHandler(h)
                                                                 for h in streams])
        hand = ("the hand gives way to the contact (--no-hand: keys only)" if self.hand
                else "no hand: the target is stiff, nothing gives way to the contact")
        print(f"{KEY_HELP}\n{hand}", file=self.out or sys.stdout, flush=True)

        def read():
            while not self.ended:
                self.press(os.read(fd, 1).decode(errors="ignore"))

        threading.Thread(target=read, daemon=True).start()

    def _ramp(self, dt: float) -> np.ndarray:
        """Move the leader's speed toward what is asked for over ``dt``; return the motion."""
        if self._otg is None or self._otg[0].delta_time != dt:
            inp = ruckig.InputParameter(6)
            inp.control_interface = ruckig.ControlInterface.Velocity
            inp.current_position = [0.0] * 6
            inp.current_velocity = self.velocity.tolist()
            inp.current_acceleration = [0.0] * 6
            inp.max_velocity = [self.max_speed] * 3 + [self.max_turn] * 3
            inp.max_acceleration = [RAMP_ACCEL] * 3 + [KEY_TURN_ACCEL] * 3
            inp.max_jerk = [RAMP_JERK] * 3 + [KEY_TURN_JERK] * 3
            self._otg = (ruckig.Ruckig(6, dt), inp, ruckig.OutputParameter(6))
        otg, inp, out = self._otg
        with self._lock:
            inp.target_velocity = self.command.tolist()
        before = np.array(inp.current_position)
        otg.update(inp, out)
        out.pass_to_input(inp)
        self.velocity[:] = out.new_velocity
        return np.array(out.new_position) - before

    def step(self, status: ControllerStatus, ft: np.ndarray, dt: float,
             state: ArmState | None = None) -> LeaderStep:
        delta = self._ramp(dt)
        ft = np.asarray(ft, dtype=float)
        if self.hand is not None:
            give = self.hand.give(ft, status.wrench_cmd[2], dt, self.given)
            self.given += give
            delta = delta + give
        with self._lock:
            ended = self.ended
            asked = self.command.copy()
        self.t += dt
        self.contact += (1.0 - np.exp(-dt / CONTACT_FILTER_S)) * (ft - self.contact)
        if state is not None:
            self._measure(state)
        self.blocked = self._held_back(asked[:3])
        if ended or self.t - self._last_draw >= DRAW_EVERY_S:
            self._last_draw = self.t
            self._draw(asked, final=ended)
        return LeaderStep(delta, ended, "ended at the keyboard" if ended else "")

    def _measure(self, state: ArmState) -> None:
        """The arm's displacement and turn since the start, from its reported flange pose."""
        x = np.asarray(state.flange_pos)
        r = Rotation.from_quat(state.flange_quat, scalar_first=True)
        if self._start is None:
            self._start = (x, r)
        x0, r0 = self._start
        self.moved = r0.inv().apply(x - x0)
        self.turned = (r0.inv() * r).as_rotvec()
        self._trail.append((self.t, self.moved))
        while len(self._trail) > 1 and self._trail[1][0] <= self.t - BLOCKED_WINDOW_S:
            self._trail.popleft()

    def _held_back(self, asked: np.ndarray) -> bool:
        """Contact holds the arm back: see :data:`BLOCKED_WINDOW_S`."""
        speed = float(np.linalg.norm(asked))
        if speed == 0.0 or self.moved is None or self._trail[0][0] > self.t - BLOCKED_WINDOW_S:
            return False
        u = asked / speed
        progress = float(u @ (self.moved - self._trail[0][1]))
        against = float(-u @ self.contact[:3])
        bound = (self.hand.push_limit if self.hand is not None
                 else None if self.max_lead is None else CELL_GAINS.stiff_k_f * self.max_lead)
        return progress < PROGRESS_STEP and against >= max(CONTACT_N, BLOCKED_PUSH * (bound or 0))

    def _draw(self, asked: np.ndarray, final: bool = False) -> None:
        f = self.contact
        force = float(np.linalg.norm(f[:3]))
        state = ("BLOCKED: contact holds the arm back" if self.blocked
                 else "in contact" if force >= CONTACT_N else "free")
        if self.moved is None:
            arm = " arm      no state yet"
        else:
            m, r = self.moved * 1000, np.rad2deg(self.turned)
            arm = (f" arm      moved x {m[0]:+5.1f} y {m[1]:+5.1f} z {m[2]:+6.1f} mm "
                   f"(|d| {np.linalg.norm(m):5.1f})  turned x {r[0]:+4.1f} y {r[1]:+4.1f} deg")
        g, gr = self.given * 1000, np.rad2deg(self.given[3:])
        hand = (f" hand     gave x {g[0]:+5.1f} y {g[1]:+5.1f} z {g[2]:+5.1f} mm  "
                f"turned x {gr[0]:+4.1f} y {gr[1]:+4.1f} deg" if self.hand is not None
                else " hand     none: the target is stiff")
        others = [f"{'xyz'[i % 3]} {asked[i] * 1000:+.1f} mm/s" if i < 3 else
                  f"about {'xyz'[i % 3]} {np.rad2deg(asked[i]):+.1f} deg/s"
                  for i in (0, 1, 3, 4, 5) if asked[i] != 0.0]
        lines = [f" t {self.t:6.1f} s  asked z {asked[2] * 1000:+5.1f} mm/s (leader "
                 f"{self.velocity[2] * 1000:+5.1f}){''.join(', ' + o for o in others)}  "
                 f"{state}", arm,
                 f" contact  {force:5.2f} N: push {-f[2]:+6.2f}, lateral x {f[0]:+5.2f} "
                 f"y {f[1]:+5.2f} N, torque x {f[3]:+5.2f} y {f[4]:+5.2f} N m", hand]
        width = shutil.get_terminal_size((200, 24)).columns - 1  # a wrapped line breaks redraw
        text = "\n".join(x[:width] for x in lines)
        print(self._redraw() + text + ("\n" if final else ""), end="",
              file=self.out or sys.stdout, flush=True)
        self.line, self._drawn = text, not final

    def _redraw(self) -> str:
        """Terminal codes: back to the status line's first line, cleared to the screen's end."""
        up = self.line.count("\n") if self._drawn else 0
        return (f"\x1b[{up}A" if up else "") + "\r\x1b[J"


class _AboveTheLine(logging.Handler):
    """Log records printed above a keyboard source's status line, which is then redrawn."""

    def __init__(self, source: KeyboardSource):
        super().__init__()
        self.source = source

    def emit(self, record: logging.LogRecord) -> None:
        out = self.source.out or sys.stdout
        try:
            line = f"\n{self.source.line}" if self.source._drawn else ""
            print(f"{self.source._redraw()}{self.format(record)}{line}", end="" if line else "\n",
                  file=out, flush=True)
        except Exception:
            self.handleError(record)


@dataclass(frozen=True)
class SourceKind:
    """A leader source by name: its class (built with the source's own keywords) and a
    one-line description (``cell demo --help``)."""

    factory: type
    description: str


SOURCES: dict[str, SourceKind] = {
    "scripted": SourceKind(ScriptedTeacher,
                           "a seeded model of a person doing the paper's demonstration"),
    "replay": SourceKind(ReplaySource, "the leader motions of a recorded demonstration file"),
    "keyboard": SourceKind(KeyboardSource, "a person at this terminal"),
}


def make_source(name: str, **options) -> LeaderSource:
    try:
        factory = SOURCES[name].factory
    except KeyError:
        raise UserError(f"unknown leader source {name!r}: one of {', '.join(SOURCES)}") from None
    return factory(**options)
