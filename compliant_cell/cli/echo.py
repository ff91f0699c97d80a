"""``cell echo``: print a key's decoded samples as JSON lines as they arrive."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from .common import command, positive_float, positive_int


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "echo", "print a key's decoded samples as JSON lines as they arrive",
                   "cell echo master/status --count 5", "cell echo events",
                   "cell echo cell/default/v1/slave/state --duration 1", flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("key", help="a key relative to cell/<id>/v1/ (e.g. master/state) or full")
    parser.add_argument("--count", type=positive_int, default=None,
                        help="stop after this many samples (default: Ctrl-C)")
    parser.add_argument("--duration", type=positive_float, default=None,
                        help="stop after this many seconds")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.introspect import EchoRun, echo_main

    return echo_main(bus_config_from_args(args), EchoRun(args.key, args.count, args.duration))
