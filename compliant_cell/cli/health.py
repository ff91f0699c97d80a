"""``cell health``: exit 0 if a service of the cell is alive (compose health checks)."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from ..services.launcher import SERVICES
from .common import command, defaults, positive_float


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "health",
                   "exit 0 if a service of the cell is alive (compose health checks)",
                   "cell health sim", "cell health router --connect tcp/127.0.0.1:7447",
                   flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.introspect import HealthCheck

    parser.add_argument("service", help="a service name: " + ", ".join(s.name for s in SERVICES))
    parser.add_argument("--timeout", type=positive_float, default=defaults(HealthCheck).timeout,
                        help="seconds to wait for its liveliness token")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.introspect import HealthCheck, health_main

    return health_main(bus_config_from_args(args), HealthCheck(args.service, args.timeout))
