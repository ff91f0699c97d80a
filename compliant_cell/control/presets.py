"""The configurations as data, one table (:data:`CONFIGS`): A-E of the paper (Section IV,
Table I), F (its future work), the cases of its Section III-A analysis with the paper's
prediction of each (:data:`ANALYSIS_CASES`), and configurations of one's own from a file
(:func:`load_configurations`) or from the command's flags; and the parameters they give each arm.

The task's axes are the ones the paper learned from its demonstration: motion along tool z,
compliance in translation along tool x and in rotation about tool y (:data:`PAPER_AXES`), until
the learner provides its own (``Axes``). A configuration makes an arm compliant along the task's
axes or along axes of its own in that arm's tool frame (:data:`Compliance`).
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydantic import ValidationError

from ..protocol.errors import UserError
from ..protocol.messages import ARMS, COCS, LearnedSummary
from .gains import CELL_GAINS, Gains

__all__ = ["Axes", "PAPER_AXES", "Compliance", "PREDICTIONS", "compliant_axes", "ArmSetup",
           "Configuration", "CONFIGS", "PAPER_CONFIGS", "ANALYSIS_CASES", "ANALYSIS_ANGLES",
           "find_configuration", "with_configurations", "configurations_named",
           "configuration_from_mapping", "load_configurations", "arm_params"]


@dataclass(frozen=True)
class Axes:
    """Learned (or given) task axes in the tool frame: unit direction of motion, the
    compliant translation and rotation axes, and the speed along the direction (m/s; ``None``:
    the gains' speed)."""

    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    translation: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0),)
    rotation: tuple[tuple[float, float, float], ...] = ((0.0, 1.0, 0.0),)
    speed: float | None = None

    @classmethod
    def from_learned(cls, learned: object) -> Axes:
        """The axes of a learner result (``cell learn --json``, read from JSON): its shape is
        the learner's own (:class:`~compliant_cell.protocol.messages.LearnedSummary`, the
        fields ``cell learn`` adds beside), its axes unit vectors and its speed positive;
        ``UserError`` saying what is not. The controllers have no rotation feed-forward: a
        learned desired rotation is refused, not silently dropped."""
        if not isinstance(learned, dict):
            raise UserError(f"not a learner result: a JSON object, not {_json_kind(learned)}")
        try:
            summary = LearnedSummary.model_validate(
                {k: v for k, v in learned.items() if k in LearnedSummary.model_fields},
                strict=True)
        except ValidationError as err:
            first = err.errors(include_input=False)[0]
            where = ".".join(str(p) for p in first["loc"])
            more = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
            raise UserError(f"not a learner result: {where}: {first['msg']}{more}") from None
        if summary.rotation_direction is not None:
            raise UserError("the demonstration taught a desired rotation, which these "
                            "controllers cannot follow (no rotation feed-forward)")
        for name, vectors in (("direction", [summary.direction]),
                              ("compliant_translation", summary.compliant_translation),
                              ("compliant_rotation", summary.compliant_rotation)):
            if any(abs(np.linalg.norm(v) - 1.0) > 1e-3 for v in vectors):
                raise UserError(f"not a learner result: {name} is not a unit vector")
        if summary.speed_mps <= 0:
            raise UserError(f"not a learner result: speed_mps must be > 0, got "
                            f"{summary.speed_mps}")
        return cls(direction=tuple(summary.direction),
                   translation=tuple(tuple(a) for a in summary.compliant_translation),
                   rotation=tuple(tuple(a) for a in summary.compliant_rotation),
                   speed=summary.speed_mps)


