"""What the sub-commands share: the one way a sub-command is built (:func:`command`: its help,
its examples, the bus flags, its own flags, each default read from where it is stated:
:func:`defaults`), argument types, the engine flags of the commands that run episodes on Dask,
the flags of configurations of one's own (a file, or each arm's CoC and compliant axes),
reading a JSON file.

Every number a flag takes has a type of this module: a value out of its range (nan, inf, a
negative duration, a port above 65535) is an argparse error naming the flag, exit 2, before
anything starts."""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import os
from collections.abc import Callable
from dataclasses import replace
from types import SimpleNamespace
from typing import Literal, NamedTuple, TypeVar

from ..control.gains import GAINS, Gains
from ..control.presets import (
    PAPER_AXES,
    Axes,
    Configuration,
    compliant_axes,
    configuration_from_mapping,
    find_configuration,
    load_configurations,
    with_configurations,
)
from ..protocol import UserError, add_bus_args
from ..protocol.messages import COCS
from ..sim_cell.scene import JointFriction, SceneOptions

__all__ = ["CommandParser", "command", "defaults", "positive_int", "port", "seed",
           "positive_float", "non_negative", "output_file", "episode_file", "angle", "angle_list",
           "signs", "signs_text", "int_list", "int_list_text", "float_list_text",
           "add_angle_range_args", "add_engine_args", "add_physics_args", "physics_from_args",
           "config_name", "add_configuration_args", "configurations_from_args", "config_list",
           "EpisodeArgs", "add_episode_args", "episode_args", "read_json"]


_Number = TypeVar("_Number", int, float)


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def _in_range(name: str, parse: Callable[[str], _Number], ok: Callable[[_Number], bool],
              rule: str) -> Callable[[str], _Number]:
    """An argparse type ``name``: the text ``parse`` reads, refused saying ``rule`` unless
    ``ok``."""
    def check(text: str) -> _Number:
        value = parse(text)
        if not ok(value):
            raise argparse.ArgumentTypeError(f"{rule}, got {text}")
        return value

    check.__name__ = check.__qualname__ = name
    return check


#: A count.
positive_int = _in_range("positive_int", _integer, lambda v: v > 0, "must be a positive integer")
#: A TCP port.
port = _in_range("port", _integer, lambda v: 0 < v < 65536, "a port is an integer from 1 to 65535")
#: A seed of the episodes' noise.
seed = _in_range("seed", _integer, lambda v: 0 <= v < 2**63,
                 "a seed is an integer from 0 to 2**63 - 1")
#: A duration, a limit, a step.
positive_float = _in_range("positive_float", _finite, lambda v: v > 0, "must be a number > 0")
#: A scale.
non_negative = _in_range("non_negative", _finite, lambda v: v >= 0,
                         "must be a finite number >= 0")
#: An initial orientation error, degrees.
angle = _in_range("angle", _finite, lambda v: -45 <= v <= 45,
                  "angle must be within +-45 degrees")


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


def angle_list(text: str) -> tuple[float, ...]:
    """``6,4,8``: comma-separated angles (deg), each within +-45."""
    values = tuple(angle(x.strip()) for x in text.split(",") if x.strip())
    if not values:
        raise argparse.ArgumentTypeError(f"no angle in {text!r} (e.g. 6,4,8)")
    return values


def signs(text: str) -> tuple[int, ...]:
    """``+,-``: the directions of the initial error, as +1 and -1; ``UserError`` otherwise."""
    words = [x.strip() for x in text.split(",") if x.strip()]
    if not words or any(w not in ("+", "-") for w in words):
        raise UserError(f"--signs takes + and -, comma-separated (e.g. +,-), got {text!r}")
    return tuple(1 if w == "+" else -1 for w in words)


def signs_text(values: tuple[int, ...]) -> str:
    """``(1, -1)`` as :func:`signs` reads it: ``+,-``."""
    return ",".join("+" if v > 0 else "-" for v in values)


