"""The ``cell`` command's table of sub-commands: one module each, each built one way (its
examples runnable, its defaults said once), the same bus flags wherever a command speaks on
the bus, and ``--config`` only ever the paper's configuration."""

from __future__ import annotations

import argparse
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from compliant_cell.cli import COMMANDS, EPILOG, build_parser
from compliant_cell.cli.common import CommandParser

BUS = ("--cell-id", "--mode", "--connect", "--listen", "--zenoh-config", "--keys", "--user")
ROOT = Path(__file__).resolve().parent.parent


def _commands(parser) -> dict[str, CommandParser]:
    """Every sub-command's parser, its flags added (they are, otherwise, when it is used)."""
    sub = next(a for a in parser._actions if a.dest == "command")
    return {name: p.complete() for name, p in sub.choices.items()}


def _flags(parser, name: str) -> set[str]:
    return {s for a in _commands(parser)[name]._actions for s in a.option_strings}


def test_every_command_has_its_module_and_the_same_bus_flags_or_none():
    parser = build_parser()
    names = [m.__name__.rpartition(".")[2] for m in COMMANDS]
    assert len(set(names)) == len(names) == 21
    for name in names:
        flags = _flags(parser, name)
        # all of them, or none (``cell keys`` has a --keys of its own: where to write them)
        assert set(BUS) <= flags or not (set(BUS) - {"--keys"}) & flags, name
    assert set(BUS) <= _flags(parser, "sim") and set(BUS) <= _flags(parser, "run")


@pytest.mark.parametrize("argv, config, zenoh", [
    (["run", "--config", "e", "--angle", "8", "--zenoh-config", "z.json5"], "E", "z.json5"),
    (["sim", "--zenoh-config", "z.json5"], None, "z.json5"),
    (["learner", "--config", "C"], "C", None),
])
def test_config_is_the_paper_configuration_and_zenoh_config_the_file(argv, config, zenoh,
                                                                       monkeypatch):
    monkeypatch.delenv("CELL_ZENOH_CONFIG", raising=False)
    args = build_parser().parse_args(argv)
    assert getattr(args, "config", None) == config and args.zenoh_config == zenoh


def test_config_is_not_the_zenoh_file_anywhere():
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sim", "--config", "z.json5"])


def test_named_gains_and_stiction_reach_the_sweep_and_the_controllers_params(monkeypatch):
    from compliant_cell.cli import sweep as sweep_cli
    from compliant_cell.control.gains import CELL_GAINS, FRANKA_ROS_LARGEST
    from compliant_cell.control.presets import CONFIGS, PAPER_AXES, arm_params
    from compliant_cell.experiments import sweep as sweep_mod
    from compliant_cell.sim_cell.scene import JointFriction

    seen = []

    class Ran(Exception):
        pass

    def fake_run_sweep(cfg, progress=None):
        seen.append(cfg)
        raise Ran

    monkeypatch.setattr(sweep_mod, "run_sweep", fake_run_sweep)
    for argv in (["sweep"], ["sweep", "--gains", "franka_ros_largest", "--joint-stiction", "1"],
                 ["sweep", "--no-joint-friction"]):
        with pytest.raises(Ran):
            sweep_cli.run(build_parser().parse_args(argv))
    default, chosen, off = seen
    assert default.gains == CELL_GAINS and default.scene.friction == JointFriction()
    assert default.scene.friction.enabled and not off.scene.friction.enabled
    assert chosen.gains == FRANKA_ROS_LARGEST and chosen.scene.friction.scale == 1.0
    # the stiff axes of B's master (all but the compliant x and about y) carry 400 N/m, 30 N m/rad
    params = arm_params(CONFIGS["B"], "master", PAPER_AXES, chosen.gains)
    assert max(np.linalg.eigvalsh(np.asarray(params["k_f"]))) == pytest.approx(400.0)
    assert max(np.linalg.eigvalsh(np.asarray(params["k_theta"]))) == pytest.approx(30.0)


@pytest.mark.parametrize("argv", [["--gains", "stiff"], ["--joint-stiction", "-1"],
                                  ["--joint-stiction", "nan"]])
def test_unknown_gains_or_a_bad_stiction_is_refused(argv):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--config", "E", "--angle", "8", *argv])


