"""Children that die with their launcher: whatever ends it (Ctrl-C, a crash, SIGKILL), no
service process of a ``cell up``, ``cell run``, ``cell demo`` or ``cell paper`` outlives it.

A launcher stops its children itself when it can (SIGTERM, then SIGKILL after a grace period);
for when it cannot, each child asks the kernel for ``SIGKILL`` when its parent dies
(``prctl(PR_SET_PDEATHSIG)``, Linux). Elsewhere the children only have the launcher's own stop.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["die_with_parent"]

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent():
    """A ``preexec_fn`` for :class:`subprocess.Popen`: the child gets ``SIGKILL`` when the
    thread that started it exits (start children from the launcher's main thread). ``None``
    where the kernel has no such request."""
    if not sys.platform.startswith("linux"):
        return None
    parent = os.getpid()
    libc = ctypes.CDLL(None, use_errno=True)

    def preexec() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the request: follow it now
            os.kill(os.getpid(), signal.SIGKILL)

    return preexec
