"""``cell sweep``: the convergence region of configurations (Table I)."""

from __future__ import annotations

import argparse
import json

from .common import (
    add_engine_args,
    add_episode_args,
    config_list,
    episode_args,
    positive_float,
    positive_int,
    signs,
)


def add_parser(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser(
        "sweep", help="the convergence region of configurations (Table I)",
        epilog="examples:\n  cell sweep --configs E --reps 5\n"
               "  cell sweep --workers 2 --json > sweep.json\n"
               "  cell sweep --configs B,E --from 4 --to 12 --step 4 --reps 1\n"
               "  cell sweep --scheduler tcp://10.0.0.1:8786   on a running Dask cluster\n"
               "  cell sweep --configs A,B,C,D,E --gains franka_ros_largest --joint-stiction 1\n"
               "  cell sweep --configs-file examples/configurations.toml "
               "--configs E,E-tilted-slave\n"
               "  cell sweep --master-coc wrist --master-rotation task --reps 1   the arm flags'",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--configs", default=None,
                        help="comma-separated names, any case (default: A,B,C,D,E; with the arm "
                             "flags, their configuration)")
    parser.add_argument("--reps", type=positive_int, default=5,
                        help="repetitions per angle, seeds 0..N-1 (default: %(default)s)")
    parser.add_argument("--from", dest="start", type=positive_float, default=4.0,
                        help="first angle, deg (default: %(default)s)")
    parser.add_argument("--step", type=positive_float, default=1.0,
                        help="deg (default: %(default)s)")
    parser.add_argument("--to", dest="stop", type=positive_float, default=16.0,
                        help="largest angle tried, deg (default: %(default)s)")
    parser.add_argument("--signs", default="+,-", help="directions of the error (default: +,-)")
    add_engine_args(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_episode_args(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.episode import settings, settings_line
    from ..experiments.pool import Progress
    from ..experiments.sweep import SweepConfig, print_sweep, run_sweep

    scene, gains, axes, custom, own = episode_args(args)
    names = config_list(args.configs, custom, ("A", "B", "C", "D", "E") if own is None
                        else (own.name,))
    cfg = SweepConfig(configs=names, reps=args.reps, start=args.start, step=args.step,
                      stop=args.stop, signs=signs(args.signs), workers=args.workers,
                      scheduler=args.scheduler, worker_timeout_s=args.worker_timeout,
                      axes=axes, scene=scene, gains=gains, custom=custom)
    bar = Progress("[sweep]")
    try:
        result = run_sweep(cfg, progress=bar)
    finally:
        bar.close()
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print_sweep(result)
        print("  " + settings_line(settings(scene, gains)))
    return 0
