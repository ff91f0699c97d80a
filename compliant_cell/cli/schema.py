"""``cell schema``: the wire's reference (keys, messages, their fields), or one message's JSON
Schema."""

from __future__ import annotations

import argparse
import json
import sys

from ..protocol import UserError
from .common import command


def _types() -> dict[str, type]:
    # lazy: this command's own stack only (every other command starts without it)
    from ..protocol.reference import message_types
    from ..sim_cell.summary import EpisodeSummary

    return {cls.__name__: cls for cls in (*message_types(), EpisodeSummary)}


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "schema",
                   "the wire's keys and messages (Markdown), or one message's JSON Schema",
                   "cell schema                 every key and message, as docs/wire.md",
                   "cell schema ArmState        its JSON Schema, the wire's field names",
                   "cell schema EpisodeSummary  the summary a 'finished' event carries",
                   flags=_flags, bus=None)


def _flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("type", nargs="?", default=None, metavar="TYPE",
                        help="a message type (ArmState, JointTorqueCommand, ...)")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..protocol.reference import json_schema, markdown

    if args.type is None:
        sys.stdout.write(markdown())
        return 0
    types = _types()
    cls = types.get(args.type) or {k.lower(): v for k, v in types.items()}.get(args.type.lower())
    if cls is None:
        raise UserError(f"unknown message type {args.type!r}: one of {', '.join(types)}")
    print(json.dumps(json_schema(cls), indent=2))
    return 0
