"""The wire's reference, read off the models themselves: every key with its message type, and
every message's fields (the name on the wire, the JSON type and its bounds, the default, what it
means), for a client written in any language against the protocol alone.

``cell schema`` prints it as Markdown (``docs/wire.md`` is that output; a test keeps the file in
step with the models) and ``cell schema TYPE`` one message's JSON Schema (draft 2020-12, as
pydantic writes it, with the wire's field names).
"""

from __future__ import annotations

import inspect
import json
import re

from . import messages
from .keys import SCHEMA_VERSION, TOPICS
from .messages import LearnedSummary, Message

__all__ = ["message_types", "json_schema", "markdown"]

def message_types() -> list[type]:
    """Every message type on the wire, in the order of the keys, and the models nested in
    them."""
    out: list[type] = []
    for topic in TOPICS:
        if topic.message not in out:
            out.append(topic.message)
    return [*out, LearnedSummary]


def json_schema(cls: type) -> dict:
    """``cls``'s JSON Schema as a decoder checks it, with the wire's field names."""
    return cls.model_json_schema(by_alias=True, mode="validation")


def _md(text: str) -> str:
    """reStructuredText markup of the docstrings as Markdown."""
    text = re.sub(r":(?:class|meth|func|attr|data|mod):`~?\.*([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def _comments(cls: type) -> dict[str, str]:
    """Each field's comment in ``cls``'s source: the ``#:`` lines above it, or the ``#`` after
    it."""
    out: dict[str, str] = {}
    above: list[str] = []
    for line in inspect.getsource(cls).splitlines():
        stripped = line.strip()
        if stripped.startswith("#:"):
            above.append(stripped[2:].strip())
            continue
        field = re.match(r"\s+(\w+):", line)
        if field and not stripped.startswith(("def ", "@", "return")):
            trailing = line.split("  # ", 1)[1].strip() if "  # " in line else ""
            text = " ".join(above) or trailing
            if text:
                out[field.group(1)] = text
        above = []
    return out


def _bounds(p: dict) -> str:
    marks = (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="),
             ("exclusiveMaximum", "<"))
    return ", ".join(f"{s} {p[k]:g}" for k, s in marks if k in p)


def _type(p: dict, defs: dict) -> str:
    """A field's JSON type in a few words (``p``: its schema)."""
    if "$ref" in p:
        name = p["$ref"].rsplit("/", 1)[1]
        target = defs.get(name, {})
        if "enum" in target:
            return _type(target, defs)
        return f"object `{name}`"
    if "anyOf" in p:
        kinds = [_type(q, defs) for q in p["anyOf"]]
        return " or ".join(sorted(kinds, key=lambda k: k == "null"))
    if "const" in p:
        return f"`{p['const']!r}`".replace("'", '"')
    if "enum" in p:
        return "one of " + ", ".join(f'`"{v}"`' for v in p["enum"])
    kind = p.get("type", "any")
    if kind == "array":
        lo, hi = p.get("minItems"), p.get("maxItems")
        n = (f"{lo}" if lo == hi and lo is not None else
             f"{lo or 0}-{hi}" if hi is not None else f"{lo}+" if lo else "any number of")
        return f"array of {n} {_plural(_type(p.get('items', {}), defs))}"
    if kind == "object":
        extra = p.get("additionalProperties")
        if isinstance(extra, dict) and extra:
            return f"object of {_plural(_type(extra, defs))}"
        return "object"
    if kind == "string":
        lo, hi = p.get("minLength"), p.get("maxLength")
        size = f" ({lo or 0}-{hi} characters)" if hi is not None else ""
        return f"string{size}"
    word = {"integer": "integer", "number": "number", "boolean": "boolean",
            "null": "null"}.get(kind, kind)
    bounds = _bounds(p)
    return f"{word} ({bounds})" if bounds else word


def _plural(kind: str) -> str:
    """``number (>= 0)`` -> ``numbers (>= 0)``, ``array of 3 numbers`` -> ``arrays of ...``."""
    if kind.startswith(("one of", "`")):
        return kind
    first, _, rest = kind.partition(" ")
    return f"{first}s {rest}".rstrip()


def _default(name: str, p: dict, required: set[str]) -> str:
    if name in required:
        return "required"
    if "default" in p:
        return f"`{json.dumps(p['default'])}`"
    return "optional"


def _fields(cls: type, skip: set[str]) -> list[str]:
    schema = json_schema(cls)
    defs = schema.get("$defs", {})
    required = set(schema.get("required", ()))
    notes = _comments(cls)
    by_alias = {f.alias or n: n for n, f in cls.model_fields.items()}
    rows = ["| field | type | default | meaning |", "|---|---|---|---|"]
    for wire, p in schema["properties"].items():
        if wire in skip:
            continue
        rows.append(f"| `{wire}` | {_type(p, defs)} | {_default(wire, p, required)} | "
                    f"{_md(notes.get(by_alias.get(wire, wire), ''))} |")
    return rows


def markdown() -> str:
    """The reference as Markdown (what ``docs/wire.md`` holds)."""
    conventions = messages.__doc__.split("Conventions", 1)[1].split("\n", 1)[1].strip()
    header = json_schema(Message)["properties"]
    lines = [
        "# The wire: keys and messages",
        "",
        "Written by `cell schema` from the models in `compliant_cell/protocol/` (do not edit; a",
        "test checks that this file is what it writes). `cell schema TYPE` prints one message's",
        "JSON Schema.",
        "",
        "Every sample is one JSON object (`application/json`) on a Zenoh key",
        f"`cell/<id>/v{SCHEMA_VERSION}/...`. Decoding is strict: unknown fields, a string or",
        "boolean for a number, arrays of the wrong length and non-finite numbers are refused",
        "(counted by reason, never applied). Floats are written in their shortest exact form.",
        "",
        "Conventions (the same as a Panda driver reports them):",
        "",
        _md(conventions),
        "",
        "## Keys",
        "",
        "| key | message | from -> to | on a full link | largest payload |",
        "|---|---|---|---|---|",
    ]
    for t in TOPICS:
        lines.append(f"| `cell/<id>/v{t.version}/{t.pattern.replace('{arm}', '<arm>')}` | "
                     f"[`{t.message.__name__}`](#{t.message.__name__.lower()}) | "
                     f"{t.flow} | {'waits' if t.lossless else 'drops'} | "
                     f"{t.max_bytes // 1024} KiB |")
    lines += [
        f"| `cell/<id>/v{SCHEMA_VERSION}/alive/<service>` | liveliness token | every service "
        "(`sim`, `master`, `slave`, ...) | | |",
        "",
        "`<arm>` is `master` (the peg) or `slave` (the hole block). A controller announces the",
        "token `alive/<arm>` before an episode starts to be registered for it; the sim takes",
        "commands only from the service registered for that arm.",
        "",
        "## Header (every message)",
        "",
        "| field | type | default | meaning |",
        "|---|---|---|---|",
    ]
    meaning = {
        "schema": f"the message's wire version: {SCHEMA_VERSION}",
        "seq": "a per-publisher counter",
        "tick": "the tick the message belongs to (a command: the tick of the state it answers)",
        "stamp_ns": "simulated time of that tick (ns)",
        "sender": "the publishing service (`sim`, `master`, ...)",
    }
    required = set(json_schema(Message).get("required", ()))
    for wire, p in header.items():
        lines.append(f"| `{wire}` | {_type(p, {})} | {_default(wire, p, required)} | "
                     f"{meaning.get(wire, '')} |")
    for cls in message_types():
        doc = _md(inspect.cleandoc(cls.__doc__ or ""))
        lines += ["", f"## {cls.__name__}", "", doc, ""]
        if cls is LearnedSummary:
            lines += ["(nested in `LearnedParams`, no header)", ""]
        lines += _fields(cls, set(header) if issubclass(cls, Message) else set())
    lines += ["", "An event's `kind` is one of: " + ", ".join(
        f"`{k.value}`" for k in messages.EventKind) + ". `finished` carries the episode's "
        "summary in `detail` (its fields: `cell schema EpisodeSummary`).", ""]
    return "\n".join(lines)
