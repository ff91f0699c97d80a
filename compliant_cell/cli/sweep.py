"""``cell sweep``: the convergence region of configurations (Table I)."""

from __future__ import annotations

import argparse
import json

from .common import (
    add_angle_range_args,
    add_engine_args,
    add_episode_args,
    command,
    config_list,
    defaults,
    episode_args,
    signs,
    signs_text,
)


def add_parser(sub) -> argparse.ArgumentParser:
    return command(
        sub, "sweep", "the convergence region of configurations (Table I)",
        "cell sweep --configs E --reps 5",
        "cell sweep --workers 2 --json > sweep.json",
        "cell sweep --configs B,E --from 4 --to 12 --step 4 --reps 1",
        "cell sweep --scheduler tcp://10.0.0.1:8786   on a running Dask cluster",
        "cell sweep --configs A,B,C,D,E --gains franka_ros_largest --joint-stiction 1",
        "cell sweep --configs-file examples/configurations.toml --configs E,E-tilted-slave",
        "cell sweep --master-coc wrist --master-rotation task --reps 1   the arm flags'",
        flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.sweep import SweepConfig

    d = defaults(SweepConfig)
    parser.add_argument("--configs", default=None,
                        help=f"comma-separated names, any case (default: {','.join(d.configs)}; "
                             "with the arm flags, their configuration)")
    add_angle_range_args(parser, d, "repetitions per angle, seeds 0..N-1")
    parser.add_argument("--signs", default=signs_text(d.signs),
                        help="directions of the error")
    add_engine_args(parser, d)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_episode_args(parser)


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.episode import settings, settings_line
    from ..experiments.pool import Progress
    from ..experiments.sweep import SweepConfig, print_sweep, run_sweep

    scene, gains, axes, custom, own = episode_args(args)
    names = config_list(args.configs, custom, defaults(SweepConfig).configs if own is None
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
