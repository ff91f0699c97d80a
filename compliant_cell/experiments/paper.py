"""``cell paper``: the paper's experiments end to end, what ``make run`` runs.

Records the scripted teacher's demonstration (6 deg, fused: the file over processes, bit for
bit), learns from it, and with the learned axes
runs the sweep of Table I, the motion metrics of Table II (B, D, E at 8 deg, and F, the paper's
future work, beside E), one trajectory per configuration, the friction question (C with the
joint friction on and off), Section III-A's analysis against the cell (``cell analysis``), the
sensitivity study (``cell study``) and the learner on the held-back seeds
(``cell robustness``); prints the tables beside the paper's and writes
``results/``: the tables as Markdown and CSV, the plots as PNG, the learned parameters,
every episode, one recorded episode per configuration at 8 deg (``episodes/<config>.rrd``, for
the Rerun viewer) and ``report.html``, the page that shows it all (:mod:`.report`). The sweep
is the paper's protocol (5 repetitions, 1 deg steps from 4 deg until a repetition fails, both
signs, A-F); the study's regions are its own protocol (one repetition, 2 deg steps from 4 deg
until one fails, up to 16, one sign).
Episodes run on Dask (:mod:`.pool`): local worker processes, or a running scheduler's workers.
"""

from __future__ import annotations

import csv
import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..control.presets import PAPER_CONFIGS
from ..learner.report import learn_file
from .analysis import (
    AnalysisConfig,
    AnalysisResult,
    analysis_jobs,
    analysis_result,
    print_analysis,
    write_analysis,
)
from .demo import DemoConfig, record_demo
from .episode import (
    METRIC_KEYS,
    EpisodeRequest,
    EpisodeResult,
    markdown_table,
    run_request,
    settings,
    settings_line,
)
from .pool import EpisodePool, Job, Progress
from .report import write_report
from .robustness import RobustnessConfig, run_robustness
from .study import StudyConfig, print_study, run_study, write_study
from .sweep import SweepConfig, SweepResult, print_sweep, run_sweep

__all__ = ["PaperConfig", "run_paper", "PAPER_TABLE_II"]

#: The paper's Table II at 8 deg: per configuration and arm, the joint distance (rad), the
#: link-weighted joint distance, the largest single-joint distance, and the duration (s).
PAPER_TABLE_II = {
    "B": {"master": (1.45, 1.18, 1.1), "slave": None, "duration_s": 26.5},
    "D": {"master": (0.64, 0.53, 0.47), "slave": (0.35, 0.23, 0.19), "duration_s": 13.0},
    "E": {"master": (0.41, 0.36, 0.32), "slave": (0.18, 0.15, 0.13), "duration_s": 5.0},
}
TABLE_II_KEYS = METRIC_KEYS[:3]


@dataclass(frozen=True)
class PaperConfig:
    out: str = "results"
    demo_seed: int = 0
    #: Table I's sweep (its ``axes`` are replaced by the learned ones): the paper's protocol, 5
    #: repetitions in 1 deg steps from 4 deg until one fails, both signs, every configuration.
    #: Its scene and gains are those of every episode after the demonstration (Table II, the
    #: trajectories, the friction question, the robustness's E) and the study's base point.
    sweep: SweepConfig = SweepConfig(configs=PAPER_CONFIGS, reps=5, step=1.0, stop=16.0)
    metric_reps: int = 5
    metric_configs: tuple[str, ...] = ("B", "D", "E", "F")
    metric_angle: float = 8.0
    friction_angles: tuple[float, ...] = (4.0, 8.0)
    #: The sensitivity study (``cell study``): each configuration's region (deg: one
    #: repetition, 2 deg steps from 4 until one fails, up to 16) at each value of what the paper
    #: does not fix; ``None`` skips it.
    study: StudyConfig | None = StudyConfig()
    #: The learner on the held-back seeds (``cell robustness``: 20 seeds x 4, 6, 8 deg, E with
    #: each pushed result), written to the same folder; ``None`` skips it.
    robustness: RobustnessConfig | None = RobustnessConfig(out=None)
    #: Section III-A's analysis against the cell (``cell analysis``: every case at 4-12 deg in 2
    #: deg steps, both signs, seed 0), its axes, scene and gains those of the sweep; ``None``
    #: skips it.
    analysis: AnalysisConfig | None = AnalysisConfig()
    #: One episode of each of these at ``metric_angle`` (seed 0, fused) recorded with the
    #: dashboard to ``episodes/<config>.rrd``, for the Rerun viewer (``rerun FILE``).
    record_configs: tuple[str, ...] = PAPER_CONFIGS


