"""``cell robustness``: does the learner give the paper's parameters from any one demonstration?

For each seed and initial error, the scripted teacher (its hand speed and tremor drawn from
:data:`~compliant_cell.teleop.sources.TEACHER_RANGES` with the seed: one person per seed, the
same at every angle) demonstrates the insertion, the learner learns from it (F/T wrench), and
when it would push the result (no warning: :attr:`~compliant_cell.learner.method.Learned.warnings`)
configuration E runs at 8 deg with those parameters. Per row: the angle of ``v_d`` from tool z,
of each compliant translation axis from x and rotation axis from y, the rotation decision,
whether the result is the paper's (the criterion: v_d within 3 deg of z, exactly one
translation axis within 10 deg of x, one rotation axis within 10 deg of y, no desired
rotation), and E's outcome. Demonstrations and episodes run fused, on the sweep path (the
sim's and both controllers' cores in one thread; a fused demonstration equals the one over
processes tick for tick), one row per
task on the sweeps' engine (:class:`~.pool.EpisodePool`: local Dask workers, or a scheduler's).

The held-back seeds are 100-119, never used while the method was developed (on other seeds of
the scripted teacher): a test of the method on demonstrations it was not tuned on.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..control.gains import CELL_GAINS, Gains
from ..learner.method import Learned, LearnError
from ..learner.report import learn_file
from ..protocol.errors import UserError
from ..sim_cell.scene import SceneOptions
from ..teleop.sources import TEACHER_RANGES, TeacherModel
from .demo import DemoConfig, record_demo
from .episode import EpisodeRequest, run_request
from .pool import WORKER_TIMEOUT_S, EpisodePool

__all__ = ["RobustnessConfig", "run_robustness", "teacher_for", "meets_paper", "print_table",
           "HELD_BACK", "QUICK"]

#: The seeds never used while the method was developed.
HELD_BACK = tuple(range(100, 120))


@dataclass(frozen=True)
class RobustnessConfig:
    seeds: tuple[int, ...] = HELD_BACK
    #: In the order run: 6 deg first (the demonstration the paper and `cell paper` use).
    angles: tuple[float, ...] = (6.0, 4.0, 8.0)
    #: E is run at this initial error with each pushed result (deg).
    e_angle: float = 8.0
    #: Draw the teacher's speed and tremor from their ranges (False: the defaults).
    vary_teacher: bool = True
    #: Local Dask worker processes (ignored with ``scheduler``).
    workers: int = 2
    #: A running Dask scheduler's address instead of local workers.
    scheduler: str | None = None
    #: How long that scheduler may have no worker before the run gives up (s).
    worker_timeout_s: float = WORKER_TIMEOUT_S
    out: str | None = "results"
    #: The scene and the controllers' settings of the E episodes (the demonstrations are the
    #: teacher's, recorded in the default cell).
    scene: SceneOptions = field(default_factory=SceneOptions)
    gains: Gains = CELL_GAINS

    def __post_init__(self) -> None:
        if not self.seeds or not self.angles:
            raise UserError("need at least one seed and one angle")
        if self.workers < 1:
            raise UserError(f"workers must be >= 1, got {self.workers}")


#: A few rows for the test suite.
QUICK = RobustnessConfig(seeds=(100, 101), angles=(6.0,), out=None)


def teacher_for(seed: int, vary: bool = True):
    """The scripted teacher of ``seed``: speed and tremor drawn uniformly from their ranges
    with a generator of its own (not the one the teacher's motions use)."""
    if not vary:
        return TeacherModel()
    rng = np.random.default_rng([seed, 13])
    return TeacherModel(**{k: float(rng.uniform(*TEACHER_RANGES[k]))
                           for k in ("speed", "tremor_m", "tremor_hz")})


def _angle(v, axis: int) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(v[axis]))))))


