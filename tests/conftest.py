"""Every test's sessions and service processes authenticate with one set of credentials of the
test run (``CELL_KEYS``, inherited by child processes), written before any test starts.

The lanes, decided here (files need not move): each test gets exactly one of the markers
``unit``, ``integration`` or ``deploy`` (``make test`` runs them all, ``make test-fast`` the
unit lane, ``pytest -m integration`` or ``-m deploy`` one of the others):

- ``deploy``: the files of :data:`DEPLOY_FILES` (the compose file, Docker compose, network
  namespaces, two routers; ``compose`` marks those ``make compose-test`` runs). Not marked
  ``integration`` in their files, so that ``-m integration`` is that lane alone.
- ``integration``: marked ``integration`` in its file (``pytestmark`` or a decorator), or named
  in :data:`INTEGRATION`: it starts processes, opens real Zenoh sessions on loopback, or runs
  the cell in real time.
- ``unit``: every other test, a new file's too: in one process, no network, no wall clock. In
  a unit-lane run (``-m unit``) such a test that starts a process or opens a Zenoh session
  fails, saying how to move it.
"""

from __future__ import annotations

import atexit
import multiprocessing.process
import os
import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest

from compliant_cell.protocol.acl import ensure_keys

if "CELL_KEYS" not in os.environ:
    _KEYS = tempfile.mkdtemp(prefix="cell-test-keys-")
    atexit.register(shutil.rmtree, _KEYS, ignore_errors=True)
    os.environ["CELL_KEYS"] = ensure_keys(_KEYS).as_posix()

LANES = {
    "unit": "in one process, no network, no wall clock (make test-fast)",
    "integration": "real processes, real Zenoh sessions on loopback, or the cell in real time",
    "deploy": "the compose file, docker compose, network namespaces, two routers",
}
DEPLOY_FILES = {"test_deploy.py", "test_compose.py"}
#: Tests in files otherwise of the unit lane, by ``file::name``, and what takes them out of it.
INTEGRATION = {
    "test_cli.py::test_cannot_reach_says_what_without_zenohs_build_path": "a Zenoh session",
    "test_cli.py::test_a_childs_half_line_does_not_take_the_launchers_next": "a process",
    "test_cli.py::test_a_command_imports_only_its_own_stack": "a process (a fresh interpreter)",
    "test_motion.py::test_drivers_eye_realtime_configurations_a_to_f": "six episodes in real "
                                                                       "time",
    "test_motion.py::test_the_reset_is_its_own_phase_in_the_recording": "a process (rerun)",
    "test_placement.py::test_a_pinned_sim_runs_every_thread_on_its_cpu": "a process",
    "test_placement.py::test_cell_run_pins_only_what_it_starts": "a process",
    "test_protocol.py::test_a_zenoh_session_closes_after_its_running_callbacks_and_opens_with_"
    "a_deadline": "Zenoh sessions",
    "test_provenance.py::test_parameters_changed_mid_episode_over_processes_are_named_and_"
    "marked": "the cell's processes",
    "test_teleop.py::test_truncated_or_corrupt_files_are_errors_naming_the_file": "a process",
}


def pytest_configure(config: pytest.Config) -> None:
    for lane, what in LANES.items():
        if lane != "integration":  # registered in pyproject.toml
            config.addinivalue_line("markers", f"{lane}: lane: {what}")


def lane(item: pytest.Item) -> str:
    if item.path.name in DEPLOY_FILES:
        return "deploy"
    if (item.get_closest_marker("integration")
            or f"{item.path.name}::{item.originalname}" in INTEGRATION):
        return "integration"
    return "unit"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        item.add_marker(lane(item))
    modules = {item.path.name: item.module for item in items if hasattr(item, "module")}
    stale = [name for name in INTEGRATION if (file := name.split("::")[0]) in modules
             and not hasattr(modules[file], name.split("::")[1])]
    if stale:
        raise pytest.UsageError(f"tests/conftest.py's INTEGRATION names no test: {stale}")


def _refused(what: str) -> RuntimeError:
    return RuntimeError(f"a unit-lane test {what}: mark it integration (or deploy) in its "
                        f"file, or name it in tests/conftest.py's INTEGRATION")


def _refuse(what: str):
    def refuse(*_args, **_kwargs):
        raise _refused(what)
    return refuse


_POPEN = subprocess.Popen.__init__
#: The programs of the project's stack: Python, cell, rerun, dask, ...
_BIN = Path(sys.executable).parent


def _popen(self, args, *rest, **kwargs):
    """A process of the project's stack is refused; a system tool a library runs (``uname``
    for ``platform.processor()``) is not."""
    first = args.split()[0] if isinstance(args, str) else args[0]
    name = Path(first).name
    if name.startswith("python") or (_BIN / name).exists():
        raise _refused(f"starts a process ({name})")
    return _POPEN(self, args, *rest, **kwargs)


@contextmanager
def _unit_guard(item: pytest.Item):
    """In a unit-lane run, a unit test may start no process and open no Zenoh session."""
    if "unit" not in (item.config.option.markexpr or "") or lane(item) != "unit":
        yield
        return
    import zenoh

    patches = [(subprocess.Popen, "__init__", _popen),
               (multiprocessing.process.BaseProcess, "start", _refuse("starts a process")),
               (zenoh, "open", _refuse("opens a Zenoh session"))]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    for owner, name, stand_in in patches:
        setattr(owner, name, stand_in)
    try:
        yield
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item):
    with _unit_guard(item):
        return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):
    with _unit_guard(item):
        return (yield)