def test_paper_settings_reach_every_episode_the_study_and_the_robustness(monkeypatch, tmp_path):
    """``cell paper --gains ... --joint-stiction ...``: the sweep, Table II's, the trajectories',
    the friction question's and the analysis's episodes, the study's base point and the
    robustness's E all run at the chosen settings (the friction question switches only the
    friction)."""
    from types import SimpleNamespace

    from compliant_cell.cli import paper as paper_cli
    from compliant_cell.control.gains import CELL_4N_PUSH
    from compliant_cell.control.presets import PAPER_AXES
    from compliant_cell.experiments import paper as paper_mod

    seen: dict = {}

    class Stop(Exception):
        pass

    class Pool:
        workers = 2

        def __init__(self, *a, **kw):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def run(self, jobs, progress=None):
            seen["jobs"] = jobs
            return []

    learned = SimpleNamespace(to_json=lambda: {}, axes=lambda: PAPER_AXES)
    monkeypatch.setattr(paper_mod, "record_demo", lambda cfg, progress: {"interrupted": False})
    monkeypatch.setattr(paper_mod, "learn_file", lambda path: learned)
    monkeypatch.setattr(paper_mod, "EpisodePool", Pool)
    monkeypatch.setattr(paper_mod, "run_sweep", lambda cfg, progress, pool: seen.setdefault(
        "sweep", cfg))
    monkeypatch.setattr(paper_mod, "run_study", lambda cfg, log, pool: seen.setdefault(
        "study", cfg) and {"points": []})
    monkeypatch.setattr(paper_mod, "write_study", lambda out, study: None)
    monkeypatch.setattr(paper_mod, "analysis_result", lambda cfg, done, wall_s: seen.setdefault(
        "analysis", cfg) and None)  # the fake pool ran no episode to make a table of

    def robustness(cfg, progress, pool):
        seen["robustness"] = cfg
        raise Stop

    monkeypatch.setattr(paper_mod, "run_robustness", robustness)
    args = build_parser().parse_args(["paper", "--gains", "cell_4n_push", "--joint-stiction",
                                      "0.5", "--out", str(tmp_path)])
    with pytest.raises(Stop):
        paper_cli.run(args)
    scene = seen["sweep"].scene
    assert seen["sweep"].gains == CELL_4N_PUSH and scene.friction.scale == 0.5
    assert seen["study"].base_gains == CELL_4N_PUSH and seen["study"].base_scene == scene
    assert seen["robustness"].gains == CELL_4N_PUSH and seen["robustness"].scene == scene
    assert seen["analysis"].gains == CELL_4N_PUSH and seen["analysis"].scene == scene
    reqs = [j.request for j in seen["jobs"]]
    # Table II's, the trajectories', the friction question's and the analysis's episodes
    assert len(reqs) == 4 * 5 + 2 + 4 + 6 * 5 * 2 and all(r.gains == CELL_4N_PUSH for r in reqs)
    switched = [r for r in reqs if r.scene != scene]
    assert len(switched) == 2 and all(
        r.config == "C" and not r.scene.friction.enabled and r.scene.friction.scale == 0.5
        for r in switched)


def test_paper_settings_line_names_the_gains_or_says_custom():
    from dataclasses import replace

    from compliant_cell.control.gains import CELL_GAINS, FRANKA_ROS_2018
    from compliant_cell.experiments.episode import settings, settings_line
    from compliant_cell.sim_cell.scene import JointFriction, SceneOptions

    line = settings_line(settings(SceneOptions(), CELL_GAINS))
    assert line == ("settings: --gains cell (1500 N/m, 100 N m/rad, push 15 N), "
                    "joint stiction 0.1x")
    off = SceneOptions(friction=JointFriction(enabled=False))
    assert settings_line(settings(off, FRANKA_ROS_2018)).endswith(
        "(200 N/m, 10 N m/rad, no lead bound), joint stiction off")
    assert settings(off, replace(CELL_GAINS, speed=0.02))["gains"] == "custom"


def test_robustness_settings_reach_each_row(monkeypatch):
    from compliant_cell.cli import robustness as rob_cli
    from compliant_cell.control.gains import FRANKA_ROS_LARGEST
    from compliant_cell.experiments import robustness as rob_mod

    rows = []

    class Pool:
        workers = 1

        def map(self, fn, tasks):
            rows.extend(tasks)
            return []

    monkeypatch.setattr(rob_mod, "EpisodePool", lambda *a: (_ for _ in ()).throw(
        AssertionError("the pool given is used")))
    real = rob_mod.run_robustness
    monkeypatch.setattr(rob_mod, "run_robustness",
                        lambda cfg, progress: real(cfg, progress, Pool()))
    args = build_parser().parse_args(["robustness", "--seeds", "100-101", "--angles", "6",
                                      "--no-out", "--gains", "franka_ros_largest",
                                      "--no-joint-friction", "--json"])
    assert rob_cli.run(args) == 0
    assert [(r.seed, r.angle_deg) for r in rows] == [(100, 6.0), (101, 6.0)]
    assert all(r.gains == FRANKA_ROS_LARGEST and not r.scene.friction.enabled for r in rows)