#: A few minutes' version for the test suite: the same steps, fewest episodes.
QUICK = PaperConfig(sweep=SweepConfig(configs=("E",), reps=1, step=4.0, stop=4.0, signs=(1,)),
                    metric_reps=1, friction_angles=(4.0,), study=None,
                    robustness=RobustnessConfig(seeds=(100,), angles=(6.0,), out=None),
                    analysis=AnalysisConfig(cases=("M-rot-wrist", "M-rot-tip"), angles=(4.0,),
                                            signs=(1,)),
                    record_configs=("E",))


def _mean_sd(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return (float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0) if len(a) else (
        float("nan"), float("nan"))


def table_ii(results: list[tuple[Job, EpisodeResult]], configs: tuple[str, ...]) -> dict:
    """Mean and standard deviation per configuration and arm over the successful episodes."""
    out = {}
    for c in configs:
        ok = [r for j, r in results if j.request.config == c and r.outcome == "success"]
        row = {"n": len(ok), "of": sum(1 for j, _ in results if j.request.config == c),
               "duration_s": _mean_sd([r.metrics.duration_s for r in ok])}
        for arm in ("master", "slave"):
            row[arm] = {k: _mean_sd([getattr(getattr(r.metrics, arm), k) for r in ok])
                        for k in TABLE_II_KEYS}
            # the largest force this arm's flange F/T measured in any of the successes
            row[arm]["peak_contact_force"] = max(
                (getattr(r.metrics, arm).peak_contact_force for r in ok), default=float("nan"))
        out[c] = row
    return out


def run_paper(cfg: PaperConfig, progress=print) -> dict:
    t0 = time.monotonic()
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    demo_path = out / "demo.arrows"
    progress(f"[paper] 1/5 demonstration (scripted teacher, 6 deg, seed {cfg.demo_seed}, fused) "
             f"-> {demo_path}")
    # fused, on the sweep path: the file over processes, bit for bit (tests/test_demo.py), and
    # the same whatever else loads the machine (over processes, a recorder that falls behind
    # the 1 kHz streams leaves gaps: 44 of 8,797 rows with two busy workers beside it)
    demo = record_demo(DemoConfig(out=str(demo_path), seed=cfg.demo_seed, fused=True),
                       progress=progress)
    if demo["interrupted"]:  # Ctrl-C during the demonstration stops the whole job
        raise KeyboardInterrupt
    progress("[paper] 2/5 learning")
    result = learn_file(str(demo_path))
    learned = result.to_json()
    (out / "learned.json").write_text(json.dumps(learned, indent=1))
    axes = result.axes()
    scene, gains = cfg.sweep.scene, cfg.sweep.gains
    with EpisodePool(cfg.sweep.workers, cfg.sweep.scheduler,
                     worker_timeout_s=cfg.sweep.worker_timeout_s) as pool:
        progress(f"[paper] 3/5 sweep (Table I) on {pool.workers} workers")
        bar = Progress("[paper] sweep")
        try:
            sweep = run_sweep(replace(cfg.sweep, axes=axes), progress=bar, pool=pool)
        finally:
            bar.close()
        progress(f"[paper] 4/5 motion metrics (Table II) at {cfg.metric_angle:g} deg and one "
                 f"trajectory per configuration")
        def job(config, angle, seed, trajectory=False, friction=True):
            switched = replace(scene, friction=replace(scene.friction, enabled=friction))
            return Job(EpisodeRequest(config, angle, seed, axes, switched, sensing_noise=True,
                                      gains=gains), trajectory)

        metric_jobs = [job(c, cfg.metric_angle, s, trajectory=s == 0)
                       for c in cfg.metric_configs for s in range(cfg.metric_reps)]
        others = [job(c, cfg.metric_angle, 0, trajectory=True) for c in cfg.sweep.configs
                  if c not in cfg.metric_configs]
        friction_jobs = [job("C", a, 0, friction=f) for a in cfg.friction_angles
                         for f in (True, False)]
        progress(f"[paper] 5/5 joint friction: C at {cfg.friction_angles} deg, on and off")
        analysis = None if cfg.analysis is None else replace(cfg.analysis, axes=axes,
                                                                 scene=scene, gains=gains)
        cases = [] if analysis is None else analysis_jobs(analysis)
        if analysis is not None:
            progress(f"[paper] and Section III-A's analysis: {len(analysis.cases)} cases at "
                     f"{len(analysis.errors())} initial errors")
        bar = Progress("[paper] metrics, trajectories, friction, analysis")
        t_run = time.monotonic()
        try:
            done = pool.run(metric_jobs + others + friction_jobs + cases, progress=bar)
        finally:
            bar.close()
        analysis_table = None if analysis is None else analysis_result(
            analysis, done, time.monotonic() - t_run)
        if analysis_table is not None:
            write_analysis(out, analysis_table)
        study = None
        if cfg.study is not None:
            progress("[paper] and the sensitivity study (cell study): regions against what the "
                     "paper does not fix")
            study = run_study(replace(cfg.study, base_scene=scene, base_gains=gains),
                              log=progress, pool=pool)
            write_study(out, study)
        robustness = None
        if cfg.robustness is not None:
            progress("[paper] and the learner's robustness (cell robustness): held-back seeds "
                     "of the teacher")
            robustness = run_robustness(replace(cfg.robustness, out=str(out), scene=scene,
                                                gains=gains), progress, pool)
        recordings = _record(cfg, out, job, pool, progress)
    metrics = [(j, r) for j, r in done if j in metric_jobs]
    trajectories = {j.request.config: r for j, r in done if j.trajectory}
    friction = [{"angle_deg": j.request.angle_deg, "friction": j.request.scene.friction.enabled,
                 "outcome": r.outcome,
                 "reason": r.reason} for j, r in done if j in friction_jobs]
    friction.sort(key=lambda f: (f["angle_deg"], not f["friction"]))
    t2 = table_ii(metrics, cfg.metric_configs)
    summary = {"demo": demo, "learned": {k: learned[k] for k in (
        "direction", "rotation_direction", "compliant_translation", "compliant_rotation",
        "speed_mps")}, "table_i": sweep.to_json()["configs"], "table_ii": t2, "friction": friction,
        "sweep": sweep, "settings": settings(scene, gains), "wall_s": None,
        "study": None if study is None else [{k: p[k] for k in ("parameter", "value",
                                                                 "regions", "orderings")}
                                             for p in study["points"]],
        "robustness": None if robustness is None else robustness["by_angle"],
        "analysis": None if analysis_table is None else analysis_table.to_json(),
        "metric_angle": cfg.metric_angle, "paper_table_ii": PAPER_TABLE_II,
        "recordings": recordings}
    summary["wall_s"] = round(time.monotonic() - t0, 1)
    _write(out, summary, trajectories, cfg)
    return summary


def record_episode(request: EpisodeRequest) -> tuple[str, bytes]:
    """Run ``request`` fused with the dashboard recording it (as ``cell run --record`` does),
    where this runs (a pool's worker); return its outcome and the recording's bytes (a worker
    may be another machine: the file is written where the results are)."""
    with tempfile.TemporaryDirectory(prefix="record") as work:
        path = Path(work) / f"{request.config}.rrd"
        r = run_request(request, fused=True, record=str(path))
        return r.outcome, path.read_bytes()


def _record(cfg: PaperConfig, out: Path, job: Callable[..., Job], pool: EpisodePool,
            progress: Callable[[str], object]) -> dict[str, dict]:
    """One episode of each of ``cfg.record_configs`` at the metric angle, recorded on the
    pool's workers (:func:`record_episode`); per configuration its file (under ``out``) and
    outcome."""
    folder = out / "episodes"
    folder.mkdir(exist_ok=True)
    progress(f"[paper] recording {', '.join(cfg.record_configs)} at {cfg.metric_angle:g} deg "
             f"-> {folder}/")
    recordings = {}
    requests = [job(c, cfg.metric_angle, 0).request for c in cfg.record_configs]
    for request, (outcome, data) in pool.map(record_episode, requests):
        path = folder / f"{request.config}.rrd"
        path.write_bytes(data)
        progress(f"[paper] recorded {request.config}: {outcome} -> {path}")
        recordings[request.config] = {"path": str(path), "outcome": outcome}
    return {c: recordings[c] for c in cfg.record_configs}


def _fmt(v) -> str:
    return "fails at the first angle" if v is None else f"{v:g}"


def _table_i_rows(summary: dict) -> list[list[str]]:
    rows = []
    for c, row in summary["table_i"].items():
        rows.append([c, _fmt(row.get("positive")) if "positive" in row else "-",
                     _fmt(row.get("negative")) if "negative" in row else "-",
                     _fmt(row["largest_deg"]), "-" if not row["in_paper"] else "fails at 4"
                     if row["paper_deg"] is None else f"{row['paper_deg']:g}"])
    return rows


def _table_ii_rows(summary: dict) -> list[list[str]]:
    rows = []
    for c, row in summary["table_ii"].items():
        paper = PAPER_TABLE_II.get(c, {})
        for arm in ("master", "slave"):
            cells = [c, arm, f"{row['n']}/{row['of']}"]
            for i, k in enumerate(TABLE_II_KEYS):
                m, sd = row[arm][k]
                ref = (paper.get(arm) or (None,) * 3)[i]
                cells.append(f"{m:.2f} ± {sd:.2f}" + (f" ({ref:g})" if ref is not None else ""))
            m, sd = row["duration_s"]
            ref = paper.get("duration_s")
            cells.append(f"{m:.1f} ± {sd:.1f}" + (f" ({ref:g})" if ref is not None else ""))
            cells.append(f"{row[arm]['peak_contact_force']:.1f}")
            rows.append(cells)
    return rows


TABLE_I_HEAD = ["config", "+ (deg)", "- (deg)", "both (deg)", "paper (deg)"]
TABLE_II_HEAD = ["config", "arm", "successes", "joint dist (rad)", "weighted joint dist",
                 "max joint dist (rad)", "duration (s)", "peak F/T (N)"]


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:]