def _json_kind(value: object) -> str:
    """What a JSON value is, in JSON's words (``an array``, ``null``...)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    kinds = ((str, "a string"), ((int, float), "a number"), (list, "an array"))
    return next((word for types, word in kinds if isinstance(value, types)),
                type(value).__name__)


PAPER_AXES = Axes()

#: One kind of an arm's compliance (in translation, or in rotation): ``False`` none, ``True``
#: the task's axes (:class:`Axes`: the paper's, or learned), or unit vectors of that arm's tool
#: frame (TCS) at its CoC, mutually orthogonal.
Compliance = bool | tuple[tuple[float, float, float], ...]

#: What the paper's Section III-A predicts of a configuration: the alignment completes
#: (``aligns``: the cell's ``success``) or it does not (``jams``: any other outcome).
PREDICTIONS = ("aligns", "jams")

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_+-]{0,39}")


def compliant_axes(value: object) -> Compliance:
    """``value`` as a :data:`Compliance`: a bool as it is, or a sequence of axes (each three
    finite numbers, not zero), each made a unit vector; ``ValueError`` saying what is wrong.
    The axes must be mutually orthogonal: each one's stiffness is taken out of ``stiff * I``
    along it, so two that are not would leave a stiffness that is not positive semi-definite
    (the controllers refuse such parameters)."""
    if isinstance(value, bool):
        return value
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise UserError(f"axes are a list of [x, y, z], not {value!r}")
    units = []
    for axis in value:
        if isinstance(axis, (str, bytes)) or not isinstance(axis, Sequence) or any(
                isinstance(x, bool) or not isinstance(x, (int, float)) for x in axis):
            raise UserError(f"an axis is three numbers [x, y, z], not {axis!r}")
        if len(axis) != 3:
            raise UserError(f"an axis is three numbers [x, y, z], got {len(axis)}: "
                            f"{list(axis)}")
        a = np.asarray(axis, dtype=float)
        if not np.all(np.isfinite(a)):
            raise UserError(f"axis {list(axis)} is not finite")
        norm = float(np.linalg.norm(a))
        if norm < 1e-9:
            raise UserError(f"axis {list(axis)} is zero: it has no direction")
        units.append(a / norm)
    for i, a in enumerate(units):
        for b in units[i + 1:]:
            if abs(float(a @ b)) > 1e-6:
                raise UserError(f"axes {a.round(4).tolist()} and {b.round(4).tolist()} are "
                                f"not orthogonal")
    return tuple((float(a[0]), float(a[1]), float(a[2])) for a in units)


@dataclass(frozen=True)
class ArmSetup:
    """One arm in a configuration: its centre of compliance (``wrist``, ``tooltip`` or
    ``other_tooltip``: the point of its hand at the other arm's tooltip), its compliance in
    translation and in rotation (:data:`Compliance`: none, the task's axes or axes of its own),
    whether it moves along the task's direction, and whether it publishes its tooltip (for an
    other arm whose CoC is ``other_tooltip``)."""

    coc: str = "tooltip"
    compliant_translation: Compliance = False
    compliant_rotation: Compliance = False
    moves: bool = False
    publish_tooltip: bool = False

    def __post_init__(self) -> None:
        if self.coc not in COCS:
            raise UserError(f"unknown CoC {self.coc!r}: one of {', '.join(COCS)}")
        for kind in ("translation", "rotation"):
            try:
                axes = compliant_axes(getattr(self, f"compliant_{kind}"))
            except ValueError as err:
                raise UserError(f"{kind}: {err}") from None
            object.__setattr__(self, f"compliant_{kind}", axes)

    def describe(self) -> str:
        """In words: its CoC, what is compliant along which axes, whether it moves."""
        parts = [f"CoC {self.coc}"]
        for kind, c in (("translation", self.compliant_translation),
                        ("rotation", self.compliant_rotation)):
            if c is True:
                parts.append(f"compliant in {kind} (the task's axes)")
            elif c:
                parts.append(f"compliant in {kind} ({', '.join(str(list(a)) for a in c)})")
        if len(parts) == 1:
            parts.append("stiff")
        return ", ".join(parts + (["moving"] if self.moves else []))


@dataclass(frozen=True)
class Configuration:
    """An assignment of compliance to the two arms, by name: each arm's :class:`ArmSetup`,
    where it comes from (``source``: the paper's table, figure or section; ``None``: one's own)
    and what the paper's Section III-A predicts of it (``prediction``: one of
    :data:`PREDICTIONS`; ``None``: no prediction). Refused (``ValueError``): a name that is not
    a word of letters, digits, ``_``, ``+`` and ``-``, an unknown prediction, a CoC at the other
    arm's tooltip that the other arm does not publish. (Neither arm moving is a configuration
    too: a demonstration's, whose master a teleoperation leader moves; one of one's own must
    have an arm moving, :func:`configuration_from_mapping`.)"""

    name: str
    description: str
    master: ArmSetup
    slave: ArmSetup = field(default_factory=ArmSetup)
    source: str | None = None
    prediction: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise UserError(f"configuration name {self.name!r}: up to 40 letters, digits, _, + "
                            f"and -, from a letter or digit")
        if self.prediction is not None and self.prediction not in PREDICTIONS:
            raise UserError(f"configuration {self.name}: prediction {self.prediction!r} is not "
                            f"one of {', '.join(PREDICTIONS)}")
        for arm, other in (("master", self.slave), ("slave", self.master)):
            if self.arm(arm).coc == "other_tooltip" and not other.publish_tooltip:
                raise UserError(f"configuration {self.name}: the {arm}'s CoC is the other "
                                f"arm's tooltip, which that arm does not publish")

    def arm(self, arm: str) -> ArmSetup:
        return self.master if arm == "master" else self.slave


CONFIGS: dict[str, Configuration] = {c.name: c for c in (
    Configuration("A", "master compliant in translation and rotation at the wrist",
                  ArmSetup("wrist", True, True, moves=True), source="Table I"),
    Configuration("B", "master compliant in translation and rotation at the tooltip",
                  ArmSetup("tooltip", True, True, moves=True), source="Table I"),
    Configuration("C", "slave compliant in translation and rotation at the tooltip",
                  ArmSetup("tooltip", moves=True), ArmSetup("tooltip", True, True),
                  source="Table I"),
    Configuration("D", "both compliant in rotation only, at the tooltip",
                  ArmSetup("tooltip", False, True, moves=True), ArmSetup("tooltip", False, True),
                  source="Table I"),
    Configuration("E", "both compliant in translation and rotation at the tooltip",
                  ArmSetup("tooltip", True, True, moves=True), ArmSetup("tooltip", True, True),
                  source="Table I"),
    # the paper's future work: the slave's CoC follows the master's tooltip during the motion
    Configuration("F", "as E, the slave's CoC following the master's tooltip",
                  ArmSetup("tooltip", True, True, moves=True, publish_tooltip=True),
                  ArmSetup("other_tooltip", True, True), source="Sec. V (future work)"),
    # Section III-A's analysis: one arm compliant in rotation only (the other stiff), then both
    # in rotation only and both in translation only; the master moves in every case
    Configuration("M-rot-wrist", "master compliant in rotation only at its wrist, slave stiff: "
                  "the tool can only rotate to Fig. 3d's pose, so it jams",
                  ArmSetup("wrist", False, True, moves=True), source="Fig. 3d",
                  prediction="jams"),
    Configuration("M-rot-tip", "master compliant in rotation only at its tooltip, slave stiff: "
                  "the tip is already in the hole, rotation alone aligns",
                  ArmSetup("tooltip", False, True, moves=True), source="Fig. 3b",
                  prediction="aligns"),
    Configuration("S-rot-tip", "slave compliant in rotation only at its tooltip, master stiff "
                  "and moving: the slave rotates about its mouth into line",
                  ArmSetup("tooltip", moves=True), ArmSetup("tooltip", False, True),
                  source="Fig. 3c", prediction="aligns"),
    Configuration("S-rot-wrist", "slave compliant in rotation only at its wrist, master stiff "
                  "and moving: the slave can only rotate to Fig. 3e's pose, so it jams",
                  ArmSetup("tooltip", moves=True), ArmSetup("wrist", False, True),
                  source="Fig. 3e", prediction="jams"),
    Configuration("MS-rot-wrist", "both compliant in rotation only at the wrist: \"the missing "
                  "compliance in translation is compensated\"",
                  ArmSetup("wrist", False, True, moves=True), ArmSetup("wrist", False, True),
                  source="Sec. III-A-2", prediction="aligns"),
    Configuration("MS-trans", "both compliant in translation only, at the tooltip (the paper: "
                  "\"not enough ... in any CoC unless the rotations are already aligned\"; the "
                  "tooltip is the CoC run here)",
                  ArmSetup("tooltip", True, False, moves=True), ArmSetup("tooltip", True, False),
                  source="Sec. III-A-2", prediction="jams"),
)}

#: The paper's configurations (Table I's A-E and F, its future work), in order.
PAPER_CONFIGS = ("A", "B", "C", "D", "E", "F")
#: Section III-A's cases: the configurations with a prediction, in order.
ANALYSIS_CASES = tuple(n for n, c in CONFIGS.items() if c.prediction is not None)
#: The initial errors the analysis cases run at (deg, each in both directions): 4-12 in 2 deg
#: steps, the range of the paper's Table I and a little beyond.
ANALYSIS_ANGLES = (4.0, 6.0, 8.0, 10.0, 12.0)


def find_configuration(name: str, table: Mapping[str, Configuration] = CONFIGS
                       ) -> Configuration:
    """The configuration called ``name`` in ``table``, whatever its letters' case
    (:func:`with_configurations` keeps names apart by more than case); ``ValueError`` naming
    the table's otherwise."""
    if name in table:
        return table[name]
    folded = {n.casefold(): c for n, c in table.items()}
    if name.casefold() in folded:
        return folded[name.casefold()]
    raise UserError(f"unknown configuration {name!r}: one of {', '.join(table)}")


