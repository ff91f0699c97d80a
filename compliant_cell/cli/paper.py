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
    command,
    defaults,
    physics_from_args,
    positive_float,
    positive_int,
)

#: The gains ``cell paper`` runs by default: the operating point chosen by the stated rule
#: (``control.gains.LIBFRANKA_4N``: the stiff axes at libfranka's 3000 N/m and 300 N m/rad, a
#: 4 N push); the other commands default to the cell's own (``cell``: faster episodes).
PAPER_GAINS = "libfranka_4n"


def add_parser(sub) -> argparse.ArgumentParser:
    return command(
        sub, "paper", "the paper's experiments end to end: demonstration, learning, Tables I "
        "and II, plots (make run)",
        "cell paper                       the paper's protocol at the rule's operating point",
        "cell paper --gains cell --out results_cell   at the cell's own defaults (15 N push)",
        "cell paper --reps 1              a quicker Table I: one repetition an angle",
        "cell paper --scheduler tcp://10.0.0.1:8786   episodes on a Dask cluster",
        "cell paper --quick --out /tmp/r  the same steps, fewest episodes",
        flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.paper import QUICK, PaperConfig

    d = defaults(PaperConfig)
    parser.add_argument("--out", default=d.out, help="directory for the results")
    add_engine_args(parser, d.sweep)
    add_physics_args(parser, "every episode after the demonstration, and the study's base; "
                     "by default the operating point of the stated rule (docs/fidelity.md)",
                     gains=PAPER_GAINS)
    # None: the protocol's (the paper's, or --quick's), as the help says
    parser.add_argument("--reps", type=positive_int, default=None,
                        help=f"sweep repetitions per angle (default: {d.sweep.reps}, the "
                             "paper's)")
    parser.add_argument("--step", type=positive_float, default=None,
                        help=f"sweep step, deg (default: {d.sweep.step:g})")
    parser.add_argument("--to", dest="stop", type=positive_float, default=None,
                        help=f"largest sweep angle tried, deg (default: {d.sweep.stop:g})")
    parser.add_argument("--metric-reps", type=positive_int, default=None,
                        help=f"repetitions of {', '.join(d.metric_configs)} at "
                             f"{d.metric_angle:g} deg (default: {d.metric_reps})")
    quick = QUICK.sweep
    parser.add_argument("--quick", action="store_true",
                        help=f"one episode per step (for tests): {','.join(quick.configs)} at "
                             f"{quick.start:g} deg, {quick.reps} repetition")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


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
