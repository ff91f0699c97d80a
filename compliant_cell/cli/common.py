"""What the sub-commands share: argument types, the engine flags of the commands that run
episodes on Dask, a sub-command with its examples and the bus flags, reading a JSON file."""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace

from ..control.gains import GAINS
from ..protocol import add_bus_args
from ..sim_cell.scene import JointFriction, SceneOptions

__all__ = ["positive_int", "seed", "output_file", "episode_file", "angle", "int_list",
           "add_engine_args", "add_physics_args", "physics_from_args", "command", "read_json"]


def positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def seed(text: str) -> int:
    value = int(text)
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"a seed is an integer from 0 to 2**63 - 1, got {text}")
    return value


def output_file(text: str) -> str:
    """A file to write: said now if it cannot be, not after a cell started (tried by opening
    it for appending; a file that was not there is removed again)."""
    folder = os.path.dirname(os.path.abspath(text))
    if not os.path.isdir(folder):
        raise argparse.ArgumentTypeError(f"no directory {folder} to write {text} in")
    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text} is a directory, not a file")
    existed = os.path.exists(text)
    try:
        with open(text, "a"):
            pass
    except OSError as err:
        raise argparse.ArgumentTypeError(f"cannot write {text}: {err.strerror}") from None
    if not existed:
        os.remove(text)
    return text


def episode_file(text: str) -> str:
    """A file to write once per episode, ``{episode}`` expanded (a sim's tick log): the first
    episode's file is tried as :func:`output_file` tries one, and a name that does not expand
    is refused. The name is returned as given."""
    try:
        first = text.format(episode=1)
    except (KeyError, IndexError, AttributeError, ValueError) as err:
        raise argparse.ArgumentTypeError(
            f"cannot expand {text} ({type(err).__name__}: {err}): only {{episode}} "
            f"expands") from None
    output_file(first)
    return text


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


def add_physics_args(parser: argparse.ArgumentParser, applies_to: str = "") -> None:
    """The settings the paper does not fix that a user picks most: the controllers' named gains
    (``control.gains.GAINS``) and the arms' residual joint stiction; ``applies_to``: where, in
    the group's description, when not everywhere."""
    g = parser.add_argument_group("physics and control (what the paper does not fix)",
                                  applies_to or None)
    named = "; ".join(
        f"{name}: {g.describe()}, compliant damping "
        f"{g.compliant_damping_f:g}/{g.compliant_damping_theta:g}"
        for name, g in sorted(GAINS.items()))
    g.add_argument("--gains", choices=sorted(GAINS), default="cell",
                   help=f"named controller settings (control.gains), {named} "
                        "(default: %(default)s)")
    identified = JointFriction().static
    g.add_argument("--joint-stiction", type=non_negative, default=None, metavar="SCALE",
                   help="residual joint friction as a multiple of the identified values "
                        f"({min(identified):.2f}-{max(identified):.2f} N m at 1; default: "
                        f"{JointFriction().scale:g})")
    g.add_argument("--no-joint-friction", action="store_true",
                   help="switch the arms' joint friction off")


def physics_from_args(args: argparse.Namespace):
    """``(SceneOptions, Gains)`` of :func:`add_physics_args`' flags."""
    friction = JointFriction(enabled=not args.no_joint_friction)
    if args.joint_stiction is not None:
        friction = replace(friction, scale=args.joint_stiction)
    return SceneOptions(friction=friction), GAINS[args.gains]


def non_negative(text: str) -> float:
    value = float(text)
    if not (value >= 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def int_list(text: str) -> tuple[int, ...]:
    """``100-119`` or ``100,105,110``."""
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-"))
            return tuple(range(lo, hi + 1))
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a seed list (100-119 or 100,105): {text}") from None


def command(sub, name: str, help_text: str, *examples: str,
            bus: bool = True) -> argparse.ArgumentParser:
    """A sub-command whose help ends with its examples, and the common bus flags (``bus``: it
    speaks on the bus)."""
    parser = sub.add_parser(name, help=help_text,
                            epilog="examples:\n" + "\n".join(f"  {e}" for e in examples),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    if bus:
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
