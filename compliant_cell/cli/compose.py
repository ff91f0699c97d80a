"""``cell compose``: write docker-compose.yml from the service table."""

from __future__ import annotations

import argparse

from .common import command


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "compose", "write docker-compose.yml from the service table",
                   "cell compose                   writes docker-compose.yml",
                   "cell compose --check           exit 1 if it is not up to date",
                   "cell compose --out -           print it",
                   flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="docker-compose.yml",
                        help="the file to write (-: print it)")
    parser.add_argument("--check", action="store_true",
                        help="compare instead of writing; exit 1 if the file differs")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.compose import ComposeRun, compose_main

    return compose_main(ComposeRun(args.out, args.check))
