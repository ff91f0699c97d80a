"""``cell sweep``: the convergence region of configurations, found the paper's way (Table I).

For each configuration and each sign of the initial orientation error, the error grows from
``start`` in ``step`` degrees until a repetition fails (or ``stop`` is passed); the largest
error from which every repetition succeeded is the region's edge in that direction (``None``
if the first already fails). Repetitions differ by seeded noise (seed = repetition) in the
initial pose and in sensing (joint positions and F/T, ``sim_cell.service.SENSING_NOISE``).
Episodes go to Dask workers (:mod:`.pool`): ``workers`` local processes by default, or the
workers of the scheduler at ``scheduler``. Each episode depends only on its configuration,
angle and seed, and every repetition of an angle runs before the next angle is decided, so the
same seeds give the same table whatever the number of workers.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ConfigDict

from ..control.gains import CELL_GAINS, Gains
from ..control.presets import PAPER_AXES, Axes, Configuration, configurations_named
from ..protocol.errors import UserError
from ..sim_cell.scene import SceneOptions
from ..sim_cell.summary import ParamsApplied
from .episode import EpisodeMetrics, EpisodeRequest, EpisodeResult
from .pool import WORKER_TIMEOUT_S, EpisodePool, Job, Progress

__all__ = ["SweepConfig", "TableIRow", "SweepEpisode", "SweepResult", "run_sweep", "run_sweeps",
           "print_sweep", "PAPER_TABLE_I"]

#: The paper's Table I: the largest orientation error (deg) from which every repetition
#: succeeded; ``None``: C failed at 4 already.
PAPER_TABLE_I = {"A": 4, "B": 12, "C": None, "D": 8, "E": 12}


@dataclass(frozen=True)
class SweepConfig:
    configs: tuple[str, ...] = ("A", "B", "C", "D", "E")
    reps: int = 5
    start: float = 4.0
    step: float = 1.0
    stop: float = 16.0
    signs: tuple[int, ...] = (1, -1)
    #: Local worker processes (one thread each), when no ``scheduler`` is given.
    workers: int = 2
    axes: Axes = PAPER_AXES
    #: Scene (joint friction, on or off and its scale; contact friction) and controller gains
    #: of every episode.
    scene: SceneOptions = field(default_factory=SceneOptions)
    gains: Gains = CELL_GAINS
    #: A running Dask scheduler (``tcp://host:8786``) to use instead of a local cluster.
    scheduler: str | None = None
    #: How long that scheduler may have no worker before the sweep gives up (s).
    worker_timeout_s: float = WORKER_TIMEOUT_S
    #: Configurations of one's own (a file's, the flags'), beside the built-in table, that
    #: ``configs`` may name; each travels with its episodes' requests to the workers.
    custom: tuple[Configuration, ...] = ()

    def __post_init__(self) -> None:
        self.table()
        if self.reps < 1 or (self.workers < 1 and self.scheduler is None):
            raise UserError(f"--reps and --workers must be >= 1, got {self.reps}, "
                            f"{self.workers}")
        if not (0 < self.start <= self.stop <= 45 and self.step > 0):
            raise UserError(f"need 0 < --from <= --to <= 45 and --step > 0, got {self.start}, "
                            f"{self.stop}, {self.step}")
        if not self.signs or any(s not in (1, -1) for s in self.signs):
            raise UserError(f"signs must be +1 and/or -1, got {self.signs}")

    def table(self) -> dict[str, Configuration]:
        """The configurations ``configs`` names, from the built-in ones and :attr:`custom`."""
        return configurations_named(self.configs, self.custom)


class _Value(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class TableIRow(_Value):
    """One configuration's row of Table I: the largest angle (deg) from which every repetition
    succeeded in each direction tried (``None``: not even the first; a direction not tried is
    not set), the smaller of the two, and the paper's figure."""

    positive: float | None = None
    negative: float | None = None
    largest_deg: float | None
    paper_deg: int | None
    in_paper: bool

    def tried(self, sign: str) -> bool:
        """Whether the direction ``sign`` (``positive`` or ``negative``) was swept."""
        return sign in self.model_fields_set


class SweepEpisode(_Value):
    """One episode of a sweep: what was run, on which worker, how it ended (the episode's
    ``metrics`` as ``cell run --json`` gives them) and the parameter sets each arm ran (its
    configuration's alone: the pool refuses an episode whose parameters changed)."""

    config: str
    angle_deg: float
    seed: int
    worker: str
    outcome: str
    reason: str
    metrics: EpisodeMetrics
    params: dict[str, list[ParamsApplied]]


class SweepResult(_Value):
    """A sweep (``cell sweep``): Table I per configuration, every episode, the sweep's angles
    (deg), whether joint friction was on, and its wall time (s)."""

    configs: dict[str, TableIRow]
    episodes: list[SweepEpisode]
    reps: int
    start_deg: float
    step_deg: float
    stop_deg: float
    friction: bool
    wall_s: float

    def to_json(self) -> dict[str, Any]:
        """The JSON-compatible dict ``cell sweep --json`` prints."""
        return self.model_dump(mode="json", exclude_unset=True)


@dataclass
class _Chain:
    """One configuration in one direction: the angle being tried and its results so far."""

    config: str
    sign: int
    angle: float
    #: seed -> result, at the current angle
    results: dict[int, EpisodeResult] = field(default_factory=dict)
    largest: float | None = None
    done: bool = False

    def at_most_left(self, cfg: SweepConfig) -> int:
        """At most how many of this chain's episodes are still to come: the rest of the current
        angle's repetitions (running ones included), then every angle up to ``cfg.stop``."""
        if self.done:
            return 0
        further, angle = 0, _next_angle(cfg, self.angle)
        while angle is not None:
            further, angle = further + 1, _next_angle(cfg, angle)
        return cfg.reps - len(self.results) + cfg.reps * further


