"""``cell paper``: the paper's experiments end to end: demonstration, learning, Tables I and II,
plots (make run)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from .common import (
    add_engine_args,
    add_physics_args,
    physics_from_args,
    positive_float,
    positive_int,
)


def add_parser(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser(
        "paper", help="the paper's experiments end to end: demonstration, learning, Tables I "
                      "and II, plots (make run)",
        epilog="examples:\n"
               "  cell paper                      the paper's protocol, 14-25 min on 2 cores\n"
               "  cell paper --reps 1             a quicker Table I: one repetition an angle\n"
               "  cell paper --scheduler tcp://10.0.0.1:8786   episodes on a Dask cluster\n"
               "  cell paper --gains cell_4n_push --out results_4n   pushing with 4 N (~36 min)\n"
               "  cell paper --quick --out /tmp/r the same steps, fewest episodes",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results", help="(default: %(default)s)")
    add_engine_args(parser)
    add_physics_args(parser, "every episode after the demonstration, and the study's base")
    parser.add_argument("--reps", type=positive_int, default=None,
                        help="sweep repetitions per angle (default: 5, the paper's)")
    parser.add_argument("--step", type=positive_float, default=None,
                        help="sweep step, deg (default: 1)")
    parser.add_argument("--to", dest="stop", type=positive_float, default=None,
                        help="largest sweep angle tried, deg (default: 16)")
    parser.add_argument("--metric-reps", type=positive_int, default=None,
                        help="repetitions of B, D, E at 8 deg (default: 5)")
    parser.add_argument("--quick", action="store_true",
                        help="one episode per step (for tests): E at 4 deg, 1 repetition")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.paper import QUICK, PaperConfig, print_paper, run_paper

    base = QUICK if args.quick else PaperConfig()
    given = {k: v for k, v in (("reps", args.reps), ("step", args.step), ("stop", args.stop))
             if v is not None}
    scene, gains = physics_from_args(args)
    sweep = dataclasses.replace(base.sweep, workers=args.workers, scheduler=args.scheduler,
                                worker_timeout_s=args.worker_timeout,
                                scene=scene, gains=gains, **given)
    cfg = dataclasses.replace(base, out=args.out, sweep=sweep, **(
        {"metric_reps": args.metric_reps} if args.metric_reps is not None else {}))
    summary = run_paper(cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps({k: v for k, v in summary.items() if k != "sweep"}, default=str))
    else:
        print_paper(summary, args.out)
    return 0
