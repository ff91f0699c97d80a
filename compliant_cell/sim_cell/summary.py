"""What an episode of the sim comes to, as one typed value: :class:`EpisodeSummary`, made by the
sim at the end of an episode, sent as the ``finished`` event's ``detail`` (its JSON:
:meth:`EpisodeSummary.to_json`, the keys outside clients read), returned by
``SimService.run_episode`` and ``CellClient.run_episode`` and printed by ``cell fused``.

Units: seconds, millimetres, degrees and newtons as the field names say; joint distances in rad.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict

from ..protocol import ParamsAck

__all__ = ["ArmCounts", "ArmPose", "Outcome", "ArmMetrics", "Metrics", "TickTimes", "DriverReport",
           "Fault", "ParamsApplied", "EpisodeSummary"]


class _Value(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ArmCounts(_Value):
    """An arm's ticks in the episode: commands applied, ticks held (no command), deadline
    misses, and why it was evicted (``None``: it was not). Realtime only: ticks that applied
    an earlier tick's command (``late``) and the oldest command applied (``max_age_ticks``)."""

    applied: int
    held: int
    deadline_misses: int
    evicted: str | None
    late: int | None = None
    max_age_ticks: int | None = None


class ArmPose(_Value):
    """An arm at the start of the episode: its joints (rad) and the conditioning of its
    Jacobian at the tooltip in the tool frame (its condition number and smallest singular
    value)."""

    q: list[float]
    tcs_jacobian_condition: float
    smallest_singular_value: float


class Outcome(_Value):
    """``success``, ``jam``, ``timeout`` or ``fault``; why; when (s) and where (depth mm, the
    axes' angle in degrees). A fault keeps what was decided before it under ``before``."""

    outcome: str
    reason: str
    time_s: float
    depth_mm: float
    angle_deg: float
    before: Outcome | None = None


class ArmMetrics(_Value):
    """An arm's share of the paper's Table II: joint distances (rad; weighted by the lever of
    each joint) and the peak contact force it measured (N)."""

    joint_distance: float
    weighted_joint_distance: float
    max_joint_distance: float
    peak_contact_force: float


class Metrics(_Value):
    """The episode's figures: its duration (s), its initial angle (deg), the deepest insertion
    (mm), the peak net contact force (N), and each arm's :class:`ArmMetrics`."""

    duration_s: float
    initial_angle_deg: float
    max_depth_mm: float
    peak_net_contact_force: float
    master: ArmMetrics
    slave: ArmMetrics


class TickTimes(_Value):
    """The ticks' wall times (us): median, 99th percentile, largest."""

    p50: float
    p99: float
    max: float


class DriverReport(_Value):
    """The stand-in driver's counts of one arm: commands refused, limits violated by kind, the
    peak fraction of each limit reached."""

    refused: int
    violations: dict[str, int]
    peak_fraction: dict[str, float]


class Fault(_Value):
    """The fault that ended an episode: the arm, why, the tick it was detected at, the last tick
    both arms ran before they were held, and each arm's last commanded tick (``None``: none)."""

    arm: str
    reason: str
    detected_tick: int
    held_tick: int
    last_commands: dict[str, int | None]


class ParamsApplied(_Value):
    """A parameter set an arm's controller applied during the episode, as it acknowledged it:
    the request's ``version``, the sender the request named (``requested_by``: not proof, but
    the router admits such puts only from the learner, operator and teleop roles), the tick it
    was applied at, and whether it is one the client that ran the episode sent for it
    (``own``)."""

    version: int | None
    requested_by: str
    tick: int | None
    own: bool


class EpisodeSummary(_Value):
    """One episode as the sim ran it (see the module's docstring). ``acks`` (the controllers'
    acknowledgements of their parameters, per arm), ``params`` (every parameter set each arm
    applied in the episode, in order), ``params_changed`` (whether any arm ran anything but
    the one set the client gave it at tick 0) and ``reset`` (the reset by motion before it,
    with the plan's ``phases``) are added by the client that ran it; ``driver`` is there when
    the sim has the stand-in driver."""

    ticks: int
    final_tick: int
    wall_s: float
    ticks_per_s: float | None
    arms: dict[str, ArmCounts]
    rejections: dict[str, int]  # samples the sim rejected during this episode, by reason
    #: Commands of an episode that had ended (on their way as it ended), dropped during this
    #: one, by arm: no one's fault, not rejections.
    superseded: dict[str, int]
    warnings: dict[str, int]
    qpos: list[float]
    qvel: list[float]
    initial: dict[str, ArmPose] | None
    tick_us: TickTimes | None
    outcome: Outcome | None
    metrics: Metrics
    phase: str
    joint_writes: int
    driver: dict[str, DriverReport] | None = None
    fault: Fault | None
    acks: dict[str, ParamsAck] | None = None
    params: dict[str, list[ParamsApplied]] | None = None
    params_changed: bool | None = None
    reset: EpisodeSummary | None = None
    phases: list[tuple[str, float, float]] | None = None

    def to_json(self) -> dict[str, Any]:
        """The JSON-compatible dict of what was set (keys as the sim has always sent them)."""
        return self.model_dump(mode="json", exclude_unset=True)
