"""``cell sweep``: the convergence region of configurations, found the paper's way (Table I).

For each configuration and each sign of the initial orientation error, the error grows from
``start`` in ``step`` degrees until a repetition fails (or ``stop`` is passed); the largest
error from which every repetition succeeded is the region's edge in that direction (``None``
if the first already fails). Repetitions differ by the seeded noise of the initial pose
(seed = repetition). Episodes go to ``cell worker`` processes over Zenoh, one at a time each:
``jobs`` local workers start by default, and workers started elsewhere with the sweep's cell id
and endpoint join. Each episode depends only on its configuration, angle and seed, and every
repetition of an angle runs before the next angle is decided, so the same seeds give the same
table whatever the number of workers.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from ..protocol import (
    SWEEP_JOB,
    SWEEP_RESULT,
    BusConfig,
    SweepResult,
    free_loopback_endpoint,
    open_node,
)
from ..services.worker import axes_fields
from .configs import CONFIGS, PAPER_AXES, Axes

__all__ = ["SweepConfig", "run_sweep", "print_sweep", "PAPER_TABLE_I"]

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
    jobs: int = 2
    axes: Axes = PAPER_AXES
    friction: bool = True
    #: A job that has not come back after this long is given to another worker (s).
    job_timeout_s: float = 900.0

    def __post_init__(self) -> None:
        unknown = [c for c in self.configs if c not in CONFIGS]
        if unknown or not self.configs:
            raise ValueError(f"unknown configuration(s) {unknown}: from {', '.join(CONFIGS)}")
        if self.reps < 1 or self.jobs < 0:
            raise ValueError(f"--reps must be >= 1 and --jobs >= 0, got {self.reps}, {self.jobs}")
        if not (0 < self.start <= self.stop <= 45 and self.step > 0):
            raise ValueError(f"need 0 < --from <= --to <= 45 and --step > 0, got {self.start}, "
                             f"{self.stop}, {self.step}")
        if not self.signs or any(s not in (1, -1) for s in self.signs):
            raise ValueError(f"signs must be +1 and/or -1, got {self.signs}")


@dataclass
class _Chain:
    """One configuration in one direction: the angles tried so far."""

    config: str
    sign: int
    angle: float
    results: dict[int, dict] = field(default_factory=dict)  # seed -> result, current angle
    largest: float | None = None
    done: bool = False


def _outcome(r: SweepResult) -> str:
    return r.result.get("outcome", "error") if r.ok else "error"


def run_sweep(cfg: SweepConfig, bus: BusConfig | None = None, progress=None) -> dict:
    """Run the sweep; ``bus`` says where workers meet it (default: a free loopback port and a
    cell id of its own). Returns per configuration the largest angle per sign and overall, and
    every episode."""
    bus = bus or BusConfig(cell_id=f"sweep{int(time.time()) % 100000}", mode="router",
                           listen=(free_loopback_endpoint(),))
    endpoint = ",".join(bus.listen or bus.connect)
    node = open_node(bus, "sweep")
    lock = threading.Condition()
    results: list[SweepResult] = []
    alive: set[str] = set()

    def on_result(r: SweepResult) -> None:
        with lock:
            results.append(r)
            lock.notify_all()

    def on_alive(service: str, up: bool) -> None:
        if service.startswith("worker"):
            with lock:
                (alive.add if up else alive.discard)(service)
                lock.notify_all()

    node.subscribe(SWEEP_RESULT, on_result)
    node.watch_services(on_alive)
    jobs_pub = node.publisher(SWEEP_JOB)
    local = [subprocess.Popen([sys.executable, "-m", "compliant_cell.cli", "worker",
                               "--cell-id", bus.cell_id, "--connect", endpoint, "--listen", "",
                               "--mode", "client", "--name", f"worker-local-{i}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True) for i in range(cfg.jobs)]
    chains = [_Chain(c, s, cfg.start) for c in cfg.configs for s in cfg.signs]
    episodes: list[dict] = []
    pending: list[tuple[_Chain, int]] = [(ch, seed) for ch in chains for seed in range(cfg.reps)]
    running: dict[int, tuple[_Chain, int, str, float]] = {}  # job -> chain, seed, worker, since
    busy: set[str] = set()
    next_job, seen, t0 = 0, 0, time.monotonic()
    try:
        with lock:
            if not lock.wait_for(lambda: len(alive) >= max(1, cfg.jobs), timeout=120):
                raise RuntimeError(f"no sweep worker came up in 120 s (alive: {sorted(alive)})")
        while not all(ch.done for ch in chains):
            with lock:
                lock.wait(0.2)
                new, seen = results[seen:], len(results)
                idle = sorted(alive - busy)
            for r in new:
                if r.job not in running:
                    continue  # a job given again after a timeout, answered twice
                chain, seed, worker, _ = running.pop(r.job)
                busy.discard(worker)
                if not r.ok:
                    raise RuntimeError(f"{worker} could not run {chain.config} at "
                                       f"{chain.sign * chain.angle:g} deg seed {seed}: {r.error}")
                chain.results[seed] = r.result
                episodes.append({"config": chain.config, "angle_deg": chain.sign * chain.angle,
                                 "seed": seed, "worker": worker, "outcome": _outcome(r),
                                 "reason": r.result.get("reason"),
                                 "metrics": r.result.get("metrics")})
                if len(chain.results) == cfg.reps:  # every repetition of this angle is in
                    ok = all(x["outcome"] == "success" for x in chain.results.values())
                    if ok:
                        chain.largest = chain.angle
                    nxt = round(chain.angle + cfg.step, 6)
                    if ok and nxt <= cfg.stop:
                        chain.angle, chain.results = nxt, {}
                        pending += [(chain, s) for s in range(cfg.reps)]
                    else:
                        chain.done = True
            now = time.monotonic()
            for job, (chain, seed, worker, since) in list(running.items()):
                if worker not in alive or now - since > cfg.job_timeout_s:  # give it again
                    running.pop(job)
                    busy.discard(worker)
                    pending.insert(0, (chain, seed))
            idle = [w for w in idle if w not in busy]
            while pending and idle:
                chain, seed = pending.pop(0)
                worker = idle.pop(0)
                running[next_job] = (chain, seed, worker, now)
                busy.add(worker)
                jobs_pub.put(job=next_job, worker=worker, config=chain.config,
                             angle_deg=chain.sign * chain.angle, seed=seed,
                             axes=axes_fields(cfg.axes), friction=cfg.friction)
                next_job += 1
            if progress and new:
                progress(_bar(len(episodes), chains, cfg, time.monotonic() - t0))
    finally:
        node.close()
        for p in local:
            p.terminate()
        for p in local:
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
    episodes.sort(key=lambda e: (e["config"], e["angle_deg"], e["seed"]))
    table = {}
    for c in cfg.configs:
        per_sign = {("positive" if ch.sign > 0 else "negative"): ch.largest
                    for ch in chains if ch.config == c}
        edges = list(per_sign.values())
        table[c] = {**per_sign,
                    "largest_deg": None if any(e is None for e in edges) else min(edges),
                    "paper_deg": PAPER_TABLE_I.get(c)}
    return {"configs": table, "episodes": episodes, "reps": cfg.reps, "start_deg": cfg.start,
            "step_deg": cfg.step, "stop_deg": cfg.stop, "friction": cfg.friction,
            "wall_s": round(time.monotonic() - t0, 1)}


def _bar(done: int, chains: list[_Chain], cfg: SweepConfig, elapsed: float) -> str:
    open_chains = [f"{ch.config}{'+' if ch.sign > 0 else '-'}{ch.angle:g}" for ch in chains
                   if not ch.done]
    return (f"[sweep] {done} episodes in {elapsed:.0f} s; trying "
            f"{' '.join(open_chains) or 'nothing: done'}")


def print_sweep(r: dict) -> None:
    def fmt(v, tried=True):
        return "-" if not tried else "fails" if v is None else f"{v:g}"

    print(f"Table I: largest initial orientation error (deg) from which all {r['reps']} "
          f"repetitions succeed (from {r['start_deg']:g} in {r['step_deg']:g} deg steps, up "
          f"to {r['stop_deg']:g})")
    print(f"  {'config':6s} {'+':>6s} {'-':>6s} {'both':>6s} {'paper':>6s}")
    for c, row in r["configs"].items():
        print(f"  {c:6s} {fmt(row.get('positive'), 'positive' in row):>6s} "
              f"{fmt(row.get('negative'), 'negative' in row):>6s} "
              f"{fmt(row['largest_deg']):>6s} {fmt(row['paper_deg']):>6s}")
    print(f"  {len(r['episodes'])} episodes in {r['wall_s']:g} s")
