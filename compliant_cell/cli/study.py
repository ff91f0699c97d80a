"""``cell study``: the convergence regions against what the paper does not fix."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .common import (
    add_angle_range_args,
    add_configuration_args,
    add_engine_args,
    add_physics_args,
    command,
    config_list,
    configurations_from_args,
    defaults,
    physics_from_args,
)


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "study", "the convergence regions against what the paper does not fix",
                   "cell study --out results", "cell study --parameters joint_stiction "
                   "--reps 1 --step 2", "cell study --parameters contact_friction,stiffness "
                   "--configs A,B,C,D,E --json > study.json",
                   "cell study --gains cell_4n_push --parameters joint_stiction   "
                   "around a 4 N push",
                   "cell study --configs-file examples/configurations.toml --configs "
                   "A,B,C,D,E,E-tilted-slave --parameters joint_stiction",
                   flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.study import StudyConfig

    d = defaults(StudyConfig)
    parser.add_argument("--parameters", default=None,
                        help=f"comma-separated, from: {', '.join(d.parameters)} (default: all)")
    parser.add_argument("--configs", default=None,
                        help=f"comma-separated names, any case, A-E among them (default: "
                             f"{','.join(d.configs)}; with the arm flags, and their "
                             "configuration)")
    add_angle_range_args(parser, d, "repetitions per angle")
    add_engine_args(parser, d)
    parser.add_argument("--out", default="results", help="directory for study.md/.csv/.json")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_physics_args(parser, "the base point each parameter varies around")
    add_configuration_args(parser)


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.episode import settings_line
    from ..experiments.study import PARAMETERS, StudyConfig, print_study, run_study, write_study

    names = tuple(PARAMETERS) if args.parameters is None else tuple(
        x.strip() for x in args.parameters.split(",") if x.strip())
    scene, gains = physics_from_args(args)
    custom, own = configurations_from_args(args)
    configs = config_list(args.configs, custom, (*defaults(StudyConfig).configs,
                                                 *((own.name,) if own is not None else ())))
    cfg = StudyConfig(parameters=names, configs=configs, reps=args.reps,
                      start=args.start, step=args.step, stop=args.stop, workers=args.workers,
                      scheduler=args.scheduler, worker_timeout_s=args.worker_timeout,
                      base_scene=scene, base_gains=gains, custom=custom)
    result = run_study(cfg, log=lambda m: print(m, file=sys.stderr, flush=True))
    write_study(Path(args.out), result)
    if args.json:
        print(json.dumps(result, default=str))
    else:
        print_study(result)
        print(f"  around the base point, {settings_line(result['config']['base'])}")
    return 0
