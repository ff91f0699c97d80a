"""``cell analysis``: the paper's Section III-A analysis against the cell, case by case."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .common import (
    add_engine_args,
    add_episode_args,
    angle_list,
    command,
    config_list,
    defaults,
    episode_args,
    float_list_text,
    seed,
    signs,
    signs_text,
)


def add_parser(sub) -> argparse.ArgumentParser:
    return command(
        sub, "analysis", "the paper's Section III-A analysis against the cell: each case's "
        "prediction (aligns or jams) beside its outcome",
        "cell analysis                                 every case at 4-12 deg, both signs",
        "cell analysis --cases M-rot-wrist,M-rot-tip --angles 4 --signs + --workers 1",
        "cell analysis --gains cell_4n_push --out results_4n",
        "cell analysis --configs-file examples/configurations.toml --cases "
        "M-rot-tip-S-rot-wrist",
        flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.analysis import AnalysisConfig

    d = defaults(AnalysisConfig)
    parser.add_argument("--cases", default=None,
                        help="comma-separated names of configurations with a prediction, any "
                             f"case (default: {','.join(d.cases)}; with the arm flags, "
                             "their configuration)")
    parser.add_argument("--angles", type=angle_list, default=float_list_text(d.angles),
                        help="sizes of the initial error (deg), comma-separated, each run with "
                             "every sign")
    parser.add_argument("--signs", default=signs_text(d.signs), help="directions of the error")
    parser.add_argument("--seed", type=seed, default=d.seed,
                        help="seed of the one repetition's noise")
    add_engine_args(parser, d)
    parser.add_argument("--out", default="results", help="directory for analysis.md/.csv")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_episode_args(parser)


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.analysis import AnalysisConfig, print_analysis, run_analysis, write_analysis
    from ..experiments.pool import Progress

    scene, gains, axes, custom, own = episode_args(args)
    cfg = AnalysisConfig(
        cases=config_list(args.cases, custom,
                          defaults(AnalysisConfig).cases if own is None else (own.name,)),
        angles=args.angles, signs=signs(args.signs), seed=args.seed, workers=args.workers,
        scheduler=args.scheduler, worker_timeout_s=args.worker_timeout, axes=axes,
        scene=scene, gains=gains, custom=custom)
    bar = Progress("[analysis]")
    try:
        result = run_analysis(cfg, progress=bar)
    finally:
        bar.close()
    write_analysis(Path(args.out), result)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print_analysis(result)
        print(f"  written to {args.out}/analysis.md and {args.out}/analysis.csv")
    return 0
