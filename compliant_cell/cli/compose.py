"""``cell compose``: write docker-compose.yml from the service table."""

from __future__ import annotations

import argparse


def add_parser(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser(
        "compose", help="write docker-compose.yml from the service table",
        epilog="examples:\n  cell compose                   writes docker-compose.yml\n"
               "  cell compose --check           exit 1 if it is not up to date\n"
               "  cell compose --out -           print it",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docker-compose.yml", help="(default: %(default)s)")
    parser.add_argument("--check", action="store_true",
                        help="compare instead of writing; exit 1 if the file differs")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.compose import ComposeRun, compose_main

    return compose_main(ComposeRun(args.out, args.check))
