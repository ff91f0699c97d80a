"""``cell learner``: the learner service: learns from each recorded demonstration and pushes the
parameters to both controllers."""

from __future__ import annotations

import argparse
import os

from ..control.gains import GAINS
from ..control.presets import CONFIGS
from ..protocol import bus_config_from_args
from .common import command, config_name, defaults


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "learner", "the learner service: learns from each recorded "
                   "demonstration and pushes the parameters to both controllers",
                   "cell learner --connect tcp/127.0.0.1:7447", flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..learner.service import LearnerConfig

    d = defaults(LearnerConfig)
    parser.add_argument("--data-dir", default=os.environ.get("CELL_DATA", d.data_dir),
                        metavar="DIR",
                        help="read demonstrations only inside it (env CELL_DATA; default: "
                             "%(default)s, the working directory: compose's /data)")
    parser.add_argument("--push-uncertain", action="store_true",
                        help="push results the learner warns about (not determined well)")
    parser.add_argument("--config", type=config_name, choices=list(CONFIGS), default=d.config,
                        help="which arms are compliant where (default: %(default)s: both, "
                             "at the tooltip)")
    parser.add_argument("--gains", choices=sorted(GAINS), default="cell",
                        help="named controller settings (control.gains) the learned parameters "
                             "are made with (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..learner.service import LearnerConfig, learner_main

    return learner_main(bus_config_from_args(args), LearnerConfig(
        config=args.config, push_uncertain=args.push_uncertain, data_dir=args.data_dir,
        gains=GAINS[args.gains]))
