"""What the sub-commands share: argument types, the engine flags of the commands that run
episodes on Dask, a sub-command with its examples and the bus flags, reading a JSON file."""

from __future__ import annotations

import argparse
import json
import os

from ..protocol import add_bus_args

__all__ = ["positive_int", "angle", "int_list", "add_engine_args", "command", "read_json"]


def positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def angle(text: str) -> float:
    value = float(text)
    if not -45 <= value <= 45:
        raise argparse.ArgumentTypeError(f"angle must be within +-45 degrees, got {text}")
    return value


def add_engine_args(parser: argparse.ArgumentParser) -> None:
    """Where a sweep's episodes run: local Dask worker processes, or a running scheduler."""
    g = parser.add_argument_group("episodes (Dask distributed)")
    g.add_argument("--workers", "--jobs", dest="workers", type=positive_int, default=2,
                   help="local worker processes, one thread each (default: %(default)s)")
    g.add_argument("--scheduler", default=os.environ.get("CELL_SCHEDULER"), metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.1:8786, instead of local "
                        "workers (env CELL_SCHEDULER)")


def int_list(text: str) -> tuple[int, ...]:
    """``100-119`` or ``100,105,110``."""
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-"))
            return tuple(range(lo, hi + 1))
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a seed list (100-119 or 100,105): {text}") from None


def command(sub, name: str, help_text: str, *examples: str) -> argparse.ArgumentParser:
    """A sub-command whose help ends with its examples, and the common bus flags."""
    parser = sub.add_parser(name, help=help_text,
                            epilog="examples:\n" + "\n".join(f"  {e}" for e in examples),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(parser, listens=name == "router")
    return parser


def read_json(path: str) -> dict:
    try:
        with open(path) as f:
            return json.load(f)
    except OSError as err:
        raise ValueError(f"cannot read {path}: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not JSON: {err}") from None
