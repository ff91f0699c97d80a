"""``cell topics``: the live keys of a cell with their types and rates."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from .common import command, defaults, positive_float


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "topics", "the live keys of a cell with their types and rates",
                   "cell topics", "cell topics --duration 5 --json", flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.introspect import TopicsRun

    parser.add_argument("--duration", type=positive_float, default=defaults(TopicsRun).duration,
                        help="seconds to listen")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.introspect import TopicsRun, topics_main

    return topics_main(bus_config_from_args(args), TopicsRun(args.duration, args.json))