def test_cell_schema_prints_the_reference_or_a_types_json_schema(capsys):
    from compliant_cell.cli import main
    from compliant_cell.protocol.reference import markdown

    assert main(["schema"]) == 0
    assert capsys.readouterr().out == markdown()
    assert main(["schema", "jointtorquecommand"]) == 0  # any case
    schema = json.loads(capsys.readouterr().out)
    assert schema["required"] == ["sender", "arm", "tau"]
    assert schema["properties"]["tau"]["minItems"] == schema["properties"]["tau"]["maxItems"] == 7
    assert main(["schema", "EpisodeSummary"]) == 0 and "ticks_per_s" in capsys.readouterr().out
    assert main(["schema", "Nope"]) == 2
    assert "unknown message type 'Nope': one of ArmState" in capsys.readouterr().err


def test_bad_files_and_words_are_one_line_errors_not_tracebacks(tmp_path, capsys):
    """What an audit fed the commands: a file where a directory goes, a directory or an
    unwritable place where a file goes, a sign that is neither + nor -."""
    from compliant_cell.cli import main

    a_file = tmp_path / "afile"
    a_file.write_text("")
    assert main(["keys", "--keys", str(a_file)]) == 1
    assert "cell keys: error:" in capsys.readouterr().err
    assert main(["sweep", "--signs", "+,x", "--configs", "E", "--reps", "1"]) == 2
    assert "--signs takes + and -" in capsys.readouterr().err
    for argv in (["demo", "--out", str(tmp_path), "--fused"],
                 ["run", "--config", "E", "--angle", "4", "--record",
                  str(a_file / "x.rrd")]):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
        assert "error: argument" in capsys.readouterr().err
    from compliant_cell.cli.common import output_file

    fresh = tmp_path / "new.rrd"
    assert output_file(str(fresh)) == str(fresh) and not fresh.exists()  # tried, not left


