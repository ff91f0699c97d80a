"""``cell fused``: sim and hold controllers in one process, in memory."""

from __future__ import annotations

import argparse
import json

from .common import angle, command, defaults, positive_int


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "fused", "sim and hold controllers in one process, in memory",
                   "cell fused --ticks 2000 --json", flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.fused import run_fused

    parser.add_argument("--ticks", type=positive_int, default=2000,
                        help="the episode's length, ticks of 1 ms")
    parser.add_argument("--angle", type=angle, default=defaults(run_fused).angle_deg,
                        help="initial orientation error about the tool y axis, degrees")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.fused import run_fused
    from ..services.launcher import print_summary
    from ..sim_cell.service import SimConfig

    summary = run_fused(args.ticks, args.angle, 0, SimConfig(wait_for_controllers_s=1.0))
    if args.json:
        print(json.dumps(summary.to_json()))
    else:
        print_summary(summary)
    return 0