def with_configurations(extra: Iterable[Configuration],
                        table: Mapping[str, Configuration] = CONFIGS
                        ) -> dict[str, Configuration]:
    """``table`` (the built-in one by default) with ``extra`` added; a name that is already
    there (in any case) is refused, so a name always means one assignment of compliance."""
    out = dict(table)
    for c in extra:
        taken = next((n for n in out if n.casefold() == c.name.casefold()), None)
        if taken is not None:
            built_in = " built-in" if taken in CONFIGS else ""
            raise UserError(f"configuration {c.name!r}: the name of a{built_in} configuration "
                            f"({taken}) already")
        out[c.name] = c
    return out


def configurations_named(names: Iterable[str], custom: Iterable[Configuration] = ()
                         ) -> dict[str, Configuration]:
    """The configurations ``names`` names exactly, in their order, from the built-in table and
    ``custom`` (:func:`with_configurations`); ``ValueError`` naming those it has not (or
    saying none was named)."""
    names = tuple(names)
    table = with_configurations(custom)
    unknown = [n for n in names if n not in table]
    if unknown or not names:
        raise UserError(f"unknown configuration(s) {unknown}: from {', '.join(table)}")
    return {n: table[n] for n in names}


_ENTRY_KEYS = ("description", "source", "prediction", "master", "slave")
_ARM_KEYS = ("coc", "translation", "rotation", "moves")


