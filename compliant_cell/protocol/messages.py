"""Typed messages of the cell's wire.

Every message carries the same header: ``schema`` (the wire version of its type), ``seq`` (a
per-publisher counter), ``tick`` and ``stamp_ns`` (simulated time of the tick it belongs to, in
nanoseconds) and ``sender`` (the service that published it). Models are frozen, reject unknown
fields (``extra="forbid"``) and non-finite floats, check array lengths, and are decoded
strictly (:func:`~.codec.decode`): no string or boolean is coerced into a number
(``"tick": "12"``, ``"schema": true`` and ``"speed": false`` are refused; an integer is a valid
float), so a bad sample fails at decoding, never deeper in a service. Every key has a payload
size limit, enforced before decoding (:attr:`~.keys.Topic.max_bytes`), and JSON nesting is
bounded (the parser refuses beyond depth 200).

Conventions (the same as a Panda driver reports them):

- joint vectors are ordered joint 1..7, radians, rad/s, newton-metres;
- ``flange_pos``/``flange_quat`` are the flange pose in the arm's *own base frame* (metres; unit
  quaternion ``w, x, y, z``);
- ``wrench_ext`` is the wrench the environment exerts on the tool, measured by the flange F/T
  sensor with the tool's own weight removed, expressed in the flange frame about the flange
  origin: ``fx, fy, fz`` (N), ``tx, ty, tz`` (N m).
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "SCHEMA_VERSION",
    "ARMS",
    "Message",
    "ArmState",
    "JointTorqueCommand",
    "Clock",
    "EpisodeControl",
    "Event",
    "EventKind",
    "ImpedanceParams",
    "ParamsAck",
    "ControllerStatus",
    "COCS",
    "MAX_K_F",
    "MAX_K_THETA",
    "CellTruth",
    "LeaderTarget",
    "DemoRecorded",
    "LearnedParams",
    "ToolPose",
    "JointMotion",
]

#: Wire version of every message type in this module. Bump it together with the keys' version.
SCHEMA_VERSION = 1

#: The two arms of the cell. The master carries the peg, the slave the hole block.
ARMS = ("master", "slave")

Arm = Literal["master", "slave"]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec4 = Annotated[list[float], Field(min_length=4, max_length=4)]
Vec6 = Annotated[list[float], Field(min_length=6, max_length=6)]
Vec7 = Annotated[list[float], Field(min_length=7, max_length=7)]

#: Centres of compliance an arm can use: its flange (the paper's "wrist") or its tooltip (the
#: peg tip for the master, the hole mouth for the slave).
COCS = ("wrist", "tooltip", "other_tooltip")
NonNegInt = Annotated[int, Field(ge=0)]

#: Largest stiffness accepted (N/m, N m/rad): every entry of ``k_f`` / ``k_theta`` within
#: plus or minus it, and (the controller checks it: a matrix's property, not an entry's) every
#: eigenvalue at most it. Not Franka's figures: bounds chosen so the 1 kHz loop stays well
#: inside its stability margin with the Panda's effective end-effector mass (~1-3 kg:
#: omega dt < 0.1), and above the 1000-2000 N/m, 50-150 N m/rad used for stiff axes.
MAX_K_F = 5000.0
MAX_K_THETA = 500.0


def _stiffness(limit: float):
    """A 3x3 stiffness matrix on the wire: three rows of three numbers within +-``limit``."""
    entry = Annotated[float, Field(ge=-limit, le=limit)]
    return Annotated[list[Annotated[list[entry], Field(min_length=3, max_length=3)]],
                     Field(min_length=3, max_length=3)]


def _stiff(k: float) -> list[list[float]]:
    """``k`` on every axis: the stiffness matrix of an arm stiff everywhere."""
    return [[k, 0.0, 0.0], [0.0, k, 0.0], [0.0, 0.0, k]]


StiffnessF = _stiffness(MAX_K_F)
StiffnessTheta = _stiffness(MAX_K_THETA)


class Message(BaseModel):
    """The header every message carries."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, populate_by_name=True
    )

    #: An integer, strictly (``true`` is not 1).
    schema_version: Annotated[int, Field(ge=SCHEMA_VERSION, le=SCHEMA_VERSION)] = Field(
        default=SCHEMA_VERSION, alias="schema")
    seq: NonNegInt = 0
    tick: NonNegInt = 0
    stamp_ns: NonNegInt = 0
    sender: Annotated[str, Field(min_length=1, max_length=64)]


