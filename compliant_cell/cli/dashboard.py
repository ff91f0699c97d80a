"""``cell dashboard``: record everything on the bus to Rerun."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from .common import command, defaults, output_file, port, positive_int


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "dashboard", "record everything on the bus to Rerun",
                   "cell dashboard --save episode.rrd",
                   "cell dashboard --spawn",
                   "cell dashboard --serve-web --web-port 9090  # then open the address it "
                   "prints",
                   "rerun episode.rrd        # open a recording",
                   flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..dashboard.run import DashboardRun

    d = defaults(DashboardRun)
    web_port, grpc_port = d.web_ports
    parser.add_argument("--save", type=output_file, default=d.save, metavar="FILE.rrd",
                        help="write a recording")
    parser.add_argument("--spawn", action="store_true", help="open a Rerun viewer")
    parser.add_argument("--serve-web", action="store_true",
                        help="serve the web viewer on localhost (not with --save/--spawn); "
                             "prints the address to open")
    parser.add_argument("--web-port", type=port, default=web_port,
                        help="--serve-web: the viewer page's port")
    parser.add_argument("--grpc-port", type=port, default=grpc_port,
                        help="--serve-web: the port of the data the page reads")
    parser.add_argument("--memory-limit", default=d.memory_limit,
                        help="the viewer's memory limit")
    parser.add_argument("--every", type=positive_int, default=d.config.every,
                        help="ticks between time-series samples")
    parser.add_argument("--every-3d", type=positive_int, default=d.config.every_3d,
                        help="ticks between scene updates")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..dashboard.bridge import DashboardConfig
    from ..dashboard.run import DashboardRun, dashboard_main

    return dashboard_main(bus_config_from_args(args), DashboardRun(
        save=args.save, spawn=args.spawn, serve_web=args.serve_web,
        memory_limit=args.memory_limit, config=DashboardConfig(args.every, args.every_3d),
        web_ports=(args.web_port, args.grpc_port)))
