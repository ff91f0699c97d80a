"""``cell robustness``: the learner on many demonstrations: held-back seeds x initial errors, the
teacher varied, E at 8 deg with each pushed result."""

from __future__ import annotations

import argparse
import json
import sys

from .common import (
    add_engine_args,
    add_physics_args,
    angle_list,
    command,
    defaults,
    float_list_text,
    int_list,
    int_list_text,
    physics_from_args,
)


def add_parser(sub) -> argparse.ArgumentParser:
    return command(
        sub, "robustness", "the learner on many demonstrations: held-back seeds x initial "
        "errors, the teacher varied, E at 8 deg with each pushed result",
        "cell robustness                        20 seeds x 4/6/8 deg (~1 h on 2 cores)",
        "cell robustness --seeds 100-101 --angles 6 --no-out",
        "cell robustness --json > robustness.json",
        "cell robustness --scheduler tcp://10.0.0.1:8786   rows on a Dask cluster",
        flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.robustness import RobustnessConfig

    d = defaults(RobustnessConfig)
    parser.add_argument("--seeds", type=int_list, default=int_list_text(d.seeds),
                        help="seeds, e.g. 100-119 or 100,105")
    parser.add_argument("--angles", type=angle_list, default=float_list_text(d.angles),
                        help="initial errors (deg), comma-separated")
    add_engine_args(parser, d)
    add_physics_args(parser, "the E episodes (the demonstrations: the default cell's)")
    parser.add_argument("--default-teacher", action="store_true",
                        help="do not vary the teacher's speed and tremor")
    parser.add_argument("--out", default=d.out, help="directory for robustness.md/.csv/.json")
    parser.add_argument("--no-out", action="store_true", help="write nothing")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.robustness import RobustnessConfig, print_table, run_robustness

    scene, gains = physics_from_args(args)
    cfg = RobustnessConfig(seeds=args.seeds,
                           angles=args.angles,
                           vary_teacher=not args.default_teacher, workers=args.workers,
                           scheduler=args.scheduler, worker_timeout_s=args.worker_timeout,
                           out=None if args.no_out else args.out, scene=scene, gains=gains)
    summary = run_robustness(cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps(summary, default=str))
    else:
        print_table(summary)
    return 0