class ArmState(Message):
    """What a robot driver reports for one arm at one tick (published by the sim)."""

    #: Which arm (the key's ``<arm>`` too).
    arm: Arm
    #: The episode it belongs to; a new number is a new episode (a controller re-anchors its
    #: targets where the arm is).
    episode: NonNegInt
    #: Joint positions (rad).
    q: Vec7
    #: Joint velocities (rad/s).
    dq: Vec7
    tau_applied: Vec7  # joint torque the arm applied last tick, after limits (N m)
    tau_commanded: Vec7  # the command it received for that tick, before limits (N m)
    #: The environment's wrench on the tool from the flange F/T sensor, tool weight removed,
    #: flange frame: ``fx, fy, fz`` (N), ``tx, ty, tz`` (N m).
    wrench_ext: Vec6
    #: The flange's position in the arm's base frame (m).
    flange_pos: Vec3
    #: The flange's orientation in the arm's base frame (unit quaternion ``w, x, y, z``).
    flange_quat: Vec4


class JointTorqueCommand(Message):
    """Joint torques for one arm, answering its state of the tick named in the header in the
    episode ``episode`` (a tick number alone recurs in every episode). Gravity is excluded:
    the robot compensates its own gravity, as the real Panda does."""

    #: Which arm (the key's ``<arm>`` too).
    arm: Arm
    #: The episode of the state it answers (that :class:`ArmState`'s ``episode``; ``null``: the
    #: sim's current one). A command of an episode that has ended (on its way as a stop or a
    #: reset ended it) is dropped and counted as ``superseded``: neither applied nor a
    #: rejection. One naming an episode not begun is rejected (``future_episode``). Name it:
    #: with ``null``, a command on its way as a reset takes over an episode is taken for its
    #: tick of the next one (rejected as ``stale_tick`` or ``future_tick``, or applied).
    episode: NonNegInt | None = None
    #: Joint torques (N m), within the Panda's torque and torque-rate limits: a command
    #: beyond them is a fault (the arms are held), not clipped.
    tau: Vec7


class Clock(Message):
    """Simulated time, published by the sim while it steps."""

    #: How the sim steps: ``lockstep`` (on every controller's command) or ``realtime``.
    mode: Literal["lockstep", "realtime"]
    episode: NonNegInt
    #: The simulation step (ns).
    dt_ns: Annotated[int, Field(gt=0)]


class EpisodeControl(Message):
    """Ask the sim to reset to an initial condition, start stepping, stop, or shut down.

    ``reset``: both arms to the paper's initial condition (Fig. 3a) with the peg axis tilted by
    ``angle_deg`` about the tool y axis, perturbed by noise drawn from ``seed``, the tip
    ``standoff_m`` before the hole's mouth along its axis; ``start``: step
    ``ticks`` ticks (``None``: until ``stop``), or until the outcome with ``until_outcome``;
    ``stop``: end the running episode at the next tick boundary; ``shutdown``: stop and exit the
    sim process.
    """

    action: Literal["reset", "start", "stop", "shutdown"]
    #: ``reset``: ``teleport`` writes the initial condition's joints into the simulation;
    #: ``motion`` writes nothing (as a robot driver cannot): a new episode begins where the
    #: arms are, the reset event reports their joints, and the orchestrator drives them to the
    #: initial condition (``JointMotion``).
    reset_mode: Literal["teleport", "motion"] = "teleport"
    #: ``reset``: the initial orientation error about the tool y axis (deg).
    angle_deg: Annotated[float, Field(ge=-45.0, le=45.0)] = 0.0
    #: ``reset``: the seed of the initial pose's noise.
    seed: NonNegInt = 0
    #: ``reset``: the peg tip's distance before the hole's mouth (m).
    standoff_m: Annotated[float, Field(ge=-0.01, le=0.05)] = 0.0
    #: ``start``: how many ticks (``null``: until ``stop``, or a ``reset`` asked for).
    ticks: Annotated[int, Field(gt=0)] | None = None
    #: ``start``: end the episode as soon as its outcome is decided (success, jam, ...).
    until_outcome: bool = False
    #: ``start``: ``episode`` (refereed: outcome and metrics) or ``reset`` (the motion of a
    #: reset by motion: no outcome; its own phase on a dashboard's timeline).
    phase: Literal["episode", "reset"] = "episode"


