"""``cell keys``: write the cell's credentials (one password per role) if missing."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..protocol import UserError


def add_parser(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser(
        "keys", help="write the cell's credentials (one password per role) if missing",
        epilog="examples:\n  cell keys                      writes keys/ in this directory\n"
               "  cell keys --keys /data/keys    where compose's volume is\n"
               "  cell keys --rotate master      a new password for the master (restart it "
               "and the router)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--keys", default=os.environ.get("CELL_KEYS", "keys"), metavar="DIR",
                        help="(env CELL_KEYS; default: %(default)s)")
    parser.add_argument("--rotate", default="", metavar="USER[,USER]",
                        help="replace these users' passwords")
    return parser


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..protocol.acl import ROLES, ensure_keys

    rotate = [u.strip() for u in args.rotate.split(",") if u.strip()]
    for user in rotate:
        if user not in ROLES:
            raise UserError(f"no role {user!r}: one of {', '.join(ROLES)}")
        Path(args.keys, f"{user}.key").unlink(missing_ok=True)
    d = ensure_keys(args.keys)
    print(f"credentials of {', '.join(ROLES)} in {d}/ (never commit them)")
    return 0
