"""Deploy and swap (issue 7): the compose file checked against the Compose schema (and, only where
no Docker engine can start, run without containers; tests/test_compose.py runs it for real), a
user's controller in the master's place, a cell over two network namespaces and over two
routers, and the introspection commands on a live cell. Real processes, real Zenoh, real MuJoCo."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import jsonschema
import pytest
import yaml

from compliant_cell.protocol import ControllerStatus, alive_key
from compliant_cell.services.compose import compose_text

from procs import CELL, Proc, client, free_port, process_cell, processes

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "tests" / "data" / "compose-spec.json"  # the Compose Specification's schema
COMPOSE = ROOT / "docker-compose.yml"
EXAMPLE = ROOT / "examples" / "minimal_controller.py"


def _compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def test_the_compose_file_is_valid_and_written_from_the_service_table():
    doc = _compose()
    # the schema names draft-07 (as https://json-schema.org/draft-07/schema, which jsonschema
    # does not recognise by that spelling): validate with draft 7 explicitly
    validator = jsonschema.Draft7Validator(json.loads(SCHEMA.read_text()))
    validator.validate(doc)
    assert COMPOSE.read_text() == compose_text(), "run `cell compose` after editing the table"
    services = doc["services"]
    assert set(services) == {"router", "sim", "master", "slave", "teleop", "learner",
                             "dashboard"}
    for name, svc in services.items():
        assert svc["entrypoint"] == ["cell"] and svc["working_dir"] == "/data"
        assert svc["environment"]["CELL_ID"] == "${CELL_ID:-default}"
        assert svc["environment"]["CELL_KEYS"] == "/data/keys"  # in the volume, never the image
        if name != "teleop":
            assert svc["healthcheck"]["test"][:4] == ["CMD", "cell", "health", name]
    # a broken file is caught: the schema is really applied
    bad = {**doc, "services": {**services, "sim": {**services["sim"], "depends_on": 3}}}
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(bad)


def test_cell_compose_check_tells_a_stale_file(tmp_path):
    stale = tmp_path / "docker-compose.yml"
    stale.write_text(COMPOSE.read_text().replace("retries: 12", "retries: 3"))
    out = subprocess.run(CELL + ["compose", "--check", "--out", str(stale)], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 1 and "cell compose" in out.stderr
    assert subprocess.run(CELL + ["compose", "--out", str(stale)], timeout=60).returncode == 0
    assert stale.read_text() == COMPOSE.read_text()


def _interpolate(text: str) -> str:
    """Compose's ``${VAR:-default}`` from this environment."""
    return re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: os.environ.get(m[1], m[2]), text)


def _local(value: str, port: int) -> str:
    """Every ``tcp/<host>:7447`` of the compose file (service names, 0.0.0.0) -> loopback."""
    return re.sub(r"tcp/[\w.\-]+:7447", f"tcp/127.0.0.1:{port}", value)


def _order(services: dict) -> list[str]:
    done: list[str] = []
    while len(done) < len(services):
        for name, svc in services.items():
            if name not in done and set(svc.get("depends_on", {})) <= set(done):
                done.append(name)
    return done


@pytest.mark.compose
@pytest.mark.skipif(os.environ.get("CELL_COMPOSE") != "emulate",
                    reason="make compose-test runs the real docker compose "
                           "(tests/test_compose.py); this emulation only where no Docker "
                           "engine can start")
def test_every_compose_service_runs_as_a_local_process_and_e_succeeds_at_8_degrees(tmp_path):
    """The FALLBACK where no Docker engine can start (``make compose-test`` says so loudly):
    each service's entrypoint + command with its environment, endpoints on loopback, cwd a
    directory standing for the volume; started in the order of its ``depends_on``, each after
    the health checks of what it needs pass (run as written too). Containers, images, the
    compose network and the volume are not tested here: tests/test_compose.py does that."""
    import warnings

    warnings.warn("compose EMULATED with local processes: no Docker engine could start",
                  stacklevel=1)
    services = _compose()["services"]
    port, cid = free_port(), f"compose{os.getpid()}"
    env_of = {name: {k: _local(_interpolate(str(v)), port).replace("/data", str(tmp_path))
                     for k, v in svc["environment"].items()} | {"CELL_ID": cid}
              for name, svc in services.items()}
    procs: dict[str, Proc] = {}
    try:
        for name in _order(services):
            for need in services[name].get("depends_on", {}):
                check = [_local(a, port) for a in services[need]["healthcheck"]["test"][1:]]
                deadline = time.monotonic() + 120
                while subprocess.run(CELL + check[1:], env={**os.environ, **env_of[need]},
                                     capture_output=True).returncode != 0:
                    assert procs[need].p.poll() is None, procs[need].text()[-3000:]
                    assert time.monotonic() < deadline, f"{need} never became healthy"
            svc = services[name]
            argv = CELL + svc["command"]  # entrypoint "cell"
            procs[name] = Proc(argv, name, env=env_of[name], cwd=str(tmp_path))
        teleop = procs["teleop"]
        assert teleop.p.wait(600) == 0, teleop.text()[-3000:]  # the demonstration, recorded
        assert "success" in teleop.text()
        assert (tmp_path / "demo.arrows").stat().st_size > 100_000
        procs["learner"].expect("pushed", timeout=120)  # learned, both arms acknowledged
        out = subprocess.run(CELL + ["run", "--join", "--config", "E", "--angle", "8", "--json"],
                             env={**os.environ, **env_of["sim"]}, capture_output=True, text=True,
                             timeout=900)
        assert out.returncode == 0, out.stderr[-3000:]
        result = json.loads(out.stdout)
        assert result["outcome"] == "success", result["reason"]
    finally:
        for proc in reversed(list(procs.values())):
            try:
                proc.stop(timeout=30)
            except AssertionError:
                pass
    assert (tmp_path / "cell.rrd").stat().st_size > 0  # the dashboard recorded to the volume


