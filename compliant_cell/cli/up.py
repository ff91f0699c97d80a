"""``cell up``: start every service as its own process and supervise them."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from .common import angle, command, defaults, output_file, positive_int


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "up", "start every service as its own process and supervise them",
                   "cell up --ticks 3000 --cell-id demo",
                   "cell up --without master      then start your own master controller (see "
                   "examples/minimal_controller.py)",
                   flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.launcher import UpConfig

    d = defaults(UpConfig)
    parser.add_argument("--ticks", type=positive_int, default=d.ticks,
                        help="run one episode of this many ticks, print its summary and stop "
                             "(default: step until Ctrl-C)")
    parser.add_argument("--angle", type=angle, default=d.angle_deg,
                        help="initial orientation error about the tool y axis, degrees")
    parser.add_argument("--time-mode", choices=("lockstep", "realtime"), default=d.mode,
                        help="lockstep: each tick waits for the controllers' commands; "
                             "realtime: the sim steps on the wall clock")
    parser.add_argument("--record", type=output_file, default=d.record, metavar="FILE.rrd",
                        help="also start the dashboard, recording to FILE.rrd")
    parser.add_argument("--pin", action="store_true",
                        help="pin the sim and each controller to CPUs of their own (on 2 CPUs "
                             "the sim shares one with the slave's controller): faster lockstep "
                             "ticks; not for two cells on one machine")
    parser.add_argument("--without", default=",".join(d.without), metavar="SERVICE[,SERVICE]",
                        help="leave these services' places free for processes of your own; the "
                             "episode starts once they are alive")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.launcher import UpConfig, up_main

    without = tuple(n.strip() for n in args.without.split(",") if n.strip())
    return up_main(UpConfig(bus=bus_config_from_args(args), ticks=args.ticks,
                            angle_deg=args.angle, mode=args.time_mode, record=args.record,
                            without=without, pin=args.pin))
