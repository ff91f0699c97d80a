"""``cell topics``: the live keys of a cell with their types and rates."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from .common import command, positive_float


def add_parser(sub) -> argparse.ArgumentParser:
    parser = command(sub, "topics", "the live keys of a cell with their types and rates",
                     "cell topics", "cell topics --duration 5 --json")
    parser.add_argument("--duration", type=positive_float, default=2.0,
                        help="seconds to listen (default: %(default)s)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.introspect import TopicsRun, topics_main

    return topics_main(bus_config_from_args(args), TopicsRun(args.duration, args.json))