def meets_paper(r: Learned) -> bool:
    """The paper's result, as the learner should find it: no desired rotation, ``v_d`` within
    3 deg of tool +z, one compliant translation within 10 deg of tool x and one compliant
    rotation within 10 deg of tool y."""
    t, q = r.compliant_translation, r.compliant_rotation
    return (r.rotation_direction is None and r.direction[2] > 0
            and _angle(r.direction, 2) < 3.0
            and len(t) == 1 and _angle(t[0], 0) < 10.0
            and len(q) == 1 and _angle(q[0], 1) < 10.0)


@dataclass(frozen=True)
class Row:
    """One row's work: a task for the engine."""

    seed: int
    angle_deg: float
    e_angle: float
    vary_teacher: bool
    scene: SceneOptions
    gains: Gains


def one_row(task: Row) -> dict:
    """Demonstrate, learn, and run E with the result if the learner would push it (this runs in
    a worker; the demonstration goes to a temporary file of the worker's machine)."""
    with tempfile.TemporaryDirectory(prefix="robustness") as work:
        return _row(task, work)


def _row(task: Row, workdir: str) -> dict:
    seed, angle = task.seed, task.angle_deg
    teacher = teacher_for(seed, task.vary_teacher)
    path = str(Path(workdir) / f"demo_s{seed}_a{angle:g}.arrows")
    demo = record_demo(DemoConfig(out=path, seed=seed, angle_deg=angle, fused=True,
                                  teacher=teacher), progress=lambda _: None)
    row = {"seed": seed, "angle_deg": angle, "speed_mm_s": teacher.speed * 1000,
           "tremor_mm": teacher.tremor_m * 1000, "tremor_hz": teacher.tremor_hz,
           "demo": demo["ended"], "demo_outcome": demo["outcome"]}
    try:
        learned = learn_file(path)
        r = learned.learned
    except LearnError as err:  # the message without the demonstration's path (a temporary)
        why = str(err).removeprefix(f"{path}: ")
        return {**row, "learned": False, "warnings": [why], "pushed": False,
                "meets_paper": False, "e": None}
    row.update(learned=True, vd_deg=_angle(r.direction, 2),
               translation_deg=[_angle(a, 0) for a in r.compliant_translation],
               rotation_deg=[_angle(a, 1) for a in r.compliant_rotation],
               desired_rotation=r.rotation_direction is not None,
               warnings=r.warnings, pushed=not r.warnings, meets_paper=meets_paper(r),
               uncertainty=r.uncertainty, speed_learned_mm_s=r.speed_mps * 1000)
    row["e"] = None
    if row["pushed"]:
        res = run_request(EpisodeRequest("E", task.e_angle, seed, learned.axes(), task.scene,
                                         gains=task.gains),
                          fused=True, cell_id=f"rob{os.getpid()}").counted()
        row["e"] = {"outcome": res.outcome, "reason": res.reason,
                    "duration_s": res.metrics.duration_s, "depth_mm": res.final.depth_mm}
    return row


def run_robustness(cfg: RobustnessConfig, progress=print, pool=None) -> dict:
    """Every row on the engine (``pool``, default: one of ``cfg.workers`` local workers or of
    ``cfg.scheduler``), each printed (``progress``) and written to ``cfg.out`` as it
    finishes: an interrupted study keeps what it did."""
    if pool is None:
        with EpisodePool(cfg.workers, cfg.scheduler,
                         worker_timeout_s=cfg.worker_timeout_s) as own:
            return run_robustness(cfg, progress, own)
    t0 = time.monotonic()
    tasks = [Row(s, a, cfg.e_angle, cfg.vary_teacher, cfg.scene, cfg.gains)
             for a in cfg.angles for s in cfg.seeds]
    rows: list[dict] = []
    progress(f"[robustness] {len(tasks)} demonstrations ({len(cfg.seeds)} seeds x "
             f"{', '.join(f'{a:g}' for a in cfg.angles)} deg), each learned from and, when "
             f"pushed, configuration E at {cfg.e_angle:g} deg; {pool.workers} workers")
    for _, row in pool.map(one_row, tasks):
        rows.append(row)
        progress(f"[robustness] {len(rows)}/{len(tasks)} ({time.monotonic() - t0:.0f} s)"
                 f" {_line(row)}")
        if cfg.out:  # what is done so far, should the study be stopped
            _write(Path(cfg.out), _summarise(rows, cfg, t0, len(tasks)))
    return _summarise(rows, cfg, t0, len(tasks))


