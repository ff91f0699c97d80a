"""``cell learn``: learn compliance parameters from a demonstration."""

from __future__ import annotations

import argparse

from .common import command, defaults


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "learn", "learn compliance parameters from a demonstration",
                   "cell learn demo.arrows", "cell learn demo.arrows --json > learned.json",
                   flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..learner.report import WRENCHES, LearnRun

    parser.add_argument("file", metavar="FILE", help="a demonstration recorded by cell demo")
    parser.add_argument("--wrench", choices=tuple(WRENCHES), default=defaults(LearnRun).wrench,
                        help="environment wrench: " + "; ".join(f"{k}, {v}"
                                                                for k, v in WRENCHES.items()))
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object (direction, rotation_direction, "
                             "compliant_translation, compliant_rotation, speed_mps, bic, ...)")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..learner.report import LearnRun, learn_main

    return learn_main(LearnRun(args.file, args.json, args.wrench))
