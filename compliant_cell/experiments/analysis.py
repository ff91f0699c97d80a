"""``cell analysis``: the paper's Section III-A analysis held against the cell.

The paper's mechanics (Section III-A-1, Fig. 3, and the two statements of III-A-2) predicts
from kinematics alone, with no friction in it, whether the alignment completes for the cases
:data:`~compliant_cell.control.presets.ANALYSIS_CASES`: one arm compliant in rotation only
(the other stiff) about its wrist or its tooltip, both in rotation only about the wrist, both in
translation only. Each case is a configuration of the table with its prediction as data
(``aligns`` or ``jams``). This runs every case at each angle and sign of the initial orientation
error, one repetition (seed 0, with the sensing noise a sweep's episodes have), on the sweep
path on Dask workers (:mod:`.pool`), and sets the cell's outcome beside the prediction: they
agree when the outcome is ``success`` and the prediction ``aligns``, or the outcome is any other
(jam, rotation failure, timeout) and the prediction ``jams``. Every disagreement keeps the
outcome's reason.

Writes ``analysis.md`` (the table, the disagreements with their reasons, the cases) and
``analysis.csv`` (one row per case, angle and sign) to the output folder.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from ..control.gains import CELL_GAINS, Gains
from ..control.presets import (
    ANALYSIS_ANGLES,
    ANALYSIS_CASES,
    PAPER_AXES,
    Axes,
    Configuration,
    configurations_named,
)
from ..protocol.errors import UserError
from ..sim_cell.scene import SceneOptions
from .episode import EpisodeRequest, EpisodeResult, markdown_table, settings, settings_line
from .pool import WORKER_TIMEOUT_S, EpisodePool, Job, Progress

__all__ = ["AnalysisConfig", "AnalysisCell", "AnalysisRow", "AnalysisResult", "agrees",
           "analysis_jobs", "analysis_result", "run_analysis", "write_analysis",
           "print_analysis", "ANGLES"]

#: The angles of the analysis (deg, each in both directions).
ANGLES = ANALYSIS_ANGLES


@dataclass(frozen=True)
class AnalysisConfig:
    #: The cases, by name: configurations with a prediction (the built-in ones or ``custom``).
    cases: tuple[str, ...] = ANALYSIS_CASES
    #: Sizes of the initial error (deg, > 0); each is run with every sign of ``signs``.
    angles: tuple[float, ...] = ANGLES
    signs: tuple[int, ...] = (1, -1)
    seed: int = 0
    #: Local worker processes (one thread each), when no ``scheduler`` is given.
    workers: int = 2
    scheduler: str | None = None
    worker_timeout_s: float = WORKER_TIMEOUT_S
    axes: Axes = PAPER_AXES
    scene: SceneOptions = field(default_factory=SceneOptions)
    gains: Gains = CELL_GAINS
    #: Configurations of one's own that ``cases`` may name (see ``SweepConfig.custom``).
    custom: tuple[Configuration, ...] = ()

    def __post_init__(self) -> None:
        without = [n for n, c in self.table().items() if c.prediction is None]
        if without:
            raise UserError(f"configuration(s) {without} have no prediction to hold the cell "
                            f"against (a file's prediction = \"aligns\" or \"jams\", or "
                            f"--prediction)")
        if not self.angles or any(not 0 < a <= 45 for a in self.angles):
            raise UserError(f"the analysis's angles are sizes of the error, > 0 and <= 45 deg "
                            f"(the directions are the signs), got {self.angles}")
        if not self.signs or any(s not in (1, -1) for s in self.signs):
            raise UserError(f"signs must be +1 and/or -1, got {self.signs}")
        if self.workers < 1 and self.scheduler is None:
            raise UserError(f"--workers must be >= 1, got {self.workers}")

    def table(self) -> dict[str, Configuration]:
        """The cases' configurations, by name, in order."""
        return configurations_named(self.cases, self.custom)

    def errors(self) -> list[float]:
        """The signed initial errors (deg) each case runs at, in the table's column order."""
        return [sign * a for a in self.angles for sign in self.signs]


def agrees(prediction: str, outcome: str) -> bool:
    """Whether an episode's ``outcome`` is what ``prediction`` says: ``aligns`` is a success,
    ``jams`` anything else."""
    return (outcome == "success") == (prediction == "aligns")