def test_the_example_controller_takes_the_masters_place(tmp_path):
    ep, cid = f"tcp/127.0.0.1:{free_port()}", "swap"
    bus = ["--connect", ep, "--cell-id", cid]
    with processes(("up", CELL + ["up", "--without", "master", "--ticks", "3000", "--angle",
                                  "4", *bus])) as procs:
        procs["up"].expect("waiting for master", timeout=120)
        mine = Proc([sys.executable, str(EXAMPLE), "--arm", "master", *bus], "example")
        try:
            assert procs["up"].p.wait(300) == 0, procs["up"].text()[-3000:]
        finally:
            mine.stop()
    text = procs["up"].text()
    assert "master commands applied   3000, held      0" in text, text[-2000:]
    assert "outcome:" in text
    assert "minimal controller of the master arm" in mine.text()
    # only the protocol package: a user's file needs nothing else of ours
    imports = re.findall(r"^from (\S+) import|^import (\S+)", EXAMPLE.read_text(), re.M)
    ours = {a or b for a, b in imports if (a or b).startswith("compliant_cell")}
    assert ours == {"compliant_cell.protocol"}


@contextmanager
def _two_hosts():
    """Two network namespaces joined by a veth pair: 10.231.7.1 (a) and 10.231.7.2 (b)."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command to make network namespaces")
    tag = f"cc{os.getpid() % 100000}"
    a, b = f"{tag}a", f"{tag}b"
    made = subprocess.run(["ip", "netns", "add", a], capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"cannot make network namespaces here: {made.stderr.strip()}")
    steps = [["ip", "netns", "add", b],
             ["ip", "link", "add", f"{tag}va", "type", "veth", "peer", "name", f"{tag}vb"],
             ["ip", "link", "set", f"{tag}va", "netns", a],
             ["ip", "link", "set", f"{tag}vb", "netns", b],
             ["ip", "-n", a, "addr", "add", "10.231.7.1/24", "dev", f"{tag}va"],
             ["ip", "-n", b, "addr", "add", "10.231.7.2/24", "dev", f"{tag}vb"],
             ["ip", "-n", a, "link", "set", f"{tag}va", "up"],
             ["ip", "-n", b, "link", "set", f"{tag}vb", "up"],
             ["ip", "-n", a, "link", "set", "lo", "up"],
             ["ip", "-n", b, "link", "set", "lo", "up"]]
    try:
        for step in steps:
            r = subprocess.run(step, capture_output=True, text=True)
            if r.returncode != 0:
                pytest.skip(f"cannot set up the namespaces ({' '.join(step)}): {r.stderr}")
        yield a, b
    finally:
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.mark.parametrize("b_router", [False, True], ids=["one-router", "a-router-on-each"])
def test_a_cell_over_two_hosts_router_and_sim_on_one_controllers_on_the_other(b_router):
    """The README's two machines: the controllers on b connect to a's router, or (``b_router``)
    to a router of b's own that joins a's (``cell router --listen ... --connect <a's>``)."""
    with _two_hosts() as (a, b):
        ep, cid = "tcp/10.231.7.1:7447", "twohosts"
        on = {ns: ["ip", "netns", "exec", ns] for ns in (a, b)}
        client = ["--cell-id", cid, "--connect", ep, "--listen", "", "--mode", "client"]
        ep_b = "tcp/10.231.7.2:7447" if b_router else ep
        on_b = ["--cell-id", cid, "--connect", ep_b, "--listen", "", "--mode", "client"]
        b_side = [("router-b", on[b] + CELL + ["router", "--cell-id", cid, "--listen", ep_b,
                                                "--connect", ep])] if b_router else []
        with processes(
            ("router", on[a] + CELL + ["router", "--cell-id", cid, "--listen", ep]),
            ("sim", on[a] + CELL + ["sim", *client]),
            *b_side,
            ("master", on[b] + CELL + ["controller", "--arm", "master", *on_b]),
            ("slave", on[b] + CELL + ["controller", "--arm", "slave", *on_b]),
        ) as procs:
            out = subprocess.run(on[a] + CELL + ["run", "--join", "--config", "E", "--angle", "4",
                                                 "--json", *client],
                                 capture_output=True, text=True, timeout=600)
            assert out.returncode == 0, (out.stderr[-2000:]
                                         + "".join(p.text()[-1000:] for p in procs.values()))
            assert json.loads(out.stdout)["outcome"] == "success"
        # the controllers really were on the other host: b cannot reach a's loopback
        probe = subprocess.run(on[b] + CELL + ["health", "router", "--connect",
                                               "tcp/127.0.0.1:7447", "--timeout", "1"],
                               capture_output=True, text=True, timeout=60)
        assert probe.returncode == 1


def test_a_client_on_a_second_router_runs_the_same_episode_as_on_the_first():
    """The README's router on a second machine (``cell router --listen EP2 --connect EP1``),
    on loopback: the sim and both controllers on the first router, the client on the second.
    The second router's access control admits the first router's traffic, so the client sees
    the services and E at 8 deg, lockstep, ends exactly as through the first router; it still
    holds its own sessions to their roles (a slave may not announce itself as the learner)."""
    ep1, ep2, cid = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}", "tworouters"
    on1 = ["--cell-id", cid, "--connect", ep1, "--listen", "", "--mode", "client"]
    on2 = ["--cell-id", cid, "--connect", ep2, "--listen", "", "--mode", "client"]
    with processes(
        ("router1", CELL + ["router", "--cell-id", cid, "--listen", ep1]),
        ("sim", CELL + ["sim", *on1]),
        ("master", CELL + ["controller", "--arm", "master", *on1]),
        ("slave", CELL + ["controller", "--arm", "slave", *on1]),
        ("router2", CELL + ["router", "--cell-id", cid, "--listen", ep2, "--connect", ep1]),
    ) as procs, client(ep1, cid) as (cell, watcher):
        cell.wait_services({"sim", "master", "slave"}, timeout=120)
        for service in ("sim", "master", "slave", "router"):
            seen = subprocess.run(CELL + ["health", service, "--timeout", "20", *on2],
                                  capture_output=True, text=True, timeout=120)
            assert seen.returncode == 0, (seen.stderr[-2000:] + procs["router2"].text()[-2000:])
        learner = alive_key(cid, "learner")
        # a slave's session claims the learner's token, and keeps it while the learner's own
        # comes and goes: had the claim crossed, the token would outlive the learner's
        with client(ep2, cid, "learner", user="slave") as (_, claim):
            claim.announce()
            with client(ep2, cid, "learner", user="learner") as (_, node):
                node.announce()
                deadline = time.monotonic() + 10
                while not watcher.transport.alive_now(learner):
                    assert time.monotonic() < deadline, "the learner's token never crossed"
            deadline = time.monotonic() + 10
            while watcher.transport.alive_now(learner):
                assert time.monotonic() < deadline, "a slave's claim of the learner crossed"
        results = {}
        for name, bus in (("two routers", on2), ("one router", on1)):
            out = subprocess.run(CELL + ["run", "--join", "--config", "E", "--angle", "8",
                                         "--json", *bus], capture_output=True, text=True,
                                 timeout=600)
            assert out.returncode == 0, (name, out.stderr[-2000:])
            results[name] = json.loads(out.stdout)
            print(name, json.dumps({k: results[name][k] for k in
                                    ("outcome", "reason", "ticks", "metrics")}))
    assert results["two routers"]["outcome"] == "success", results["two routers"]["reason"]
    assert results["two routers"] == results["one router"]