class EventKind(StrEnum):
    """What an :class:`Event` reports; on the wire, ``kind`` is the value (a string)."""

    RESET = "reset"  # a new episode's initial condition is set (its figures)
    STARTED = "started"  # the episode steps
    OUTCOME = "outcome"  # success, jam, timeout or fault decided
    FINISHED = "finished"  # the episode ended: its summary
    FAULT = "fault"  # the cell stopped the episode: a controller gone, a limit exceeded
    SHUTDOWN = "shutdown"  # the sim exits
    REJECTED = "rejected"  # the first message of a kind the sim refused
    DEADLINE_MISSED = "deadline_missed"  # a controller's first late command of the episode
    EVICTED = "evicted"  # a controller silent for too long: its arm is held from then on
    HELD = "held"  # an arm without a controller at the start: held for the episode
    LIMIT_VIOLATION = "limit_violation"  # an arm beyond a Panda limit (the stand-in driver)


class Event(Message):
    """Something that happened, for people and dashboards: ``kind`` names it, ``detail``
    carries its figures (JSON-compatible values only)."""

    #: What happened (the kinds are listed below).
    kind: EventKind
    #: The episode it happened in.
    episode: NonNegInt = 0
    #: Its figures: ``finished`` carries the episode's summary (``EpisodeSummary``).
    detail: dict[str, Any] = Field(default_factory=dict)