def add_angle_range_args(parser: argparse.ArgumentParser, config, reps: str) -> None:
    """The initial errors a sweep tries: ``--reps`` of each angle (its help ``reps``) from
    ``--from`` by ``--step`` to ``--to`` (deg), the defaults ``config``'s (its ``reps``,
    ``start``, ``step``, ``stop``)."""
    parser.add_argument("--reps", type=positive_int, default=config.reps, help=reps)
    parser.add_argument("--from", dest="start", type=positive_float, default=config.start,
                        help="first angle, deg")
    parser.add_argument("--step", type=positive_float, default=config.step, help="deg")
    parser.add_argument("--to", dest="stop", type=positive_float, default=config.stop,
                        help="largest angle tried, deg")


def add_engine_args(parser: argparse.ArgumentParser, config) -> None:
    """Where a sweep's episodes run: local Dask worker processes, or a running scheduler;
    the defaults are ``config``'s (its ``workers`` and ``worker_timeout_s``: the command's
    typed config, as :func:`defaults` reads it)."""
    g = parser.add_argument_group("episodes (Dask distributed)")
    g.add_argument("--workers", "--jobs", dest="workers", type=positive_int,
                   default=config.workers, help="local worker processes, one thread each")
    g.add_argument("--scheduler", default=os.environ.get("CELL_SCHEDULER"), metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.1:8786, instead of local "
                        "workers (env CELL_SCHEDULER)")
    g.add_argument("--worker-timeout", type=positive_float, default=config.worker_timeout_s,
                   metavar="S", help="with --scheduler: give up when no worker has joined it "
                                     "after this many seconds")


