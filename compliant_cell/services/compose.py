"""``cell compose``: ``docker-compose.yml`` written from the launcher's :data:`SERVICES` table.

One image (``Dockerfile``, entry point ``cell``), one compose service per process and a Zenoh
router they all connect to. Cell id and endpoints come from the environment (``CELL_ID``,
``CELL_MODE``, ``CELL_CONNECT``, ``CELL_LISTEN``: the flags' defaults read them), files go to the
``cell-data`` volume at ``/data`` (every service's working directory, so the learner reads the
teleoperation's file at the path it announces), health checks ask the router whether the
service's liveliness token is there (``cell health``), and each service starts once the ones it
needs are healthy. Credentials (``compliant_cell.protocol.acl``) live in the volume too, at
``/data/keys``: the router writes them when it first starts, every other service reads its own
there; the router's port is published on the host's loopback only unless ``CELL_ROUTER_BIND``
says otherwise. ``tests/test_deploy.py`` checks the committed file is what this writes.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from .launcher import SERVICES, ServiceSpec

__all__ = ["ComposeRun", "compose_dict", "compose_text", "compose_main", "ROUTER_PORT", "IMAGE"]

IMAGE = "compliant-cell:0.1.0"
ROUTER_PORT = 7447
DATA = "/data"
HEADER = ("# Written by `cell compose` from the service table in compliant_cell/services/"
          "launcher.py:\n# edit that table, then run `cell compose` (a test checks this file "
          "is what it writes).\n# Start: docker build --network host -t compliant-cell:0.1.0 . && "
          "docker compose up -d\n# (or docker compose up --build where the default build network "
          "reaches PyPI); set CELL_ID\n# in .env or the shell to name the cell, CELL_ROUTER_PORT "
          "for the host's port of the router\n# (CELL_ROUTER_BIND=0.0.0.0 to publish it beyond "
          "this host). Credentials: /data/keys in the\n# cell-data volume, written by the router "
          "at its first start (never commit them).\n")


def _environment(spec: ServiceSpec) -> dict[str, str]:
    env = {"CELL_ID": "${CELL_ID:-default}", "CELL_KEYS": f"{DATA}/keys"}
    if spec.name == "router":  # routers of other machines: CELL_ROUTER_PEERS=tcp/host:7447
        env.update(CELL_MODE="router", CELL_LISTEN=f"tcp/0.0.0.0:{ROUTER_PORT}",
                   CELL_CONNECT="${CELL_ROUTER_PEERS:-}")
    else:
        env.update(CELL_MODE="client", CELL_CONNECT=f"tcp/router:{ROUTER_PORT}", CELL_LISTEN="")
    return env


def _service(spec: ServiceSpec) -> dict:
    svc: dict = {"image": IMAGE, "build": "."}  # one image: built once, cached for the rest
    svc.update({
        "entrypoint": ["cell"],
        "command": [*spec.args, *spec.deployed_args],
        "working_dir": DATA,
        "environment": _environment(spec),
        "volumes": [f"cell-data:{DATA}"],
    })
    if spec.name == "router":
        # the host's port: CELL_ROUTER_PORT (a test picks a free one)
        svc["ports"] = [f"${{CELL_ROUTER_BIND:-127.0.0.1}}:${{CELL_ROUTER_PORT:-{ROUTER_PORT}}}:"
                        f"{ROUTER_PORT}"]
    if spec.after:
        svc["depends_on"] = {name: {"condition": "service_healthy"} for name in spec.after}
    if spec.one_shot:
        svc["restart"] = "no"
    else:
        check = ["CMD", "cell", "health", spec.name]
        if spec.name == "router":
            check += ["--connect", f"tcp/127.0.0.1:{ROUTER_PORT}"]
        svc["healthcheck"] = {"test": check, "interval": "5s", "timeout": "15s", "retries": 12,
                              "start_period": "20s"}
        svc["restart"] = "unless-stopped"
    svc["labels"] = {"org.compliant-cell.role": spec.role}
    return svc


def compose_dict() -> dict:
    return {"name": "compliant-cell",
            "services": {spec.name: _service(spec) for spec in SERVICES},
            "volumes": {"cell-data": {}}}


def compose_text() -> str:
    return HEADER + yaml.safe_dump(compose_dict(), sort_keys=False, width=100,
                                   default_flow_style=None)


@dataclass(frozen=True)
class ComposeRun:
    """``cell compose``: where to write the compose file (``-``: stdout), or (``check``) only
    say whether the file there is up to date."""

    out: str = "-"
    check: bool = False


def compose_main(run: ComposeRun) -> int:
    """Write the compose file to the run's ``out``, or with ``check`` say whether it is up to
    date (exit 1 if not)."""
    out, check = run.out, run.check
    text = compose_text()
    if out == "-":
        sys.stdout.write(text)
        return 0
    path = Path(out)
    if check:
        current = path.read_text() if path.exists() else None
        if current != text:
            print(f"{out} is not what `cell compose` writes: run `cell compose --out {out}`",
                  file=sys.stderr)
            return 1
        print(f"{out} is up to date")
        return 0
    path.write_text(text)
    print(f"wrote {out} ({len(SERVICES)} services)")
    return 0
