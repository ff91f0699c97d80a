"""The one error type of a refusal a user can act on.

A :class:`UserError` says what in the user's input (a flag, a combination of flags, a file's
contents, a workspace or endpoint the command cannot use) is refused and why; the ``cell``
command prints it as one line and exits with status 2. Any other exception is a bug and keeps
its traceback. It lives in the lowest tier so that every package can raise it; it is a
``ValueError``, so code that catches bad values (a service refusing a request) catches it too.
Where a user's file is parsed with pydantic (``control.presets.Axes.from_learned``), the
``ValidationError`` becomes a ``UserError`` there.
"""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(ValueError):
    """A refusal of the user's input: the message says what to change."""
