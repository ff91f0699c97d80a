"""``cell learn``: learn compliance parameters from a demonstration."""

from __future__ import annotations

import argparse


def add_parser(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser("learn", help="learn compliance parameters from a demonstration",
                            epilog="examples:\n  cell learn demo.arrows\n"
                                   "  cell learn demo.arrows --json > learned.json",
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("file", metavar="FILE", help="a demonstration recorded by cell demo")
    parser.add_argument("--wrench", choices=("ft", "est", "est-raw"), default="ft",
                        help="environment wrench: ft, the flange F/T sensor (default); est, "
                             "minus the follower's controller wrench (the paper's estimate) "
                             "with its modelled joint friction taken out; est-raw, without")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object (direction, rotation_direction, "
                             "compliant_translation, compliant_rotation, speed_mps, bic, ...)")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..learner.report import LearnRun, learn_main

    return learn_main(LearnRun(args.file, args.json, args.wrench))
