"""The one codec of the wire: JSON through pydantic.

Chosen by measurement (``bench/lockstep.py``): encoding plus validating an ``ArmState`` costs a
few microseconds, far below the Zenoh round trip (~100 us on loopback), and any Zenoh client in
any language can read it. Python's shortest round-trip float repr makes it lossless, which the
bit-for-bit equality of Zenoh and in-memory runs relies on.

:func:`decode` turns every way a sample can be bad into a :class:`BadMessage` with a short
``reason`` from :data:`REASONS`, so services count rejections by kind.
"""

from __future__ import annotations

from typing import TypeVar

from pydantic import ValidationError

from .messages import Message

__all__ = ["ENCODING", "REASONS", "BadMessage", "encode", "decode"]

ENCODING = "application/json"

#: Every rejection reason a service may count. Decoding produces the first five; the rest are
#: decided by the receiving service (see ``sim_cell.service``).
REASONS = (
    "malformed",  # not JSON, or not an object of the expected shape
    "wrong_length",  # an array of the wrong length
    "non_finite",  # NaN or infinity
    "schema_version",  # a schema version this build does not speak
    "invalid",  # any other field check (unknown field, wrong type, out of range)
    "unknown_sender",  # a command from a service not registered for that arm
    "stale_tick",  # a command for a tick already stepped
    "future_tick",  # a command for a tick not yet published
    "future_episode",  # a command naming an episode not begun
    "duplicate",  # a second command for the same tick
    "wrong_arm",  # a message whose arm field disagrees with its key
    "too_large",  # a payload over its key's size limit, refused before decoding
    "flood",  # a request while too many of its kind wait already (bounded queues)
    "callback_error",  # the receiving service failed on it (a bug: logged with its traceback)
)

M = TypeVar("M", bound=Message)


class BadMessage(ValueError):
    """A sample that cannot be accepted; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def encode(msg: Message) -> bytes:
    return msg.model_dump_json(by_alias=True).encode()


def _reason(err: ValidationError) -> str:
    kinds = {(e["type"], e["loc"][:1]) for e in err.errors()}
    types = {t for t, _ in kinds}
    if "json_invalid" in types or "model_type" in types or "dict_type" in types:
        return "malformed"
    if any(loc == ("schema",) for _, loc in kinds):
        return "schema_version"
    if types & {"too_short", "too_long"}:
        return "wrong_length"
    if "finite_number" in types:
        return "non_finite"
    return "invalid"


def decode(data: bytes, cls: type[M]) -> M:
    """Parse and validate ``data`` as ``cls``; raise :class:`BadMessage` if it is not one."""
    try:
        # strict: no string or boolean becomes a number (values a service builds in Python,
        # numpy scalars among them, are validated as usual)
        return cls.model_validate_json(data, strict=True)
    except ValidationError as err:
        try:
            first = err.errors(include_input=False)[0]
            loc = ".".join(str(p) for p in first["loc"])[:200] or "<root>"
            reason, detail = _reason(err), f"{loc}: {first['msg'][:200]}"
        except RecursionError:  # an error about a deeply nested value
            reason, detail = "malformed", "nested too deeply"
        raise BadMessage(reason, detail) from None
    except (RecursionError, ValueError, TypeError) as err:  # nothing malformed may escape
        raise BadMessage("malformed", f"{type(err).__name__}") from None
