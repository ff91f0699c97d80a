"""Every test's sessions and service processes authenticate with one set of credentials of the
test run (``CELL_KEYS``, inherited by child processes), written before any test starts."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

from compliant_cell.protocol.acl import ensure_keys

if "CELL_KEYS" not in os.environ:
    _KEYS = tempfile.mkdtemp(prefix="cell-test-keys-")
    atexit.register(shutil.rmtree, _KEYS, ignore_errors=True)
    os.environ["CELL_KEYS"] = ensure_keys(_KEYS).as_posix()