def _summarise(rows: list[dict], cfg: RobustnessConfig, t0: float, planned: int) -> dict:
    rows = sorted(rows, key=lambda r: (r["angle_deg"], r["seed"]))
    summary = {"rows": rows, "by_angle": {}, "wall_s": round(time.monotonic() - t0, 1),
               "complete": len(rows) == planned, "planned": planned, "config": asdict(cfg)}
    for a in sorted(cfg.angles):
        at = [r for r in rows if r["angle_deg"] == a]
        pushed = [r for r in at if r["pushed"]]
        summary["by_angle"][f"{a:g}"] = {
            "rows": len(at), "meets_paper": sum(r["meets_paper"] for r in at),
            "pushed": len(pushed),
            "e_success": sum(1 for r in pushed if r["e"] and r["e"]["outcome"] == "success")}
    return summary


def _fmt_list(values) -> str:
    return ", ".join(f"{v:.1f}" for v in values) or "none"


def _line(r: dict) -> str:
    if not r["learned"]:
        return f"seed {r['seed']} at {r['angle_deg']:g} deg: not learned ({r['warnings'][0]})"
    e = r["e"]
    return (f"seed {r['seed']} at {r['angle_deg']:g} deg: v_d {r['vd_deg']:.2f}, translation "
            f"{_fmt_list(r['translation_deg'])}, rotation {_fmt_list(r['rotation_deg'])}"
            f"{', desired rotation' if r['desired_rotation'] else ''}; "
            f"{'paper' if r['meets_paper'] else 'NOT the paper'}; "
            + (f"E {e['outcome']} {e['duration_s']:.1f} s" if e else
               "not pushed: " + "; ".join(r["warnings"])))


HEADER = ["seed", "initial error (deg)", "teacher speed (mm/s)", "tremor (mm)",
          "v_d from tool z (deg)", "translation axes from x (deg)", "rotation axes from y (deg)",
          "desired rotation", "paper's result", "pushed", "E at 8 deg"]


def _cells(r: dict) -> list[str]:
    e = r.get("e")
    head = [str(r["seed"]), f"{r['angle_deg']:g}", f"{r['speed_mm_s']:.1f}",
            f"{r['tremor_mm']:.3f}"]
    if not r["learned"]:
        return head + ["-", "-", "-", "-", "no", "no: " + r["warnings"][0][:60], "-"]
    return head + [f"{r['vd_deg']:.2f}", _fmt_list(r["translation_deg"]),
                   _fmt_list(r["rotation_deg"]), "yes" if r["desired_rotation"] else "none",
                   "yes" if r["meets_paper"] else "no",
                   "yes" if r["pushed"] else "no: " + "; ".join(r["warnings"]),
                   f"{e['outcome']}, {e['duration_s']:.1f} s" if e else "-"]


def print_table(summary: dict, out=None) -> None:
    import sys

    out = out or sys.stdout
    print("| " + " | ".join(HEADER) + " |", file=out)
    print("|" + "---|" * len(HEADER), file=out)
    for r in summary["rows"]:
        print("| " + " | ".join(_cells(r)) + " |", file=out)
    for a, s in summary["by_angle"].items():
        print(f"at {a} deg: the paper's result in {s['meets_paper']} of {s['rows']}; pushed "
              f"{s['pushed']}, E at 8 deg succeeded with {s['e_success']} of them", file=out)
    print(f"wall time {summary['wall_s']} s"
          + ("" if summary["complete"] else f" (partial: {len(summary['rows'])} of "
                                              f"{summary['planned']} rows)"), file=out)


def _write(out: Path, summary: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(summary, indent=1, default=str))
    with open(out / "robustness.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        w.writerows(_cells(r) for r in summary["rows"])
    with open(out / "robustness.md", "w") as f:
        print_table(summary, out=f)
