"""``cell dashboard``: record everything on the bus to Rerun."""

from __future__ import annotations

import argparse

from ..protocol import add_bus_args, bus_config_from_args
from .common import output_file, port, positive_int


def add_parser(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser("dashboard", help="record everything on the bus to Rerun",
                            epilog="examples:\n  cell dashboard --save episode.rrd\n"
                                   "  cell dashboard --spawn\n"
                                   "  cell dashboard --serve-web --web-port 9090  "
                                   "# then open the address it prints\n"
                                   "  rerun episode.rrd        # open a recording",
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(parser)
    parser.add_argument("--save", type=output_file, default=None, metavar="FILE.rrd",
                        help="write a recording")
    parser.add_argument("--spawn", action="store_true", help="open a Rerun viewer")
    parser.add_argument("--serve-web", action="store_true",
                        help="serve the web viewer on localhost (not with --save/--spawn); "
                             "prints the address to open")
    parser.add_argument("--web-port", type=port, default=9090,
                        help="--serve-web: the viewer page's port (default: %(default)s)")
    parser.add_argument("--grpc-port", type=port, default=9876,
                        help="--serve-web: the port of the data the page reads "
                             "(default: %(default)s)")
    parser.add_argument("--memory-limit", default="1GB",
                        help="the viewer's memory limit (default: %(default)s)")
    parser.add_argument("--every", type=positive_int, default=10,
                        help="ticks between time-series samples (default: %(default)s)")
    parser.add_argument("--every-3d", type=positive_int, default=30,
                        help="ticks between scene updates (default: %(default)s)")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..dashboard.bridge import DashboardConfig
    from ..dashboard.run import DashboardRun, dashboard_main

    return dashboard_main(bus_config_from_args(args), DashboardRun(
        save=args.save, spawn=args.spawn, serve_web=args.serve_web,
        memory_limit=args.memory_limit, config=DashboardConfig(args.every, args.every_3d),
        web_ports=(args.web_port, args.grpc_port)))
