"""Do Table I and Table II depend on the master's smooth start (``Gains.smooth_start``)?

    .venv/bin/python bench/smooth_start.py [--workers 2] [--reps 3]

Table I: a reduced sweep (A-F, one repetition, 4 to 12 deg in 4 deg steps, both signs), with
the paper's axes, once with eq. 2 at full speed from its first tick and once with the
jerk-limited ramp. Table II: B, D, E, F at 8 deg, ``--reps`` seeds with
sensing noise, the mean of each metric both ways and the relative difference. Prints both.
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace

from compliant_cell.control.gains import CELL_GAINS
from compliant_cell.experiments.episode import EpisodeRequest
from compliant_cell.experiments.pool import EpisodePool, Job
from compliant_cell.experiments.sweep import SweepConfig, run_sweep

METRICS = ("joint_distance", "weighted_joint_distance", "max_joint_distance",
           "peak_contact_force")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    ways = {"full speed": CELL_GAINS, "smooth start": replace(CELL_GAINS, smooth_start=True)}
    print("Table I (largest error with every repetition succeeding, deg: +/-)")
    for name, gains in ways.items():
        r = run_sweep(SweepConfig(configs=("A", "B", "C", "D", "E", "F"), reps=1, step=4.0,
                                  stop=12.0, workers=args.workers, gains=gains))
        edges = {c: (v.positive, v.negative) for c, v in r.configs.items()}
        print(f"  {name:12s} {edges}  ({r.wall_s} s)", flush=True)
        outcomes = [(e.config, e.angle_deg, e.outcome, e.metrics.duration_s)
                    for e in r.episodes]
        print(f"  {'':12s} {outcomes}", flush=True)
    print(f"Table II (8 deg, {args.reps} seeds, sensing noise; means)")
    with EpisodePool(args.workers) as pool:
        means = {}
        for name, gains in ways.items():
            jobs = [Job(EpisodeRequest(c, 8.0, s, sensing_noise=True, gains=gains))
                    for c in ("B", "D", "E", "F") for s in range(args.reps)]
            results = pool.run(jobs)
            for job, res in results:
                key = (name, job.request.config)
                m = res.metrics
                row = means.setdefault(key, {"outcomes": [], "duration_s": []})
                row["outcomes"].append(res.outcome)
                row["duration_s"].append(m.duration_s)
                for arm in ("master", "slave"):
                    for k in METRICS:
                        row.setdefault(f"{arm} {k}", []).append(getattr(getattr(m, arm), k))
    for c in ("B", "D", "E", "F"):
        a, b = means[("full speed", c)], means[("smooth start", c)]
        print(f"  {c}: outcomes {a['outcomes']} / {b['outcomes']}")
        for k in a:
            if k == "outcomes":
                continue
            x, y = statistics.mean(a[k]), statistics.mean(b[k])
            print(f"    {k:34s} {x:9.4f} {y:9.4f}  {100 * (y - x) / x:+6.2f} %")


if __name__ == "__main__":
    main()
