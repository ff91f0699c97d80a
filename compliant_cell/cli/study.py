"""``cell study``: the convergence regions against what the paper does not fix."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .common import (
    add_configuration_args,
    add_engine_args,
    add_physics_args,
    command,
    config_list,
    configurations_from_args,
    physics_from_args,
    positive_float,
    positive_int,
)


def add_parser(sub) -> argparse.ArgumentParser:
    parser = command(sub, "study", "the convergence regions against what the paper does not fix",
                     "cell study --out results", "cell study --parameters joint_stiction "
                     "--reps 1 --step 2", "cell study --parameters contact_friction,stiffness "
                     "--configs A,B,C,D,E --json > study.json",
                     "cell study --gains cell_4n_push --parameters joint_stiction   "
                     "around a 4 N push",
                     "cell study --configs-file examples/configurations.toml --configs "
                     "A,B,C,D,E,E-tilted-slave --parameters joint_stiction")
    parser.add_argument("--parameters", default=None,
                        help="comma-separated, from: contact_friction, joint_stiction, "
                             "stiffness, lead_cap, compliant_damping (default: all)")
    parser.add_argument("--configs", default=None,
                        help="comma-separated names, any case, A-E among them (default: "
                             "A,B,C,D,E; with the arm flags, and their configuration)")
    parser.add_argument("--reps", type=positive_int, default=1, help="(default: 1)")
    parser.add_argument("--from", dest="start", type=positive_float, default=4.0,
                        help="deg (default: %(default)s)")
    parser.add_argument("--step", type=positive_float, default=2.0,
                        help="deg (default: %(default)s)")
    parser.add_argument("--to", dest="stop", type=positive_float, default=16.0,
                        help="deg (default: %(default)s)")
    add_engine_args(parser)
    parser.add_argument("--out", default="results", help="(default: %(default)s)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_physics_args(parser, "the base point each parameter varies around")
    add_configuration_args(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.episode import settings_line
    from ..experiments.study import PARAMETERS, StudyConfig, print_study, run_study, write_study

    names = tuple(PARAMETERS) if args.parameters is None else tuple(
        x.strip() for x in args.parameters.split(",") if x.strip())
    scene, gains = physics_from_args(args)
    custom, own = configurations_from_args(args)
    configs = config_list(args.configs, custom,
                          ("A", "B", "C", "D", "E", *((own.name,) if own is not None else ())))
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