def _known(entry: Mapping, keys: tuple[str, ...], where: str) -> None:
    unknown = [k for k in entry if k not in keys]
    if unknown:
        raise UserError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(keys)})")


def _compliance_word(value: object) -> object:
    """A file's or a flag's compliance: ``none``, ``task``, one axis or a list of axes."""
    if value == "none":
        return False
    if value == "task":
        return True
    if isinstance(value, (list, tuple)) and value and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
        return (value,)  # one axis
    if isinstance(value, (list, tuple)):
        return value
    raise UserError(f"'none', 'task' or a list of axes [x, y, z], not {value!r}")


def configuration_from_mapping(name: str, entry: object) -> Configuration:
    """A configuration of one's own from a table of a configurations file (or of the
    command's flags): the keys ``description``, ``source``, ``prediction`` (``aligns`` or
    ``jams``), and per arm (``master``, ``slave``; an arm left out is stiff at its tooltip and
    still) ``coc`` (default ``tooltip``), ``translation`` and ``rotation`` (``none``, the
    default; ``task``: the task's axes, the paper's or learned; or axes ``[x, y, z]`` of that
    arm's tool frame) and ``moves`` (default: the master moves, the slave does not; one of them
    must). An arm whose CoC is ``other_tooltip`` has the other arm publish its tooltip.
    ``ValueError`` naming the key at fault, an unknown one included."""
    if not isinstance(entry, Mapping):
        raise UserError(f"{name}: a table of {', '.join(_ENTRY_KEYS)}, not {entry!r}")
    _known(entry, _ENTRY_KEYS, name)
    arms: dict[str, dict] = {}
    for arm in ARMS:
        spec = entry.get(arm, {})
        where = f"{name}.{arm}"
        if not isinstance(spec, Mapping):
            raise UserError(f"{where}: a table of {', '.join(_ARM_KEYS)}, not {spec!r}")
        _known(spec, _ARM_KEYS, where)
        moves = spec.get("moves", arm == "master")
        if not isinstance(moves, bool):
            raise UserError(f"{where}.moves: true or false, not {moves!r}")
        fields = {"coc": spec.get("coc", "tooltip"), "moves": moves}
        for kind in ("translation", "rotation"):
            try:
                fields[f"compliant_{kind}"] = compliant_axes(
                    _compliance_word(spec.get(kind, "none")))
            except ValueError as err:
                raise UserError(f"{where}.{kind}: {err}") from None
        arms[arm] = fields
    if not (arms["master"]["moves"] or arms["slave"]["moves"]):
        raise UserError(f"{name}: no arm moves (moves = true on the master or the slave)")
    for arm, other in (("master", "slave"), ("slave", "master")):
        arms[other]["publish_tooltip"] = arms[arm]["coc"] == "other_tooltip"
    setups = {}
    for arm in ARMS:
        try:
            setups[arm] = ArmSetup(**arms[arm])
        except ValueError as err:
            raise UserError(f"{name}.{arm}: {err}") from None
    texts = {}
    for key in ("description", "source", "prediction"):
        value = entry.get(key)
        if value is not None and not isinstance(value, str):
            raise UserError(f"{name}.{key}: a string, not {value!r}")
        texts[key] = value
    description = texts["description"] or "; ".join(
        f"{arm} {setups[arm].describe()}" for arm in ARMS)
    return Configuration(name, description, setups["master"], setups["slave"],
                         source=texts["source"], prediction=texts["prediction"])


