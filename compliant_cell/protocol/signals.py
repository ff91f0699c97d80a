"""How a service process runs until it is told to stop: SIGINT (Ctrl-C) or SIGTERM (a
launcher, ``docker compose stop``), either of which makes it close cleanly and exit 0.

In the lowest tier so that every service's entry point (the sim's, the controllers', the
learner's, the dashboard's, the router's, the launcher's) runs through the one function."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import TypeVar

__all__ = ["serve_until_signal"]

_T = TypeVar("_T")


def serve_until_signal(serve: Callable[[threading.Event], _T], *,
                       on_signal: Callable[[], object] | None = None) -> _T:
    """Run ``serve(stop)`` with SIGINT and SIGTERM setting ``stop`` (then calling
    ``on_signal``, which runs in the main thread between two of its steps, so it must only set
    flags); what ``serve`` returns is returned.

    ``serve`` starts what it serves (with the handlers already in place, so a signal that
    comes as soon as the service is announced still stops it cleanly), runs until ``stop`` is
    set or it ends of its own accord, and may close what it started. The handlers stay in
    place after it returns: a second signal while the caller closes its session sets ``stop``
    again rather than interrupting the close. From the main thread only (Python's rule for
    signal handlers)."""
    stop = threading.Event()

    def handler(_signum, _frame) -> None:
        stop.set()
        if on_signal is not None:
            on_signal()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    return serve(stop)
