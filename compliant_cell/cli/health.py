"""``cell health``: exit 0 if a service of the cell is alive (compose health checks)."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from ..services.launcher import SERVICES
from .common import command, positive_float


def add_parser(sub) -> argparse.ArgumentParser:
    parser = command(sub, "health",
                     "exit 0 if a service of the cell is alive (compose health checks)",
                     "cell health sim", "cell health router --connect tcp/127.0.0.1:7447")
    parser.add_argument("service", help="a service name: " + ", ".join(s.name for s in SERVICES))
    parser.add_argument("--timeout", type=positive_float, default=5.0,
                        help="seconds to wait for its liveliness token (default: %(default)s)")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.introspect import HealthCheck, health_main

    return health_main(bus_config_from_args(args), HealthCheck(args.service, args.timeout))