class ImpedanceParams(Message):
    """Impedance parameters of one arm (paper eq. 1-2), all in its tool coordinate system.

    ``k_f`` (N/m) and ``k_theta`` (N m/rad) are symmetric positive semi-definite stiffness
    matrices; an eigenvalue 0 makes that axis compliant. Damping is derived from stiffness with
    ``damping_ratio`` (unit effective mass and inertia, as Franka's example controllers do), and
    ``compliant_damping_f`` (N s/m) / ``compliant_damping_theta`` (N m s/rad) damp compliant axes.
    ``direction`` is the unit direction of motion ``v_d`` and ``speed`` the speed ``nu`` (m/s;
    0 holds still). ``max_lead`` (m) bounds how far the target may run ahead of a blocked arm;
    ``None``, no bound: the target moves along eq. 2 every tick whatever the arm does (as
    franka_ros's Cartesian impedance example follows its target), so a blocked arm pushes harder
    as the target runs on.

    The defaults are the cell's (``control.gains.CELL_GAINS`` is made of them): an arm stiff on
    every axis at its tooltip, holding still. Each field's bounds are checked by decoding; what
    no field can say, the controller checks: the stiffness matrices symmetric, positive
    semi-definite and no eigenvalue above their entries' bound, ``direction`` a unit vector.

    Applied at the tick ``apply_tick`` of episode ``apply_episode`` (both ``None``: at the next
    tick) and acknowledged on ``<arm>/params/ack`` with ``version``; refused parameters (at
    decoding or by the controller) are acknowledged with the reason. ``coc`` is ``wrist`` (the
    flange), ``tooltip`` (its own tool's), or ``other_tooltip``: the point of this arm's hand at
    the other arm's tooltip, followed as that arm publishes it (the paper's future work,
    configuration F).
    """

    arm: Arm
    #: The request's number, echoed in its acknowledgements.
    version: Annotated[int, Field(ge=1)]
    #: The episode to apply them in (``null``: the current one).
    apply_episode: NonNegInt | None = None
    #: The tick to apply them at (``null``: the next one).
    apply_tick: NonNegInt | None = None
    #: The centre of compliance: ``wrist``, ``tooltip`` or ``other_tooltip``.
    coc: Literal[COCS] = "tooltip"
    #: Translational stiffness (N/m), symmetric PSD, no eigenvalue above the entries' bound, in
    #: the TCS.
    k_f: StiffnessF = _stiff(1500.0)
    #: Rotational stiffness (N m/rad), symmetric PSD, no eigenvalue above the entries' bound,
    #: in the TCS.
    k_theta: StiffnessTheta = _stiff(100.0)
    #: Damping of the stiff axes, as a ratio of critical.
    damping_ratio: Annotated[float, Field(ge=0.0, le=5.0)] = 1.0
    #: Damping of the compliant translation axes (N s/m).
    compliant_damping_f: Annotated[float, Field(ge=0.0, le=500.0)] = 20.0
    #: Damping of the compliant rotation axes (N m s/rad).
    compliant_damping_theta: Annotated[float, Field(ge=0.0, le=50.0)] = 1.0
    #: ``v_d``: the unit direction of motion, in the TCS.
    direction: Vec3 = [0.0, 0.0, 1.0]
    #: ``nu``: the speed along ``direction`` (m/s; a careful insertion: the paper's master moves
    #: at a few cm/s).
    speed: Annotated[float, Field(ge=0.0, le=0.1)] = 0.0
    #: How far the target may run ahead of a blocked arm (m; ``null``: no bound).
    max_lead: Annotated[float, Field(ge=0.0, le=0.05)] | None = 0.01
    #: Null-space posture stiffness (N m/rad) toward the episode's initial joints, damping
    #: ``2 sqrt(k)``; 0: none (franka_ros's Cartesian impedance example of 2018; the most its
    #: dynamic reconfigure accepts is 100).
    nullspace_stiffness: Annotated[float, Field(ge=0.0, le=100.0)] = 10.0
    #: Publish this arm's tooltip pose every tick (``<arm>/tooltip``) for the other arm.
    publish_tooltip: bool = False
    #: Reach ``speed`` from the current speed with bounded acceleration and jerk (0.2 m/s^2,
    #: 4 m/s^3) rather than at once (eq. 2 as it is).
    smooth_start: bool = False


class ParamsAck(Message):
    """A controller's answers to :class:`ImpedanceParams`: ``scheduled`` (checked and waiting
    for the tick it names), then applied (at ``applied_tick``); or refused with ``reason``.
    ``version`` is ``None`` if the request was unreadable."""

    arm: Arm
    #: The request's ``version`` (``null``: the request was unreadable).
    version: int | None
    #: ``false``: refused, ``reason`` says why.
    accepted: bool
    #: Checked and waiting for its tick; a final answer follows.
    scheduled: bool = False
    reason: str = ""
    #: Where it was applied (or is scheduled).
    applied_episode: NonNegInt | None = None
    applied_tick: NonNegInt | None = None
    #: The ``sender`` the request named (empty: unreadable). Not proof of who sent it: the
    #: router admits puts on ``<arm>/params`` only from the ``learner``, ``operator`` and
    #: ``teleop`` roles, so it was one of their sessions.
    requested_by: Annotated[str, Field(max_length=64)] = ""


