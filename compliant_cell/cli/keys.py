"""``cell keys``: write the cell's credentials (one password per role) if missing."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..protocol import UserError
from ..protocol.acl import DEFAULT_KEYS, ROLES, ensure_keys
from .common import command


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "keys", "write the cell's credentials (one password per role) if missing",
                   "cell keys                      writes keys/ in this directory",
                   "cell keys --keys /data/keys    where compose's volume is",
                   "cell keys --rotate master      a new password for the master (restart it "
                   "and the router)",
                   flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--keys", default=os.environ.get("CELL_KEYS", DEFAULT_KEYS),
                        metavar="DIR",
                        help="where to write them (env CELL_KEYS; default: %(default)s)")
    parser.add_argument("--rotate", default="", metavar="USER[,USER]",
                        help="replace these users' passwords")


def run(args: argparse.Namespace) -> int:
    rotate = [u.strip() for u in args.rotate.split(",") if u.strip()]
    for user in rotate:
        if user not in ROLES:
            raise UserError(f"no role {user!r}: one of {', '.join(ROLES)}")
        Path(args.keys, f"{user}.key").unlink(missing_ok=True)
    d = ensure_keys(args.keys)
    print(f"credentials of {', '.join(ROLES)} in {d}/ (never commit them)")
    return 0
