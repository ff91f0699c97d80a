"""``cell controller``: a controller for one arm."""

from __future__ import annotations

import argparse
import math

from ..controllers.registry import CONTROLLERS
from ..protocol import bus_config_from_args
from ..protocol.messages import ARMS
from .common import command, defaults, output_file, positive_float, positive_int


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "controller", "a controller for one arm",
                   "cell controller --arm master", "cell controller --arm slave --kind hold",
                   flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    impedance = defaults(CONTROLLERS["impedance"].factory)  # the controller's own keywords
    parser.add_argument("--arm", choices=ARMS, required=True)
    parser.add_argument("--kind", choices=sorted(CONTROLLERS), default="impedance",
                        help="; ".join(f"{k}: {v.description}" for k, v in CONTROLLERS.items()))
    parser.add_argument("--service", default=None,
                        help="service name to announce (default: the arm's name)")
    parser.add_argument("--log", type=output_file, default=None, metavar="FILE.npz",
                        help="write the commands sent to this .npz at exit")
    parser.add_argument("--status-every", type=positive_int, default=impedance.status_every,
                        help="impedance: ticks between status messages")
    # in the flags' units, rounded off the conversion's last bit (3 deg is 3 deg again)
    parser.add_argument("--max-jump-mm", type=positive_float,
                        default=round(impedance.max_jump * 1000, 9),
                        help="impedance: refuse a leader step longer than this, mm")
    parser.add_argument("--max-jump-deg", type=positive_float,
                        default=round(math.degrees(impedance.max_jump_rot), 9),
                        help="impedance: refuse a leader step turning more than this, degrees")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.processes import ControllerConfig, controller_main

    options = ({"status_every": args.status_every, "max_jump": args.max_jump_mm / 1000,
                "max_jump_rot": math.radians(args.max_jump_deg)}
               if args.kind == "impedance" else {})
    return controller_main(bus_config_from_args(args), ControllerConfig(
        kind=args.kind, arm=args.arm, service=args.service, log_path=args.log, options=options))