def test_topics_echo_and_health_show_a_live_cell():
    ep, cid = f"tcp/127.0.0.1:{free_port()}", "look"
    bus = ["--connect", ep, "--cell-id", cid]
    with processes(("up", CELL + ["up", *bus])) as procs:
        procs["up"].expect("stepping until Ctrl-C", timeout=120)
        out = subprocess.run(CELL + ["topics", "--json", "--duration", "2", *bus],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        seen = json.loads(out.stdout)
        rows = {r["key"]: r for r in seen["topics"]}
        assert {"sim", "master", "slave", "learner"} <= set(seen["services"])
        assert rows["master/state"]["type"] == "ArmState"
        assert rows["slave/command"]["type"] == "JointTorqueCommand"
        assert rows["master/state"]["rate_hz"] > 50  # lockstep, hundreds of ticks a second
        # the master publishes its status every tick in a deployed cell, the slave every 10th
        assert rows["master/status"]["rate_hz"] > 3 * rows["slave/status"]["rate_hz"]
        human = subprocess.run(CELL + ["topics", "--duration", "1", *bus], capture_output=True,
                               text=True, timeout=120)
        assert "master/state" in human.stdout and "ArmState" in human.stdout

        out = subprocess.run(CELL + ["echo", "master/status", "--count", "3", *bus],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        lines = out.stdout.splitlines()
        assert len(lines) == 3
        ticks = [ControllerStatus.model_validate_json(line).tick for line in lines]
        assert ticks == sorted(ticks) and len(set(ticks)) == 3
        assert json.loads(lines[0])["schema"] == 1  # the wire's field names, as a client sends

        bad = subprocess.run(CELL + ["echo", "master/nothing", *bus], capture_output=True,
                             text=True, timeout=60)
        assert bad.returncode == 2 and "master/state" in bad.stderr  # names the known keys

        # cell up's episode, stepping until Ctrl-C, gives way to an episode asked for
        ran = subprocess.run(CELL + ["run", "--join", "--config", "E", "--angle", "4", "--json",
                                     *bus], capture_output=True, text=True, timeout=600)
        assert ran.returncode == 0, ran.stderr
        result = json.loads(ran.stdout)
        assert result["outcome"] == "success" and result["ticks"] > 100

        assert subprocess.run(CELL + ["health", "sim", *bus], capture_output=True,
                              timeout=60).returncode == 0
        assert subprocess.run(CELL + ["health", "teleop", "--timeout", "1", *bus],
                              capture_output=True, timeout=60).returncode == 1
    nobody = subprocess.run(CELL + ["health", "sim", "--timeout", "1", *bus],
                            capture_output=True, text=True, timeout=60)
    assert nobody.returncode == 1  # nothing listens there any more


def test_a_client_whose_controller_dies_is_told_of_the_fault_instead_of_waiting():
    with process_cell("lost") as c, c.client() as (cell, _):
        procs, bus = c.procs, c.joins
        cell.wait_services({"sim", "master", "slave"}, timeout=60)
        mark = cell.mark()
        run = Proc(CELL + ["run", "--join", "--config", "B", "--angle", "8", *bus], "run")
        cell.wait_event("started", timeout=120, after=mark)  # B at 8 deg then runs ~35 s
        procs["master"].p.kill()
        assert run.p.wait(60) == 1, run.text()[-2000:]
        # the sim's answer, not a timeout: the episode ended on a fault, both arms held
        assert "FAULT" in run.text() and "liveliness of 'master' lost" in run.text()


def test_a_client_waiting_for_a_cell_stops_on_ctrl_c_and_a_launcher_on_its_sims_death():
    """``cell run --join`` on an endpoint where nothing answers waits (a cell may be starting)
    but stops at Ctrl-C, saying so; ``cell up`` whose sim is killed as it starts stops every
    process it started and exits 1 (it used to wait for the sim for ever, deaf to signals)."""
    nowhere = ["--connect", f"tcp/127.0.0.1:{free_port()}", "--cell-id", "nobody"]
    run = Proc(CELL + ["run", "--join", "--config", "E", "--angle", "8", *nowhere], "run")
    run.expect("connecting to", timeout=120)  # logged as it starts waiting
    ignored = re.search(r"SigIgn:\s*(\w+)", Path(f"/proc/{run.p.pid}/status").read_text())[1]
    assert not int(ignored, 16) & (1 << (signal.SIGINT - 1)), "the client ignores Ctrl-C"
    assert run.stop(timeout=15) == 130
    assert "cell run: interrupted" in run.text() and "Traceback" not in run.text()

    up = Proc(CELL + ["up", "--ticks", "100000", "--connect", f"tcp/127.0.0.1:{free_port()}",
                      "--cell-id", "doomed"], "up")
    pid = int(re.search(r"started sim \(pid (\d+)\)", up.expect("started sim", 120))[1])
    os.kill(pid, 9)
    assert up.p.wait(60) == 1, up.text()
    assert "sim exited with code -9" in up.text() and "all services stopped" in up.text()
    for child in re.findall(r"started \w+ \(pid (\d+)\)", up.text()):
        with pytest.raises(ProcessLookupError):  # none left behind
            os.kill(int(child), 0)
