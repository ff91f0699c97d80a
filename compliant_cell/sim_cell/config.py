"""The sim's settings: :class:`SimConfig`, what ``cell sim``'s flags and a fused cell set."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from ..protocol.errors import UserError
from ..protocol.messages import ARMS
from .outcome import OutcomeCriteria
from .scene import SceneOptions

__all__ = ["SimConfig"]


@dataclass(frozen=True)
class SimConfig:
    mode: Literal["lockstep", "realtime"] = "lockstep"
    #: Service expected to command each arm.
    controllers: dict[str, str] = field(default_factory=lambda: {a: a for a in ARMS})
    deadline_s: float = 0.25
    evict_after_s: float = 10.0
    max_command_age_s: float = 0.005
    #: Seconds to wait at ``start`` for registered controllers to announce themselves.
    wait_for_controllers_s: float = 10.0
    clock_every: int = 10  # ticks between clock, truth and telemetry samples
    scene: SceneOptions = field(default_factory=SceneOptions)
    criteria: OutcomeCriteria = field(default_factory=OutcomeCriteria)
    #: Seeded noise of a reset: tilt (deg) and lateral tip position (m), standard deviations.
    angle_noise_deg: float = 0.1
    lateral_noise: float = 0.0001
    #: Seeded sensing noise (standard deviations) on the published joint positions (rad) and
    #: flange F/T (N; torques a hundredth of it in N m), drawn per tick from the reset's seed.
    #: Off by default (the single episodes in docs/ are without it); a sweep's repetitions use
    #: :data:`SENSING_NOISE`.
    joint_noise_rad: float = 0.0
    ft_noise_n: float = 0.0
    #: Where to write each episode's per-tick log (``.npz``; ``{episode}`` is substituted).
    tick_log: str | None = None
    #: Behave as a robot driver in the sim's place (``sim_cell.driver``): start at the home
    #: pose, never write joint positions after start-up (only resets by motion), refuse
    #: commands beyond the Panda's torque and torque-rate limits, count motion beyond its
    #: position, velocity, acceleration and jerk limits.
    driver: bool = False

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise UserError(f"sim mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        unknown = set(self.controllers) - set(ARMS)
        if unknown:
            raise UserError(f"controllers for unknown arms {sorted(unknown)}; arms are {ARMS}")
        for name in ("deadline_s", "evict_after_s", "max_command_age_s"):
            if not getattr(self, name) > 0:
                raise UserError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.clock_every < 1:
            raise UserError(f"clock_every must be >= 1, got {self.clock_every}")