def _next_angle(cfg: SweepConfig, angle: float) -> float | None:
    """The angle a chain tries after ``angle`` (``None``: past the sweep's limit)."""
    nxt = round(angle + cfg.step, 6)
    return nxt if nxt <= cfg.stop else None


def run_sweep(cfg: SweepConfig, progress: Progress | None = None,
              pool: EpisodePool | None = None) -> SweepResult:
    """Run the sweep on ``pool`` (default: one of ``cfg.workers`` local workers, or of
    ``cfg.scheduler``). Returns per configuration the largest angle per sign and overall, and
    every episode."""
    if pool is None:
        with EpisodePool(cfg.workers, cfg.scheduler,
                         worker_timeout_s=cfg.worker_timeout_s) as own:
            return run_sweep(cfg, progress=progress, pool=own)
    return run_sweeps([cfg], progress, pool)[0]


def run_sweeps(cfgs: Sequence[SweepConfig], progress: Progress | None,
               pool: EpisodePool) -> list[SweepResult]:
    """Run several sweeps on ``pool`` at once (the study's points): every chain of every sweep
    is in the pool's queue together, so no worker waits for one sweep's slowest episode while
    another sweep has work. Each result is the one :func:`run_sweep` gives for its config alone
    (each episode depends only on its request), in the order of ``cfgs``; each sweep's
    ``wall_s`` is the time until its last episode came back."""
    t0 = time.monotonic()
    chains = [{(c, s): _Chain(c, s, cfg.start) for c in cfg.configs for s in cfg.signs}
              for cfg in cfgs]
    episodes: list[list[SweepEpisode]] = [[] for _ in cfgs]
    walls = [0.0] * len(cfgs)
    owner: dict[int, tuple[int, _Chain]] = {}  # id(job) -> its sweep and chain
    tables = [cfg.table() for cfg in cfgs]

    def job(i: int, chain: _Chain, seed: int) -> Job:
        cfg = cfgs[i]
        j = Job(EpisodeRequest(chain.config, chain.sign * chain.angle, seed, cfg.axes,
                               cfg.scene, sensing_noise=True, gains=cfg.gains,
                               configuration=tables[i][chain.config]))
        owner[id(j)] = (i, chain)
        return j

    def on_result(job_done: Job, result: EpisodeResult, worker: str) -> list[Job]:
        i, chain = owner.pop(id(job_done))
        cfg, j = cfgs[i], job_done.request
        chain.results[j.seed] = result
        episodes[i].append(SweepEpisode(config=j.config, angle_deg=j.angle_deg, seed=j.seed,
                                        worker=worker, outcome=result.outcome,
                                        reason=result.reason, metrics=result.metrics,
                                        params=result.params))
        walls[i] = time.monotonic() - t0
        if len(chain.results) < cfg.reps:
            return []
        ok = all(r.outcome == "success" for r in chain.results.values())
        if ok:
            chain.largest = chain.angle
        nxt = _next_angle(cfg, chain.angle)
        if not ok or nxt is None:
            chain.done = True
            return []
        chain.angle, chain.results = nxt, {}
        return [job(i, chain, s) for s in range(cfg.reps)]

    if progress is not None:  # the ETA counts every chain's angles up to its limit
        progress.bound_by(lambda: sum(ch.at_most_left(cfgs[i]) for i, per in enumerate(chains)
                                      for ch in per.values()))
    pool.run([job(i, ch, s) for i, per in enumerate(chains) for ch in per.values()
              for s in range(cfgs[i].reps)], on_result, progress)
    return [_result(cfg, chains[i], episodes[i], walls[i]) for i, cfg in enumerate(cfgs)]


def _result(cfg: SweepConfig, chains: dict[tuple[str, int], _Chain],
            episodes: list[SweepEpisode], wall_s: float) -> SweepResult:
    episodes.sort(key=lambda e: (e.config, e.angle_deg, e.seed))
    table = {}
    for c in cfg.configs:
        per_sign = {("positive" if ch.sign > 0 else "negative"): ch.largest
                    for ch in chains.values() if ch.config == c}
        edges = list(per_sign.values())
        table[c] = TableIRow(
            **per_sign, largest_deg=None if any(e is None for e in edges) else min(edges),
            paper_deg=PAPER_TABLE_I.get(c), in_paper=c in PAPER_TABLE_I)
    return SweepResult(configs=table, episodes=episodes, reps=cfg.reps, start_deg=cfg.start,
                       step_deg=cfg.step, stop_deg=cfg.stop, friction=cfg.scene.friction.enabled,
                       wall_s=round(wall_s, 1))


def print_sweep(r: SweepResult) -> None:
    def fmt(v, tried=True):
        return "-" if not tried else "fails" if v is None else f"{v:g}"

    print(f"Table I: largest initial orientation error (deg) from which all {r.reps} "
          f"repetitions succeed (from {r.start_deg:g} in {r.step_deg:g} deg steps, up "
          f"to {r.stop_deg:g})")
    w = max(6, *(len(c) for c in r.configs))
    print(f"  {'config':{w}s} {'+':>6s} {'-':>6s} {'both':>6s} {'paper':>6s}")
    for c, row in r.configs.items():
        print(f"  {c:{w}s} {fmt(row.positive, row.tried('positive')):>6s} "
              f"{fmt(row.negative, row.tried('negative')):>6s} "
              f"{fmt(row.largest_deg):>6s} {fmt(row.paper_deg, row.in_paper):>6s}")
    print(f"  {len(r.episodes)} episodes in {r.wall_s:g} s")