class _Value(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class AnalysisCell(_Value):
    """One case at one signed initial error (deg): the cell's outcome and its reason, the
    movement's duration (s), and whether the outcome agrees with the case's prediction."""

    angle_deg: float
    outcome: str
    agrees: bool
    reason: str
    duration_s: float


class AnalysisRow(_Value):
    """One case: what it is, where in the paper, the paper's prediction, and the cell's
    outcome at every signed error (in :meth:`AnalysisConfig.errors`' order)."""

    case: str
    description: str
    source: str | None
    prediction: str
    cells: list[AnalysisCell]


class AnalysisResult(_Value):
    """The analysis table (``cell analysis``): every case's row, the signed errors run (deg),
    the seed, the settings (``episode.settings``), whether the axes were learned, how many
    episodes agree of how many, and the wall time (s)."""

    rows: list[AnalysisRow]
    errors_deg: list[float]
    seed: int
    settings: dict[str, Any]
    learned_axes: bool
    agree: int
    episodes: int
    wall_s: float

    def to_json(self) -> dict[str, Any]:
        """The JSON-compatible dict ``cell analysis --json`` prints and paper.json keeps."""
        return self.model_dump(mode="json")

    def disagreements(self) -> list[tuple[AnalysisRow, AnalysisCell]]:
        """Every (case, cell) whose outcome is not the prediction's, row by row."""
        return [(row, c) for row in self.rows for c in row.cells if not c.agrees]


def analysis_jobs(cfg: AnalysisConfig) -> list[Job]:
    """One episode per case and signed error, each request carrying its configuration."""
    return [Job(EpisodeRequest(name, error, cfg.seed, cfg.axes, cfg.scene, sensing_noise=True,
                               gains=cfg.gains, configuration=config))
            for name, config in cfg.table().items() for error in cfg.errors()]


def analysis_result(cfg: AnalysisConfig, done: Iterable[tuple[Job, EpisodeResult]],
                    wall_s: float) -> AnalysisResult:
    """The table of ``cfg`` from its episodes' results (``done`` may hold others' too: a pool
    run shared with other work); ``KeyError`` if one of its episodes is missing."""
    wanted = set(analysis_jobs(cfg))
    by = {(j.request.config, j.request.angle_deg): r for j, r in done if j in wanted}
    rows = []
    for name, config in cfg.table().items():
        cells = []
        for error in cfg.errors():
            r = by[(name, error)]
            cells.append(AnalysisCell(angle_deg=error, outcome=r.outcome,
                                      agrees=agrees(config.prediction, r.outcome),
                                      reason=r.reason, duration_s=r.metrics.duration_s))
        rows.append(AnalysisRow(case=name, description=config.description,
                                source=config.source, prediction=config.prediction,
                                cells=cells))
    n = sum(len(row.cells) for row in rows)
    return AnalysisResult(rows=rows, errors_deg=cfg.errors(), seed=cfg.seed,
                          settings=settings(cfg.scene, cfg.gains),
                          learned_axes=cfg.axes != PAPER_AXES,
                          agree=sum(c.agrees for row in rows for c in row.cells), episodes=n,
                          wall_s=round(wall_s, 1))


def run_analysis(cfg: AnalysisConfig, progress: Progress | None = None,
                 pool: EpisodePool | None = None) -> AnalysisResult:
    """Run every case at every signed error on ``pool`` (default: one of ``cfg.workers``
    local workers, or of ``cfg.scheduler``) and return the table."""
    if pool is None:
        with EpisodePool(cfg.workers, cfg.scheduler,
                         worker_timeout_s=cfg.worker_timeout_s) as own:
            return run_analysis(cfg, progress, own)
    t0 = time.monotonic()
    done = pool.run(analysis_jobs(cfg), progress=progress)
    return analysis_result(cfg, done, time.monotonic() - t0)


def _error(deg: float) -> str:
    return f"{deg:+g}"


def _mark(cell: AnalysisCell) -> str:
    return f"{cell.outcome} {'✓' if cell.agrees else '✗'}"


def _head(r: AnalysisResult) -> list[str]:
    return ["case", "source", "prediction", *(f"{_error(e)}°" for e in r.errors_deg)]


def _rows(r: AnalysisResult) -> list[list[str]]:
    return [[row.case, row.source or "-", row.prediction, *(_mark(c) for c in row.cells)]
            for row in r.rows]


def _about(r: AnalysisResult) -> str:
    axes = "the learned axes" if r.learned_axes else "the paper's axes"
    return (f"Section III-A's analysis against the cell: each case's outcome at each initial "
            f"error (deg), one repetition (seed {r.seed}, sensing noise), {axes}; ✓ agrees with "
            f"the paper's prediction (aligns: success; jams: any other outcome), ✗ does not. "
            f"{r.agree} of {r.episodes} agree; {settings_line(r.settings)}.")


def _disagreement(row: AnalysisRow, c: AnalysisCell) -> str:
    return (f"{row.case} at {_error(c.angle_deg)}° (predicted {row.prediction}): {c.outcome} "
            f"after {c.duration_s:.1f} s: {c.reason}")


def write_analysis(out: Path, r: AnalysisResult) -> None:
    """``analysis.md`` and ``analysis.csv`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    wrong = [f"- {_disagreement(row, c)}" for row, c in r.disagreements()] or ["- none"]
    own = "a configuration of one's own"
    cases = [f"- {row.case} ({row.source or own}, predicted {row.prediction}): "
             f"{row.description}" for row in r.rows]
    (out / "analysis.md").write_text(
        _about(r) + "\n\n" + markdown_table(_head(r), _rows(r))
        + "\nDisagreements, with the outcome's reason:\n\n" + "\n".join(wrong)
        + "\n\nThe cases:\n\n" + "\n".join(cases) + "\n")
    with open(out / "analysis.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", "source", "prediction", "angle_deg", "outcome", "agrees",
                    "duration_s", "reason"])
        for row in r.rows:
            for c in row.cells:
                w.writerow([row.case, row.source or "", row.prediction, f"{c.angle_deg:g}",
                            c.outcome, "yes" if c.agrees else "no", f"{c.duration_s:.3f}",
                            c.reason])


def print_analysis(r: AnalysisResult) -> None:
    head, rows = _head(r), _rows(r)
    widths = [max(len(x) for x in col) for col in zip(head, *rows, strict=True)]
    print(_about(r))
    for line in (head, *rows):
        print("  " + "  ".join(x.ljust(w) for x, w in zip(line, widths, strict=True)).rstrip())
    wrong = r.disagreements()
    if wrong:
        print("  disagreements, with the outcome's reason:")
        for row, c in wrong:
            print(f"    {_disagreement(row, c)}")
    print(f"  {r.episodes} episodes in {r.wall_s:g} s")