def _write(out: Path, summary: dict, trajectories: dict, cfg: PaperConfig) -> None:
    t1, t2 = _table_i_rows(summary), _table_ii_rows(summary)
    sweep: SweepResult = summary["sweep"]
    (out / "table1.md").write_text(
        f"Table I: largest initial orientation error from which all {sweep.reps} "
        f"repetition(s) succeed ({sweep.start_deg:g} to {sweep.stop_deg:g} deg in "
        f"{sweep.step_deg:g} deg steps); the paper's in the last column. "
        f"{_sentence(settings_line(summary['settings']))}.\n\n"
        + markdown_table(TABLE_I_HEAD, t1))
    (out / "table2.md").write_text(
        f"Table II at {cfg.metric_angle:g} deg: mean ± standard deviation over the successful "
        f"of {cfg.metric_reps} repetitions; the paper's in brackets. "
        f"{_sentence(settings_line(summary['settings']))}.\n\n"
        + markdown_table(TABLE_II_HEAD, t2))
    for name, head, rows in (("table1.csv", TABLE_I_HEAD, t1), ("table2.csv", TABLE_II_HEAD, t2)):
        with open(out / name, "w", newline="") as f:
            csv.writer(f).writerows([head, *rows])
    (out / "friction.md").write_text(markdown_table(
        ["C at (deg)", "joint friction", "outcome", "reason"],
        [[f"{f['angle_deg']:g}", "on" if f["friction"] else "off", f["outcome"], f["reason"]]
         for f in summary["friction"]]))
    (out / "paper.json").write_text(json.dumps({**summary, "sweep": sweep.to_json()}, indent=1,
                                               default=str))
    _plots(out, summary, trajectories, cfg)
    write_report({**summary, "sweep": sweep.to_json()}, out)