class ControllerStatus(Message):
    """What a Cartesian controller did at one tick, in its tool frame at its CoC (published
    every ``status_every`` ticks of the controller, 10 by default).

    ``wrench_cmd`` is the commanded wrench (eq. 1: F, T) before the Jacobian map: with the arm
    quasi-static it is the paper's estimate of the environment wrench (with opposite sign).
    ``pose_error`` is ``x* - x`` (m) and the rotation vector of ``beta* - beta`` (rad).
    ``tau_requested`` is the torque before the controller's limits; the command carries what it
    sent after them."""

    arm: Arm
    episode: NonNegInt
    #: The version of the parameters in force.
    params_version: NonNegInt
    #: The centre of compliance in force.
    coc: str
    #: The commanded wrench (N, N m) at the CoC, tool frame.
    wrench_cmd: Vec6
    #: ``x* - x`` (m) and the rotation vector of ``beta* - beta`` (rad).
    pose_error: Vec6
    #: The joint torques before the controller's limits (N m).
    tau_requested: Vec7
    #: The flange F/T of the state this tick answered (:class:`ArmState` ``wrench_ext``), so a
    #: leader rendering force to a person sees the same tick as the rest of the status.
    wrench_ext: Vec6 = Field(default_factory=lambda: [0.0] * 6)
    #: Teleoperation, this episode: the sum of the leader's relative motions applied so far
    #: (:class:`LeaderTarget` ``delta`` units), how many were applied, and how many refused
    #: (unreadable, non-finite, another episode's, or a jump beyond the follower's limit).
    leader_total: Vec6 = Field(default_factory=lambda: [0.0] * 6)
    leader_targets: NonNegInt = 0
    leader_refused: NonNegInt = 0
    #: Targets that arrived after the tick they named (applied at once: the run is then no
    #: longer reproducible tick for tick).
    leader_late: NonNegInt = 0


class CellTruth(Message):
    """Simulator ground truth about the workpieces, for people and dashboards only: no
    controller or learner may subscribe to it (a test checks). ``depth`` (m) of the peg tip
    past the mouth, ``misalignment_deg`` between the axes, ``contact_force`` (N, net force
    between the workpieces)."""

    episode: NonNegInt
    #: The peg tip past the hole's mouth along its axis (m; negative: outside).
    depth: float
    #: The angle between the peg's and the hole's axes (deg).
    misalignment_deg: float
    #: The net contact force between the workpieces (N).
    contact_force: float


class LeaderTarget(Message):
    """A teleoperation leader's motion of the follower's target, relative and in the tool
    frame (the paper's teleoperation moved the master by relative motions in its TCS).

    ``delta`` is ``dx, dy, dz`` (m) along the target's own tool axes and a rotation vector
    ``rx, ry, rz`` (rad) about them; the follower moves its impedance target by it at tick
    ``apply_tick`` of the episode (``None``: at its next tick), unless a step exceeds its jump
    limit (then it refuses the target and holds). A target that arrives after the tick it
    names is applied at once and counted late. Naming the tick makes a lockstep demonstration
    reproducible, as parameters' ``apply_tick`` does. ``tick`` (header) is the follower tick
    the leader was reacting to; ``done`` ends the demonstration.

    ``next_tick`` (lockstep simulation only) announces the ``apply_tick`` of the leader's next
    target: the follower then holds that tick's state until the target is there (the simulator
    waits for its command), so no target is ever late. A real-time leader leaves it ``None``.
    """

    arm: Arm
    episode: NonNegInt
    #: ``dx, dy, dz`` (m) and a rotation vector (rad), in the target's tool axes.
    delta: Vec6
    #: The tick to apply it at (``null``: the next one).
    apply_tick: NonNegInt | None = None
    #: Lockstep: the ``apply_tick`` of the next target, which the follower waits for.
    next_tick: NonNegInt | None = None
    #: The demonstration's last target.
    done: bool = False


