"""``cell analysis``: the paper's Section III-A analysis against the cell, case by case."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..control.presets import ANALYSIS_ANGLES, ANALYSIS_CASES
from .common import (
    add_engine_args,
    add_episode_args,
    angle_list,
    command,
    config_list,
    episode_args,
    seed,
    signs,
)


def add_parser(sub) -> argparse.ArgumentParser:
    parser = command(
        sub, "analysis", "the paper's Section III-A analysis against the cell: each case's "
        "prediction (aligns or jams) beside its outcome",
        "cell analysis                                 every case at 4-12 deg, both signs",
        "cell analysis --cases M-rot-wrist,M-rot-tip --angles 4 --signs + --workers 1",
        "cell analysis --gains cell_4n_push --out results_4n",
        "cell analysis --configs-file examples/configurations.toml --cases "
        "M-rot-tip-S-rot-wrist",
        bus=False)
    parser.add_argument("--cases", default=None,
                        help="comma-separated names of configurations with a prediction, any "
                             f"case (default: {','.join(ANALYSIS_CASES)}; with the arm flags, "
                             "their configuration)")
    parser.add_argument("--angles", type=angle_list,
                        default=",".join(f"{a:g}" for a in ANALYSIS_ANGLES),
                        help="sizes of the initial error (deg), comma-separated, each run with "
                             "every sign (default: %(default)s)")
    parser.add_argument("--signs", default="+,-", help="directions of the error (default: +,-)")
    parser.add_argument("--seed", type=seed, default=0,
                        help="seed of the one repetition's noise (default: %(default)s)")
    add_engine_args(parser)
    parser.add_argument("--out", default="results",
                        help="directory for analysis.md/.csv (default: %(default)s)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_episode_args(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.analysis import AnalysisConfig, print_analysis, run_analysis, write_analysis
    from ..experiments.pool import Progress

    scene, gains, axes, custom, own = episode_args(args)
    cfg = AnalysisConfig(
        cases=config_list(args.cases, custom, ANALYSIS_CASES if own is None else (own.name,)),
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
