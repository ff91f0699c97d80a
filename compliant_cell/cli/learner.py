"""``cell learner``: the learner service: learns from each recorded demonstration and pushes the
parameters to both controllers."""

from __future__ import annotations

import argparse
import os

from ..control.presets import CONFIGS
from ..protocol import add_bus_args, bus_config_from_args
from .common import config_name


def add_parser(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser(
        "learner", help="the learner service: learns from each recorded demonstration and "
                        "pushes the parameters to both controllers",
        epilog="example:\n  cell learner --connect tcp/127.0.0.1:7447",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(parser)
    parser.add_argument("--data-dir", default=os.environ.get("CELL_DATA", "."), metavar="DIR",
                        help="read demonstrations only inside it (env CELL_DATA; default: the "
                             "working directory, compose's /data)")
    parser.add_argument("--push-uncertain", action="store_true",
                        help="push results the learner warns about (not determined well)")
    parser.add_argument("--config", type=config_name, choices=list(CONFIGS), default="E",
                        help="which arms are compliant where (default: %(default)s: both, "
                             "at the tooltip)")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..learner.service import LearnerConfig, learner_main

    return learner_main(bus_config_from_args(args), LearnerConfig(
        config=args.config, push_uncertain=args.push_uncertain, data_dir=args.data_dir))