def add_physics_args(parser: argparse.ArgumentParser, applies_to: str = "",
                     gains: str = "cell") -> None:
    """The settings the paper does not fix that a user picks most: the controllers' named gains
    (``control.gains.GAINS``; ``gains`` by default) and the arms' residual joint stiction;
    ``applies_to``: where, in the group's description, when not everywhere."""
    g = parser.add_argument_group("physics and control (what the paper does not fix)",
                                  applies_to or None)
    named = "; ".join(
        f"{name}: {g.describe()}, compliant damping "
        f"{g.compliant_damping_f:g}/{g.compliant_damping_theta:g}"
        for name, g in sorted(GAINS.items()))
    g.add_argument("--gains", choices=sorted(GAINS), default=gains,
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


def config_name(text: str) -> str:
    """A configuration's name: as the built-in table spells it when it is one of its (in any
    case), else as given (a configurations file or the arm flags may define it; the command
    refuses it if none does)."""
    try:
        return find_configuration(text).name
    except ValueError:
        return text


def _configurations_file(text: str) -> dict[str, Configuration]:
    """A configurations file (TOML or YAML, ``control.presets.load_configurations``), read and
    checked at parsing: any fault in it is the flag's one-line error."""
    try:
        return load_configurations(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _compliance(text: str) -> object:
    """An arm flag's compliant axes: ``none``, ``task`` (the task's axes, the paper's or
    learned) or axes of the arm's tool frame, ``x,y,z`` separated by ``;`` (``1,0,0;0,0,1``),
    checked as a file's are (three finite numbers each, not zero, orthogonal)."""
    if text in ("none", "task"):
        return text
    try:
        axes = [[_finite(x) for x in axis.split(",")] for axis in text.split(";")]
        compliant_axes(axes)
    except (argparse.ArgumentTypeError, ValueError) as err:
        raise argparse.ArgumentTypeError(f"none, task or axes x,y,z;x,y,z: {err}") from None
    return axes


#: The arm flags, each a key of a configurations file's arm table.
_ARM_FLAGS = ("coc", "translation", "rotation")


def add_configuration_args(parser: argparse.ArgumentParser) -> None:
    """Configurations of one's own: a file of them (added to the built-in table), and the arm
    flags, which define one more (named ``--name``) as a file's entry would."""
    g = parser.add_argument_group(
        "configurations of one's own",
        "a file's entries join the built-in table (A-F and the analysis cases); the arm flags "
        "define one more, as a file's entry: an arm not given is stiff at its tooltip")
    g.add_argument("--configs-file", type=_configurations_file, default=None, metavar="FILE",
                   help="configurations by name, TOML (.toml) or YAML (.yaml, .yml): see the "
                        "README and examples/configurations.toml")
    for arm in ("master", "slave"):
        g.add_argument(f"--{arm}-coc", choices=COCS, default=None,
                       help=f"the {arm}'s centre of compliance (default: tooltip)")
        for key in ("translation", "rotation"):
            g.add_argument(f"--{arm}-{key}", type=_compliance, default=None, metavar="AXES",
                           help=f"the {arm}'s compliant {key} axes: none (default), task, or "
                                "x,y,z[;x,y,z] in its tool frame")
    g.add_argument("--moves", choices=("master", "slave", "both"), default=None,
                   help="the arm(s) moving along the task's direction (default: master)")
    g.add_argument("--prediction", choices=("aligns", "jams"), default=None,
                   help="what one expects of it (cell analysis holds the cell against it)")
    g.add_argument("--name", type=config_name, default="custom",
                   help="the arm flags' configuration's name (default: %(default)s)")


def configurations_from_args(args: argparse.Namespace
                             ) -> tuple[tuple[Configuration, ...], Configuration | None]:
    """The configurations of :func:`add_configuration_args`' flags: the file's and the arm
    flags' (all of them, for the table), and the arm flags' alone (``None``: none given).
    ``ValueError``: a name taken, or an arm flags' configuration the table's rules refuse."""
    entry: dict = {}
    for arm in ("master", "slave"):
        given = {key: getattr(args, f"{arm}_{key}") for key in _ARM_FLAGS}
        entry[arm] = {k: v for k, v in given.items() if v is not None}
    if args.moves is not None:
        for arm in ("master", "slave"):
            entry[arm]["moves"] = args.moves in (arm, "both")
    if args.prediction is not None:
        entry["prediction"] = args.prediction
    own = None
    if any(entry.values()):
        own = configuration_from_mapping(args.name, entry)
    custom = (*(args.configs_file or {}).values(), *((own,) if own is not None else ()))
    with_configurations(custom)  # names apart from the built-in ones and from each other
    return custom, own


def config_list(text: str | None, custom: tuple[Configuration, ...],
                default: tuple[str, ...]) -> tuple[str, ...]:
    """The names a comma-separated ``--configs`` gives (``None``: ``default``), as the table of
    the built-in configurations and ``custom`` spells them (any case); ``ValueError`` for a
    name it has not."""
    if text is None:
        return default
    table = with_configurations(custom)
    return tuple(find_configuration(x.strip(), table).name for x in text.split(",")
                 if x.strip())


class EpisodeArgs(NamedTuple):
    """What :func:`add_episode_args`' flags set for every episode a command runs: the scene and
    the gains (:func:`physics_from_args`), the task's axes (the paper's, or ``--learned``), and
    the configurations of one's own (:func:`configurations_from_args`)."""

    scene: SceneOptions
    gains: Gains
    axes: Axes
    custom: tuple[Configuration, ...]
    own: Configuration | None


def add_episode_args(parser: argparse.ArgumentParser) -> None:
    """The flags of every episode of ``cell run``, ``cell sweep`` and ``cell analysis``:
    ``--learned``, the physics (:func:`add_physics_args`) and the configurations of one's own
    (:func:`add_configuration_args`)."""
    parser.add_argument("--learned", default=None, metavar="FILE.json",
                        help="use the axes and speed of a learner result (cell learn --json) "
                             "instead of the paper's")
    add_physics_args(parser)
    add_configuration_args(parser)


def episode_args(args: argparse.Namespace) -> EpisodeArgs:
    """:class:`EpisodeArgs` of :func:`add_episode_args`' flags; a ``--learned`` file that is not
    a learner result, or a configuration the table refuses, is a ``ValueError`` saying why."""
    scene, gains = physics_from_args(args)
    axes = PAPER_AXES if args.learned is None else Axes.from_learned(read_json(args.learned))
    return EpisodeArgs(scene, gains, axes, *configurations_from_args(args))


def int_list(text: str) -> tuple[int, ...]:
    """``100-119`` or ``100,105,110``."""
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-"))
            return tuple(range(lo, hi + 1))
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a seed list (100-119 or 100,105): {text}") from None


def int_list_text(values: tuple[int, ...]) -> str:
    """``values`` as :func:`int_list` reads them: ``100-119`` for a run, else ``100,105``."""
    if len(values) > 2 and values == tuple(range(values[0], values[-1] + 1)):
        return f"{values[0]}-{values[-1]}"
    return ",".join(str(v) for v in values)


def float_list_text(values: tuple[float, ...]) -> str:
    """``(6.0, 4.0)`` as :func:`angle_list` reads it: ``6,4``."""
    return ",".join(f"{v:g}" for v in values)


class _Help(argparse.RawDescriptionHelpFormatter):
    """A sub-command's help: its examples as written, and every flag's default said by argparse
    (``(default: ...)`` after its help, unless the help says it with ``%(default)``), so that no
    help text restates a value; a flag whose default is ``None`` (its help says what then),
    off or empty says none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("%(default" in text or default is None or default is False or default == ""
                or default is argparse.SUPPRESS
                or not (action.option_strings or action.nargs in ("?", "*"))):
            return text
        shown = "%(default)g" if isinstance(default, float) else "%(default)s"
        return f"{text} (default: {shown})"


class CommandParser(argparse.ArgumentParser):
    """A sub-command's parser, its own flags added when it is first used (parsed, or its help
    or usage shown): a command's flags take their defaults from its typed config, whose module
    (Dask, Rerun, the learner's stack) only that command then imports, never ``cell health``.
    :meth:`complete` adds them now (to look at every command's flags)."""

    def __init__(self, *args, flags: Callable[[argparse.ArgumentParser], None] | None = None,
                 examples: tuple[str, ...] = (), **kwargs):
        super().__init__(*args, **kwargs)
        self._flags = flags
        #: The command's examples, each a ``cell ...`` line (a note after two spaces).
        self.examples = examples

    def complete(self) -> CommandParser:
        flags, self._flags = self._flags, None
        if flags is not None:
            flags(self)
        return self

    def parse_known_args(self, args=None, namespace=None):
        self.complete()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self.complete()
        return super().format_usage()

    def format_help(self) -> str:
        self.complete()
        return super().format_help()


def command(sub, name: str, help_text: str, *examples: str,
            flags: Callable[[argparse.ArgumentParser], None] | None = None,
            bus: Literal["connects", "listens"] | None = "connects",
            notes: str = "") -> CommandParser:
    """The one way a sub-command is built: its one line of ``help_text``, a help that ends
    with its ``examples`` (each a runnable ``cell ...`` line, a note after two spaces) and
    ``notes``, the common bus flags (``bus``: it connects to the cell's endpoint, it listens
    on it, or ``None``: it does not speak on the bus), and its own ``flags``, if any (a
    function that adds them, reading their defaults with :func:`defaults`; called when the
    command is first used: :class:`CommandParser`). ``sub``: the ``cell`` command's
    sub-parsers, made with ``parser_class=CommandParser``."""
    epilog = ("examples:\n" if len(examples) > 1 else "example:\n") + "\n".join(
        f"  {e}" for e in examples) + (f"\n{notes}" if notes else "")
    parser = sub.add_parser(name, help=help_text, epilog=epilog, formatter_class=_Help,
                            flags=flags, examples=examples)
    if bus is not None:
        add_bus_args(parser, listens=bus == "listens")
    return parser


def defaults(of: Callable) -> SimpleNamespace:
    """The defaults of ``of``'s fields (a typed config: a dataclass, a ``default_factory``
    called) or keywords (a class or function), by name: what a flag's default is read from, so
    that it is stated once, where the command's config or code states it."""
    missing = dataclasses.MISSING
    if dataclasses.is_dataclass(of):
        return SimpleNamespace(**{
            f.name: f.default if f.default is not missing else f.default_factory()
            for f in dataclasses.fields(of)
            if f.default is not missing or f.default_factory is not missing})
    return SimpleNamespace(**{n: p.default for n, p in inspect.signature(of).parameters.items()
                              if p.default is not inspect.Parameter.empty})


def read_json(path: str) -> dict:
    try:
        with open(path) as f:
            return json.load(f)
    except OSError as err:
        raise UserError(f"cannot read {path}: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise UserError(f"{path} is not JSON: {err}") from None