def load_configurations(path: str) -> dict[str, Configuration]:
    """The configurations of a file, by name: TOML (``.toml``, ``tomllib``) or YAML (``.yaml``,
    ``.yml``, ``yaml.safe_load``), one table per configuration (:func:`configuration_from_mapping`).
    A name of the built-in table (or two of the file's differing only in case) is refused;
    every refusal is one ``ValueError`` line naming the file."""
    suffix = Path(path).suffix.lower()
    if suffix not in (".toml", ".yaml", ".yml"):
        raise UserError(f"{path}: a configurations file is .toml, .yaml or .yml")
    try:
        with open(path, "rb") as f:
            if suffix == ".toml":
                data = tomllib.load(f)
            else:
                data = yaml.safe_load(f)
    except OSError as err:
        raise UserError(f"cannot read {path}: {err.strerror}") from None
    except (tomllib.TOMLDecodeError, yaml.YAMLError) as err:
        kind = "TOML" if suffix == ".toml" else "YAML"
        raise UserError(f"{path} is not {kind}: {' '.join(str(err).split())}") from None
    if not isinstance(data, Mapping) or not data:
        raise UserError(f"{path}: no configuration in it (one table per configuration, by "
                        f"name)")
    try:
        found = [configuration_from_mapping(str(name), entry) for name, entry in data.items()]
        with_configurations(found)  # every name new, and the file's own apart by more than case
    except ValueError as err:
        raise UserError(f"{path}: {err}") from None
    return {c.name: c for c in found}


def arm_params(config: Configuration, arm: str, axes: Axes = PAPER_AXES,
               gains: Gains = CELL_GAINS) -> dict:
    """The :class:`~compliant_cell.protocol.ImpedanceParams` fields of ``arm`` in ``config``
    (:meth:`Gains.params`: checked, ``UserError`` naming the field at fault).

    Both arms use the same matrices, each in its own tool frame (paper section III-B).
    """
    return gains.params(config.arm(arm), axes)