def _plots(out: Path, summary: dict, trajectories: dict, cfg: PaperConfig) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = list(summary["table_i"])
    fig, ax = plt.subplots(figsize=(6, 3.5))
    x = np.arange(len(configs))
    for k, (key, label) in enumerate((("positive", "cell, +"), ("negative", "cell, -"),
                                      ("paper_deg", "paper"))):
        vals = [summary["table_i"][c].get(key) or 0 for c in configs]  # 0: fails / not there
        ax.bar(x + (k - 1) * 0.27, vals, 0.27, label=label)
    ax.set_xticks(x, configs)
    ax.set_ylabel("largest error that converges (deg)")
    ax.set_title("Convergence region (Table I); 0: fails at the first angle")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=120)
    plt.close(fig)

    t2 = summary["table_ii"]
    fig, axes = plt.subplots(1, len(TABLE_II_KEYS) + 1, figsize=(12, 3.5))
    for i, key in enumerate((*TABLE_II_KEYS, "duration_s")):
        ax = axes[i]
        for k, arm in enumerate(("master", "slave")):
            if key == "duration_s":
                if k:
                    continue
                m = [t2[c]["duration_s"][0] for c in t2]
                sd = [t2[c]["duration_s"][1] for c in t2]
            else:
                m = [t2[c][arm][key][0] for c in t2]
                sd = [t2[c][arm][key][1] for c in t2]
            ax.bar(np.arange(len(t2)) + k * 0.4, m, 0.4, yerr=sd, label=arm, capsize=3)
        ax.set_xticks(np.arange(len(t2)) + 0.2, list(t2))
        ax.set_title(key.replace("_", " "))
    axes[0].legend()
    fig.suptitle(f"Motion metrics at {cfg.metric_angle:g} deg (Table II), mean ± sd")
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for c in sorted(trajectories):
        traj = np.asarray(trajectories[c].trajectory or [[0, 0, 0, 0]])
        t = traj[:, 0] - traj[0, 0]
        for ax, col in zip(axes, (1, 2, 3), strict=True):
            ax.plot(t, traj[:, col], label=f"{c} ({trajectories[c].outcome})")
    for ax, label in zip(axes, ("insertion depth (mm)", "orientation error (deg)",
                                "contact force (N)"), strict=True):
        ax.set_ylabel(label)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"One episode per configuration at {cfg.metric_angle:g} deg (seed 0)")
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=120)
    plt.close(fig)


