"""The README's tour, as written: every ``cell`` command in it parses with the real command
line, and the steps that run in one process here (fused episodes, a configuration file, a
bounded sweep) run exactly as written and succeed. The steps that need processes, containers
or machines run in the tests named beside them:

- step 1 over processes, step 2's recording: ``tests/test_episode.py``, ``tests/test_dashboard.py``;
- step 3, one's own controller in the master's place: ``tests/test_deploy.py``;
- step 6, ``docker compose up``: ``tests/test_compose.py`` (``make compose-test``);
- step 7, several machines: ``tests/test_deploy.py``'s network namespaces.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from compliant_cell.cli import build_parser

from procs import CELL

ROOT = Path(__file__).resolve().parent.parent


def _tour_commands() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    tour = text[text.index("## A tour in ten minutes"):text.index("## The services")]
    commands = []
    for block in re.findall(r"```\n(.*?)```", tour, flags=re.S):
        for line in block.splitlines():
            line = re.sub(r"^[AB]\$ ", "", line.split("  #")[0]).strip()
            if line.startswith("cell "):
                commands.append(shlex.split(line)[1:])
    return commands


TOUR = _tour_commands()


def test_the_tour_has_its_steps():
    assert len(TOUR) >= 12
    assert {argv[0] for argv in TOUR} >= {"run", "dashboard", "up", "sweep", "router", "sim",
                                          "controller"}
    assert (ROOT / "examples" / "minimal_controller.py").is_file()
    assert (ROOT / "examples" / "configurations.toml").is_file()


@pytest.mark.parametrize("argv", TOUR, ids=lambda a: " ".join(a)[:60])
def test_every_tour_command_parses(argv):
    build_parser().parse_args(argv)


def _run(argv: list[str]) -> subprocess.CompletedProcess:
    out = subprocess.run(CELL + argv, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert out.returncode == 0, (argv, out.stderr[-2000:])
    return out


@pytest.mark.integration
def test_the_tours_one_process_steps_run_as_written():
    fused = [a for a in TOUR if a[0] == "run" and "--fused" in a]
    sweeps = [a for a in TOUR if a[0] == "sweep"]
    assert len(fused) == 3 and len(sweeps) == 2
    for argv in fused:
        out = _run(argv)
        if "--json" in argv:
            assert json.loads(out.stdout)["outcome"] == "success"
        else:
            assert "SUCCESS" in out.stdout
    out = _run(sweeps[0])
    assert "Table I" in out.stdout