class DemoRecorded(Message):
    """A demonstration file is complete (published by ``cell demo``): ``path`` on the
    recorder's file system, ``rows`` samples, ``ended`` says what ended it."""

    #: The file, on the recorder's file system.
    path: Annotated[str, Field(min_length=1, max_length=4096)]
    #: Its samples.
    rows: NonNegInt
    #: What ended the recording.
    ended: Annotated[str, Field(max_length=256)] = ""


class LearnedSummary(BaseModel):
    """What a demonstration taught, as the learner sends it: the fields of ``cell learn
    --json`` but its rotation decision's own report. ``direction`` is ``v_d`` of eq. 2 and the
    compliant axes are unit vectors, all in the tool frame; ``speed_mps`` the demonstration's
    median forward speed (m/s), ``travel_m`` its travel (m), ``margin_deg`` the direction's
    margin (deg). ``bic``, ``report`` and ``uncertainty`` are the method's tables as it writes
    them (``cell learn`` prints them); ``warnings`` why the demonstration does not determine
    the parameters well (empty: it does)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    direction: Vec3
    rotation_direction: Vec3 | None = None
    compliant_translation: Annotated[list[Vec3], Field(max_length=3)]
    compliant_rotation: Annotated[list[Vec3], Field(max_length=3)]
    speed_mps: float
    travel_m: float
    margin_deg: float
    bic: dict[str, Any]
    report: dict[str, Any]
    uncertainty: dict[str, Any]
    warnings: list[str]


class LearnedParams(Message):
    """The learner's answer to a demonstration: ``ok`` with what it learned, or the ``error``
    that stopped it (``learned`` is there too when it learned something it did not push), and
    each arm's answer to the parameters it pushed (``pushed``: arm -> that arm's
    :class:`ParamsAck`; one the learner wrote itself, ``accepted`` false with a ``reason``, when
    an arm did not answer in time)."""

    #: The demonstration's file.
    path: str
    ok: bool
    error: str = ""
    learned: LearnedSummary | None = None
    #: Each arm's answer to the parameters pushed to it.
    pushed: dict[Arm, ParamsAck] = Field(default_factory=dict)


class ToolPose(Message):
    """An arm's tooltip pose in its own base frame, published every tick by a controller whose
    parameters ask for it (``publish_tooltip``): what the other arm's controller follows with
    the CoC ``other_tooltip`` (configuration F)."""

    arm: Arm
    episode: NonNegInt
    #: The tooltip's position in the arm's base frame (m).
    pos: Vec3
    #: Its orientation (unit quaternion ``w, x, y, z``).
    quat: Vec4


class JointMotion(Message):
    """Drive one arm through joint waypoints, each reached at rest (a reset by motion).

    From tick ``start_tick`` of episode ``episode`` the controller leaves its Cartesian law and
    tracks rest-to-rest trajectories (ruckig, within the Panda's limits scaled by a safety
    factor): segment ``i`` starts ``starts_s[i]`` s after ``start_tick`` from waypoint ``i - 1``
    (the joints measured at ``start_tick`` for ``i = 0``) and ends at rest at ``waypoints[i]``
    (rad), held until the next segment and to the end of the episode. It answers on
    ``<arm>/params/ack`` with ``version`` (scheduled, then applied; or refused with a reason).
    """

    arm: Arm
    version: Annotated[int, Field(ge=1)]
    episode: NonNegInt
    #: The tick the motion starts at.
    start_tick: NonNegInt = 0
    #: Joint positions (rad) to reach, each at rest.
    waypoints: Annotated[list[Vec7], Field(min_length=1, max_length=8)]
    #: When each segment starts, after ``start_tick`` (s).
    starts_s: Annotated[list[Annotated[float, Field(ge=0.0, le=600.0)]],
                        Field(min_length=1, max_length=8)]

    @model_validator(mode="after")
    def _one_start_per_waypoint(self) -> JointMotion:
        if len(self.starts_s) != len(self.waypoints):
            raise ValueError(f"{len(self.waypoints)} waypoints need as many starts_s, got "
                             f"{len(self.starts_s)}")
        return self
