"""``cell router``: a Zenoh router the services of a cell connect to (several machines)."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from .common import command


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "router",
                   "a Zenoh router the services of a cell connect to (several machines)",
                   "cell router --listen tcp/0.0.0.0:7447",
                   "cell router --listen tcp/0.0.0.0:7447 --connect tcp/10.0.0.1:7447   a second "
                   "machine's router",
                   bus="listens")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.router import router_main

    return router_main(bus_config_from_args(args))