def print_paper(summary: dict, out: str) -> None:
    print_sweep(summary["sweep"])
    print("  " + settings_line(summary["settings"]))
    print()
    print("Table II: " + ", ".join(TABLE_II_HEAD[2:]) + " (paper in brackets)")
    for row in _table_ii_rows(summary):
        print("  " + " | ".join(row))
    print()
    print("Joint friction and C:")
    for f in summary["friction"]:
        print(f"  C at {f['angle_deg']:g} deg, friction {'on' if f['friction'] else 'off'}: "
              f"{f['outcome']} ({f['reason']})")
    print()
    if summary.get("study"):
        print_study({"points": summary["study"]})
        print()
    if summary.get("analysis"):
        print_analysis(AnalysisResult.model_validate(summary["analysis"]))
        print()
    if summary.get("robustness"):
        print(f"The learner on the held-back seeds ({out}/robustness.md):")
        for a, r in summary["robustness"].items():
            print(f"  at {a} deg: the paper's result in {r['meets_paper']} of {r['rows']}; "
                  f"pushed {r['pushed']}, E at 8 deg succeeded with {r['e_success']} of them")
        print()
    print(f"results in {out}/: table1.md/.csv, table2.md/.csv, friction.md, convergence.png, "
          f"metrics.png, trajectories.png, learned.json, demo.arrows, paper.json, "
          f"episodes/*.rrd, report.html (the page to open)"
          + (", study.md/.csv, study_*.png" if summary.get("study") else "")
          + (", analysis.md/.csv" if summary.get("analysis") else "")
          + (", robustness.md/.csv/.json" if summary.get("robustness") else ""))
    print(f"cell paper took {summary['wall_s']:.0f} s")