def test_a_user_error_is_one_line_and_exit_2(capsys):
    """A refusal of the user's input (here: nothing to run, and two configurations named at
    once) is one line naming the command, no traceback."""
    from compliant_cell.cli import main

    for argv, said in ((["run", "--angle", "8", "--fused"], "say what to run"),
                       (["run", "--config", "E", "--master-coc", "wrist", "--name", "Mine",
                         "--angle", "8", "--fused"], "one or the other")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("cell run: error: ") and said in err, err
        assert err.count("\n") == 1 and "Traceback" not in err, err


def _broken_invariant() -> None:
    raise ValueError("an invariant broken")


@pytest.mark.parametrize("bug", [
    lambda: np.zeros(3).reshape(2),  # numpy's ValueError: a bug, not the user's input
    _broken_invariant,
    lambda: 1 / 0,
], ids=["numpy-valueerror", "valueerror", "zerodivision"])
def test_a_bug_prints_its_traceback_and_exit_1(bug, monkeypatch, capsys):
    from compliant_cell import cli

    def run(_args) -> int:
        bug()
        return 0

    monkeypatch.setattr(cli.schema, "run", run)
    assert cli.main(["schema"]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last):" in err and "in run" in err, err
    assert err.rstrip().endswith("cell schema: internal error (a bug; the traceback above says "
                                 "where)"), err


def test_user_refusals_are_one_type_below_every_tier():
    """The domain's refusals are :class:`UserError` (still ``ValueError`` to the code that
    catches bad values); a message from the wire that does not decode is not the user's."""
    from compliant_cell.control.params import ParamError
    from compliant_cell.learner.demo_file import DemoFileError
    from compliant_cell.learner.samples import LearnError
    from compliant_cell.protocol import BadMessage, UserError
    from compliant_cell.protocol.acl import KeysMissing
    from compliant_cell.protocol.bus import CellIdTaken
    from compliant_cell.sim_cell.initial import IKError

    assert issubclass(UserError, ValueError)
    for cls in (ParamError, DemoFileError, LearnError, KeysMissing, CellIdTaken, IKError):
        assert issubclass(cls, UserError), cls
    assert not issubclass(BadMessage, UserError)


@pytest.mark.parametrize("argv", [
    ["sim", "--tick-log", "/nonexistent/dir/ep{episode}.npz"],
    ["sim", "--tick-log", "ep{run}.npz"],  # a field it cannot expand
    ["controller", "--arm", "master", "--log", "/nonexistent/dir/master.npz"]])
def test_the_files_a_service_writes_are_tried_at_parsing(argv, capsys):
    """A service's output file it could not write is a one-line refusal before it starts,
    not an error at the end of its first episode (a sim's tick log) or at its exit."""
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(argv)
    assert exit_.value.code == 2
    assert f"error: argument {argv[-2]}:" in capsys.readouterr().err


def test_a_tick_log_is_tried_as_the_first_episodes_file_and_kept_a_template(tmp_path):
    template = str(tmp_path / "ep{episode}.npz")
    assert build_parser().parse_args(["sim", "--tick-log", template]).tick_log == template
    assert not any(tmp_path.iterdir())  # tried, not left


def _one_line_error(err: str, command: str) -> str:
    """The last line of a command's stderr, checked to be its one error line (argparse puts
    its usage above it)."""
    lines = [x for x in err.splitlines() if x.strip()]
    assert lines and lines[-1].startswith(f"cell {command}: error:"), err
    assert not any("Traceback" in x for x in lines), err
    return lines[-1]


def test_no_flag_takes_a_bare_float_or_int():
    """Every number a flag takes is checked at parsing (a finite value in its range: the types
    of ``cli.common``), never ``float``'s nan, inf or negatives as they come."""
    bare = [f"cell {name} {'/'.join(a.option_strings) or a.dest}"
            for name, p in _commands(build_parser()).items() for a in p._actions
            if a.type in (float, int)]
    assert not bare, bare


def _example_argvs(lines) -> list[list[str]]:
    """The ``cell`` command lines of examples: each up to its note (after two spaces or a
    ``#``) or a shell redirection, without ``cell``."""
    argvs = []
    for line in lines:
        line = re.split(r"\s{2,}|\s#", line.strip())[0]
        if line.startswith("cell "):
            words = shlex.split(line)[1:]
            argvs.append(words[:next((i for i, w in enumerate(words) if w in (">", "|")),
                                     len(words))])
    return argvs


def test_every_command_is_built_one_way_with_examples_that_parse(tmp_path, monkeypatch):
    """Every sub-command through ``cli.common.command``, with an example at least; every
    example of ``cell --help`` and of each command's help parses as written (run where the
    files it names are: examples/ beside it)."""
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    commands = _commands(build_parser())
    assert all(isinstance(p, CommandParser) and p.examples for p in commands.values())
    argvs = _example_argvs(EPILOG.splitlines()[1:])
    for name, p in commands.items():
        own = _example_argvs(p.examples)
        assert any(a[:1] == [name] for a in own), name  # a runnable example of its own
        argvs += own
    for argv in argvs:
        build_parser().parse_args(argv)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["examples"]  # nothing left behind


def test_no_help_restates_a_default():
    """A flag's default is said by argparse from the value the flag has (the command's typed
    config's), never written into its help: a help that names a default does so with
    ``%(default)`` or for a flag whose default is ``None`` (it says what happens then)."""
    restated = [f"cell {name} {a.option_strings[0]}: {a.help}"
                for name, p in _commands(build_parser()).items() for a in p._actions
                if a.option_strings and a.help and "default" in a.help
                and "%(default" not in a.help and a.default is not None
                and a.default is not False and a.default is not argparse.SUPPRESS]
    assert not restated, restated


def test_a_command_imports_only_its_own_stack():
    """Parsing one command reads the defaults of its config only: ``cell health`` (compose's
    health checks) does not import Rerun, Dask or the learner's scikit-learn that other
    commands' configs need."""
    code = ("import sys; from compliant_cell.cli import build_parser; "
            "build_parser().parse_args(['health', 'sim']); "
            "print(sorted(m for m in ('rerun', 'distributed', 'sklearn') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


@pytest.mark.parametrize("argv", [
    ["health", "sim", "--timeout", "nan"], ["health", "sim", "--timeout", "-1"],
    ["health", "sim", "--timeout", "0"], ["echo", "master/state", "--duration", "nan"],
    ["topics", "--duration", "inf"], ["controller", "--arm", "master", "--max-jump-mm", "-5"],
    ["controller", "--arm", "slave", "--max-jump-deg", "nan"], ["sim", "--deadline", "nan"],
    ["sim", "--evict-after", "0"], ["sim", "--max-command-age", "-0.001"],
    ["sweep", "--step", "0"], ["sweep", "--from", "nan"], ["sweep", "--worker-timeout", "-1"],
    ["study", "--workers", "0"], ["study", "--to", "nan"], ["paper", "--step", "-1"],
    ["robustness", "--angles", "6,nan"], ["robustness", "--angles", "6,x"],
    ["demo", "--out", "{tmp}/d.arrows", "--standoff-mm", "-1"],
    ["dashboard", "--web-port", "70000"], ["fused", "--ticks", "1.5"],
])
def test_a_number_out_of_its_range_is_refused_at_parsing(argv, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(argv)
    assert exit_.value.code == 2
    assert "error: argument" in _one_line_error(capsys.readouterr().err, argv[0])


def _learner_result() -> dict:
    """The fields of a ``cell learn --json`` result (what its axes are read from)."""
    return {"result": "ok", "file": "demo.arrows", "complete": True, "rows": 1, "wrench": "ft",
            "direction": [0.0, 0.0, 1.0], "rotation_direction": None,
            "compliant_translation": [[1.0, 0.0, 0.0]], "compliant_rotation": [[0.0, 1.0, 0.0]],
            "speed_mps": 0.01, "travel_m": 0.05, "margin_deg": 2.0, "bic": {}, "report": {},
            "uncertainty": {}, "warnings": [], "rotation": {}}


@pytest.mark.parametrize("learned, said", [
    ([1, 2, 3], "a JSON object, not an array"), ("hello", "a JSON object, not a string"),
    (None, "a JSON object, not null"),
    ({**_learner_result(), "compliant_translation": [[1.0, 0.0]]}, "compliant_translation.0"),
    ({**_learner_result(), "direction": [0.0, 0.0, 0.0]}, "direction is not a unit vector"),
    ({**_learner_result(), "speed_mps": -0.01}, "speed_mps must be > 0"),
    ({"direction": [0.0, 0.0, 1.0]}, "compliant_translation: Field required"),
])
def test_a_learned_file_that_is_not_a_learner_result_is_a_one_line_refusal(learned, said,
                                                                           tmp_path, capsys):
    from compliant_cell.cli import main

    path = tmp_path / "learned.json"
    path.write_text(json.dumps(learned))
    assert main(["run", "--config", "E", "--angle", "8", "--fused", "--learned", str(path)]) == 2
    line = _one_line_error(capsys.readouterr().err, "run")
    assert "not a learner result" in line and said in line, line


def test_sweep_refuses_a_learned_file_that_is_not_an_object(tmp_path, capsys):
    from compliant_cell.cli import main

    path = tmp_path / "learned.json"
    path.write_text("[1, 2, 3]")
    assert main(["sweep", "--learned", str(path)]) == 2
    assert "a JSON object, not an array" in _one_line_error(capsys.readouterr().err, "sweep")


def test_cell_learn_says_a_directory_is_one(tmp_path, capsys):
    from compliant_cell.cli import main

    assert main(["learn", str(tmp_path)]) == 2
    line = _one_line_error(capsys.readouterr().err, "learn")
    assert "is a directory" in line and "no such file" not in line, line


def test_echo_refuses_a_key_its_role_may_not_receive(capsys):
    """The cell's access control delivers ``truth`` to the dashboard alone: ``cell echo`` as
    the operator would print its header and nothing; it refuses at once, naming the role and
    the key (before connecting: nothing listens at the endpoint here)."""
    from compliant_cell.cli import main
    from compliant_cell.protocol import free_loopback_endpoint

    endpoint = free_loopback_endpoint()
    assert main(["echo", "truth/cell", "--connect", endpoint]) == 2
    line = _one_line_error(capsys.readouterr().err, "echo")
    assert "operator" in line and "cell/default/v1/truth/cell" in line and "dashboard" in line
    assert main(["echo", "slave/state", "--user", "master", "--connect", endpoint]) == 2
    line = _one_line_error(capsys.readouterr().err, "echo")
    assert "master" in line and "cell/default/v1/slave/state" in line
    from compliant_cell.protocol.acl import ROLES, receives, router_acl

    assert "cell/c/v1/truth/cell" in receives("dashboard", "c")
    assert "cell/c/v1/master/state" in receives("operator", "c")
    assert "cell/c/v1/truth/cell" not in receives("operator", "c")
    rules = {r["id"]: r["key_exprs"] for r in router_acl("c")["rules"]}
    for user in ROLES:  # what the router lets out to each role, exactly
        assert receives(user, "c") == rules.get(f"{user}-sub-data", []), user


def test_cannot_reach_says_what_without_zenohs_build_path(capsys):
    from compliant_cell.cli import main
    from compliant_cell.protocol import free_loopback_endpoint

    endpoint = free_loopback_endpoint()
    assert main(["health", "sim", "--connect", endpoint, "--timeout", "1"]) == 1
    err = capsys.readouterr().err
    assert f"cannot reach {endpoint}" in err and "Timeout!" in err, err
    assert ".rs:" not in err and ".cargo" not in err, err
    from compliant_cell.protocol.session import zenoh_reason

    assert zenoh_reason(RuntimeError(
        "Timeout! at /root/.cargo/git/checkouts/zenoh-9c5/cc8/zenoh/src/orchestrator.rs:388."
    )) == "Timeout!"


@pytest.mark.integration
def test_a_join_on_a_router_without_a_sim_gives_up_after_the_join_timeout(monkeypatch, capsys):
    """``cell run --join`` on a router no sim joined gives up after the join's deadline (the
    README's 30 s, :data:`~compliant_cell.services.launcher.JOIN_TIMEOUT_S`; 3 s here), naming
    what it waited for: the whole join, its session and its wait for the services."""
    import re
    import time
    from pathlib import Path

    from compliant_cell.cli import main
    from compliant_cell.services import launcher

    from procs import CELL, free_port, processes

    readme = " ".join(Path(__file__).resolve().parent.parent.joinpath("README.md").read_text()
                      .split())
    assert f"gives up after {launcher.JOIN_TIMEOUT_S:g} s" in readme
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with processes(("router", CELL + ["router", "--listen", endpoint, "--cell-id", "nosim"])
                   ) as procs:
        procs["router"].expect("listening on")
        monkeypatch.setattr(launcher, "JOIN_TIMEOUT_S", 3.0)
        t0 = time.monotonic()
        code = main(["run", "--join", "--connect", endpoint, "--cell-id", "nosim", "--config",
                     "E", "--angle", "4"])
        took = time.monotonic() - t0
    line = _one_line_error(capsys.readouterr().err, "run")
    assert code == 1 and "within 3 s" in line and re.search(r"\bsim\b", line), line
    assert 2.5 < took < 10, took


@pytest.mark.integration
def test_cell_up_writes_whole_lines():
    """``cell up``'s output (its own lines, from two threads, and its children's, on the same
    streams): every line is one writer's, whole."""
    import re

    from procs import CELL, free_port, processes

    one = re.compile(r'\[up\] |\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} [A-Z]+ |\{"sim": ')
    with processes(("up", CELL + ["up", "--ticks", "300", "--cell-id", "lines", "--connect",
                                  f"tcp/127.0.0.1:{free_port()}"])) as procs:
        assert procs["up"].p.wait(180) == 0, procs["up"].text()
    lines = procs["up"].text().splitlines()
    assert "[up] all services stopped" in lines
    for line in lines:
        assert one.match(line) and len(one.findall(line)) == 1, line


def test_a_childs_half_line_does_not_take_the_launchers_next(monkeypatch, capfd):
    """A child that writes part of a line (here a stand-in for the sim that writes half a line
    and exits at start-up): the launcher's next line is not glued to it."""
    import signal
    import sys

    from compliant_cell.protocol import BusConfig, free_loopback_endpoint
    from compliant_cell.services import launcher

    script = "import sys; sys.stdout.write('half a line'); sys.stdout.flush(); sys.exit(3)"
    monkeypatch.setattr(launcher, "_command", lambda spec, cfg: [sys.executable, "-c", script])
    cfg = launcher.UpConfig(bus=BusConfig(cell_id="half", connect=(free_loopback_endpoint(),),
                                          keys=None), only=("sim",))
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        assert launcher.up_main(cfg) == 1
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    lines = capfd.readouterr().out.splitlines()
    assert "half a line" in lines, lines
    assert "[up] sim exited with code 3 at start-up: stopping the cell" in lines, lines
