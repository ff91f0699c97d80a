"""The ``cell`` command: one console script, one sub-command per job.

Argument parsing lives here only; each sub-command builds a typed config and calls a ``main``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import sys
from pathlib import Path

from .control.presets import CONFIGS, PAPER_AXES, Axes
from .controllers.registry import CONTROLLERS
from .protocol import add_bus_args, bus_config_from_args
from .protocol.messages import ARMS
from .services.launcher import SERVICES
from .sim_cell.client import CellLost, CellTimeout
from .teleop.sources import SOURCES

__all__ = ["main", "build_parser"]

EPILOG = """examples:
  cell paper                      the paper's experiments end to end, results/ (make run)
  cell sweep --configs E          the convergence region of E (Table I)
  cell up --ticks 3000            start sim, controllers, learner; run 3 s of lockstep, stop
  cell up                         the same, stepping until Ctrl-C
  cell sim --time-mode realtime   only the sim, listening on tcp/127.0.0.1:7447
  cell controller --arm slave     only an impedance controller for the slave
  cell run --config E --angle 8   one episode of the paper's configuration E, 8 deg error
  cell fused --ticks 2000 --json  the whole cell in one process on the in-memory bus
  cell demo --out demo.arrows     record the scripted teacher's demonstration at 6 deg
  cell learn demo.arrows          learn compliance parameters from it
  cell robustness                 the learner on 20 held-back seeds x 4/6/8 deg, E with each
  cell run --config E --angle 8 --learned learned.json
                                  configuration E with the learned parameters
  cell up --without master        leave the master's place for a controller of your own
  cell topics                     the live keys of a cell, their types and rates
  cell echo master/status         its samples, decoded, as they arrive
  cell compose                    write docker-compose.yml from the service table
  cell keys                       write the cell's credentials in keys/ (cell up does too)
"""


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _angle(text: str) -> float:
    value = float(text)
    if not -45 <= value <= 45:
        raise argparse.ArgumentTypeError(f"angle must be within +-45 degrees, got {text}")
    return value


def _add_engine_args(parser: argparse.ArgumentParser) -> None:
    """Where a sweep's episodes run: local Dask worker processes, or a running scheduler."""
    g = parser.add_argument_group("episodes (Dask distributed)")
    g.add_argument("--workers", "--jobs", dest="workers", type=_positive_int, default=2,
                   help="local worker processes, one thread each (default: %(default)s)")
    g.add_argument("--scheduler", default=os.environ.get("CELL_SCHEDULER"), metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.1:8786, instead of local "
                        "workers (env CELL_SCHEDULER)")


def _int_list(text: str) -> tuple[int, ...]:
    """``100-119`` or ``100,105,110``."""
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-"))
            return tuple(range(lo, hi + 1))
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a seed list (100-119 or 100,105): {text}") from None


def _command(sub, name: str, help_text: str, *examples: str) -> argparse.ArgumentParser:
    """A sub-command whose help ends with its examples, and the common bus flags."""
    parser = sub.add_parser(name, help=help_text,
                            epilog="examples:\n" + "\n".join(f"  {e}" for e in examples),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(parser, listens=name == "router")
    return parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cell", description="A dual-arm Panda cell over Zenoh (master-slave compliance).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    up = sub.add_parser("up", help="start every service as its own process and supervise them",
                        epilog="examples:\n  cell up --ticks 3000 --cell-id demo\n"
                               "  cell up --without master      then start your own master "
                               "controller\n                                (see "
                               "examples/minimal_controller.py)",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(up)
    up.add_argument("--ticks", type=_positive_int, default=None,
                    help="run one episode of this many ticks, print its summary and stop "
                         "(default: step until Ctrl-C)")
    up.add_argument("--angle", type=_angle, default=0.0,
                    help="initial orientation error about the tool y axis, degrees")
    up.add_argument("--time-mode", choices=("lockstep", "realtime"), default="lockstep")
    up.add_argument("--record", default=None, metavar="FILE.rrd",
                    help="also start the dashboard, recording to FILE.rrd")
    up.add_argument("--without", default="", metavar="SERVICE[,SERVICE]",
                    help="leave these services' places free for processes of your own; the "
                         "episode starts once they are alive")

    sim = sub.add_parser("sim", help="the physics service",
                         epilog="example:\n"
                                "  cell sim --listen tcp/127.0.0.1:7447 --tick-log ep.npz",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(sim, listens=True)
    sim.add_argument("--time-mode", choices=("lockstep", "realtime"), default="lockstep")
    sim.add_argument("--deadline", type=float, default=0.25,
                     help="lockstep: report a controller slower than this, seconds")
    sim.add_argument("--evict-after", type=float, default=10.0,
                     help="lockstep: evict a silent controller after this, seconds")
    sim.add_argument("--max-command-age", type=float, default=0.005,
                     help="realtime: never apply a command older than this, seconds, counted "
                          "in ticks from the tick it answers (default: %(default)s: 5 ticks "
                          "of 1 ms)")
    sim.add_argument("--tick-log", default=None, metavar="FILE.npz",
                     help="write each episode's per-tick log to this .npz ({episode} expands)")
    sim.add_argument("--no-joint-friction", action="store_true",
                     help="switch the arms' static and viscous joint friction off")
    sim.add_argument("--driver", action="store_true",
                     help="stand in for robot drivers: start at the home pose, never write "
                          "joint positions after start-up (resets by motion only), refuse "
                          "commands beyond the Panda's torque and torque-rate limits, count "
                          "motion beyond its joint limits")

    ctl = sub.add_parser("controller", help="a controller for one arm",
                         epilog="examples:\n  cell controller --arm master\n"
                                "  cell controller --arm slave --kind hold",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ctl)
    ctl.add_argument("--arm", choices=ARMS, required=True)
    ctl.add_argument("--kind", choices=sorted(CONTROLLERS), default="impedance",
                     help="; ".join(f"{k}: {v.description}" for k, v in CONTROLLERS.items()))
    ctl.add_argument("--service", default=None,
                     help="service name to announce (default: the arm's name)")
    ctl.add_argument("--log", default=None, help="write the commands sent to this .npz at exit")
    ctl.add_argument("--status-every", type=_positive_int, default=10,
                     help="impedance: ticks between status messages (default: %(default)s)")
    ctl.add_argument("--max-jump-mm", type=float, default=5.0,
                     help="impedance: refuse a leader step longer than this, mm "
                          "(default: %(default)s)")
    ctl.add_argument("--max-jump-deg", type=float, default=3.0,
                     help="impedance: refuse a leader step turning more than this, degrees "
                          "(default: %(default)s)")

    run = sub.add_parser("run", help="run one episode of a paper configuration and print it",
                         epilog="examples:\n  cell run --config E --angle 8\n"
                                "  cell run --config B --angle 12 --seed 3 --fused --json\n"
                                "  cell run --config E --angle 8 --reset motion",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(run, config_flag="--zenoh-config")
    run.add_argument("--config", required=True, type=str.upper, choices=sorted(CONFIGS),
                     help="; ".join(f"{k}: {c.description}" for k, c in CONFIGS.items()))
    run.add_argument("--angle", type=_angle, required=True,
                     help="initial orientation error about the tool y axis, degrees")
    run.add_argument("--seed", type=int, default=0, help="seed of the initial-pose noise")
    run.add_argument("--fused", action="store_true",
                     help="run every service in this process on the in-memory bus")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--reset", choices=("teleport", "motion"), default="teleport",
                     help="teleport: the sim writes the initial joints (sweeps); motion: the "
                          "arms start at the home pose and the controllers drive them to the "
                          "initial condition by jerk-limited trajectories, the sim as a robot "
                          "driver (--driver) that never writes joints (default: %(default)s)")
    run.add_argument("--no-joint-friction", action="store_true",
                     help="switch the arms' joint friction off")
    run.add_argument("--record", default=None, metavar="FILE.rrd",
                     help="record the episode with the dashboard (open with: rerun FILE.rrd)")
    run.add_argument("--join", action="store_true",
                     help="run on the cell already up at --connect (cell up, compose) instead "
                          "of starting one")
    run.add_argument("--learned", default=None, metavar="FILE.json",
                     help="use the axes and speed of a learner result (cell learn --json) "
                          "instead of the paper's")

    demo = sub.add_parser(
        "demo", help="record a teleoperated demonstration of the master (slave held stiff)",
        epilog="examples:\n  cell demo --out demo.arrows                  scripted teacher, 6 deg\n"
               "  cell demo --source keyboard --out mine.arrows   drive it yourself\n"
               "  cell demo --source replay --replay demo.arrows --out again.arrows\n"
               "format: an Arrow IPC stream, one row per tick (see cell learn, README)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(demo, config_flag="--zenoh-config")
    demo.add_argument("--source", choices=sorted(SOURCES), default="scripted",
                      help="; ".join(f"{k}: {v[1]}" for k, v in SOURCES.items()))
    demo.add_argument("--angle", type=_angle, default=6.0,
                      help="initial orientation error about the tool y axis, degrees "
                           "(default: %(default)s)")
    demo.add_argument("--seed", type=int, default=0,
                      help="seed of the initial pose noise and of the scripted teacher")
    demo.add_argument("--standoff-mm", type=float, default=20.0,
                      help="peg tip before the hole mouth at the start, mm "
                           "(default: %(default)s)")
    demo.add_argument("--replay", default=None, metavar="FILE",
                      help="the demonstration whose leader motions --source replay repeats")
    demo.add_argument("--out", required=True, metavar="FILE.arrows",
                      help="the demonstration file to write")
    demo.add_argument("--time-mode", choices=("lockstep", "realtime"), default=None,
                      help="default: realtime for the keyboard, lockstep otherwise")
    demo.add_argument("--json", action="store_true", help="print the summary as JSON")
    demo.add_argument("--join", action="store_true",
                      help="record on the cell already up at --connect (cell up, compose) "
                           "instead of starting one")
    demo.add_argument("--fused", action="store_true",
                      help="run the cell in this process on the in-memory bus (the same "
                           "demonstration, tick for tick, without processes)")

    learn = sub.add_parser("learn", help="learn compliance parameters from a demonstration",
                           epilog="examples:\n  cell learn demo.arrows\n"
                                  "  cell learn demo.arrows --json > learned.json",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    learn.add_argument("file", metavar="FILE", help="a demonstration recorded by cell demo")
    learn.add_argument("--wrench", choices=("ft", "est", "est-raw"), default="ft",
                       help="environment wrench: ft, the flange F/T sensor (default); est, "
                            "minus the follower's controller wrench (the paper's estimate) "
                            "with its modelled joint friction taken out; est-raw, without")
    learn.add_argument("--json", action="store_true",
                       help="print one JSON object (direction, rotation_direction, "
                            "compliant_translation, compliant_rotation, speed_mps, bic, ...)")

    rob = sub.add_parser(
        "robustness", help="the learner on many demonstrations: held-back seeds x initial "
        "errors, the teacher varied, E at 8 deg with each pushed result",
        epilog="examples:\n  cell robustness                        20 seeds x 4/6/8 deg "
               "(~1 h on 2 cores)\n  cell robustness --seeds 100-101 --angles 6 --no-out\n"
               "  cell robustness --json > robustness.json\n"
               "  cell robustness --scheduler tcp://10.0.0.1:8786   rows on a Dask cluster",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    rob.add_argument("--seeds", type=_int_list, default="100-119",
                     help="seeds, e.g. 100-119 or 100,105")
    rob.add_argument("--angles", default="6,4,8", help="initial errors (deg), comma-separated")
    _add_engine_args(rob)
    rob.add_argument("--default-teacher", action="store_true",
                     help="do not vary the teacher's speed and tremor")
    rob.add_argument("--out", default="results", help="directory for robustness.md/.csv/.json")
    rob.add_argument("--no-out", action="store_true", help="write nothing")
    rob.add_argument("--json", action="store_true", help="print the summary as JSON")
    learner = sub.add_parser(
        "learner", help="the learner service: learns from each recorded demonstration and "
                        "pushes the parameters to both controllers",
        epilog="example:\n  cell learner --connect tcp/127.0.0.1:7447",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(learner, config_flag="--zenoh-config")
    learner.add_argument("--data-dir", default=os.environ.get("CELL_DATA", "."), metavar="DIR",
                         help="read demonstrations only inside it (env CELL_DATA; default: the "
                              "working directory, compose's /data)")
    learner.add_argument("--push-uncertain", action="store_true",
                         help="push results the learner warns about (not determined well)")
    learner.add_argument("--config", type=str.upper, choices=sorted(CONFIGS), default="E",
                         help="which arms are compliant where (default: %(default)s: both, "
                              "at the tooltip)")

    dash = sub.add_parser("dashboard", help="record everything on the bus to Rerun",
                          epilog="examples:\n  cell dashboard --save episode.rrd\n"
                                 "  cell dashboard --spawn\n"
                                 "  cell dashboard --serve-web --web-port 9090  "
                                 "# then open the address it prints\n"
                                 "  rerun episode.rrd        # open a recording",
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(dash)
    dash.add_argument("--save", default=None, metavar="FILE.rrd", help="write a recording")
    dash.add_argument("--spawn", action="store_true", help="open a Rerun viewer")
    dash.add_argument("--serve-web", action="store_true",
                      help="serve the web viewer on localhost (not with --save/--spawn); "
                           "prints the address to open")
    dash.add_argument("--web-port", type=_positive_int, default=9090,
                      help="--serve-web: the viewer page's port (default: %(default)s)")
    dash.add_argument("--grpc-port", type=_positive_int, default=9876,
                      help="--serve-web: the port of the data the page reads "
                           "(default: %(default)s)")
    dash.add_argument("--memory-limit", default="1GB",
                      help="the viewer's memory limit (default: %(default)s)")
    dash.add_argument("--every", type=_positive_int, default=10,
                      help="ticks between time-series samples (default: %(default)s)")
    dash.add_argument("--every-3d", type=_positive_int, default=30,
                      help="ticks between scene updates (default: %(default)s)")

    sweep = sub.add_parser(
        "sweep", help="the convergence region of configurations (Table I)",
        epilog="examples:\n  cell sweep --configs E --reps 5\n"
               "  cell sweep --workers 2 --json > sweep.json\n"
               "  cell sweep --configs B,E --from 4 --to 12 --step 4 --reps 1\n"
               "  cell sweep --scheduler tcp://10.0.0.1:8786   on a running Dask cluster",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_argument("--configs", default="A,B,C,D,E", help="(default: %(default)s)")
    sweep.add_argument("--reps", type=_positive_int, default=5,
                       help="repetitions per angle, seeds 0..N-1 (default: %(default)s)")
    sweep.add_argument("--from", dest="start", type=float, default=4.0,
                       help="first angle, deg (default: %(default)s)")
    sweep.add_argument("--step", type=float, default=1.0, help="deg (default: %(default)s)")
    sweep.add_argument("--to", dest="stop", type=float, default=16.0,
                       help="largest angle tried, deg (default: %(default)s)")
    sweep.add_argument("--signs", default="+,-", help="directions of the error (default: +,-)")
    _add_engine_args(sweep)
    sweep.add_argument("--learned", default=None, metavar="FILE.json",
                       help="the axes and speed of a learner result instead of the paper's")
    sweep.add_argument("--no-joint-friction", action="store_true")
    sweep.add_argument("--json", action="store_true", help="print one JSON object")

    paper = sub.add_parser(
        "paper", help="the paper's experiments end to end: demonstration, learning, Tables I "
                      "and II, plots (make run)",
        epilog="examples:\n  cell paper                      ~15 min, 2 idle cores: results/\n"
               "  cell paper --reps 5 --step 1 --to 16   the paper's protocol (Table I in full)\n"
               "  cell paper --scheduler tcp://10.0.0.1:8786   episodes on a Dask cluster\n"
               "  cell paper --quick --out /tmp/r the same steps, fewest episodes",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    paper.add_argument("--out", default="results", help="(default: %(default)s)")
    _add_engine_args(paper)
    paper.add_argument("--reps", type=_positive_int, default=None,
                       help="sweep repetitions per angle (default: 1)")
    paper.add_argument("--step", type=float, default=None, help="sweep step, deg (default: 4)")
    paper.add_argument("--to", dest="stop", type=float, default=None,
                       help="largest sweep angle tried, deg (default: 12)")
    paper.add_argument("--metric-reps", type=_positive_int, default=None,
                       help="repetitions of B, D, E at 8 deg (default: 5)")
    paper.add_argument("--quick", action="store_true",
                       help="one episode per step (for tests): E at 4 deg, 1 repetition")
    paper.add_argument("--json", action="store_true", help="print the summary as JSON")

    study = _command(sub, "study", "the convergence regions against what the paper does not fix",
                     "cell study --out results", "cell study --parameters joint_stiction "
                     "--reps 1 --step 2", "cell study --parameters contact_friction,stiffness "
                     "--configs A,B,C,D,E --json > study.json")
    study.add_argument("--parameters", default=None,
                       help="comma-separated, from: contact_friction, joint_stiction, "
                            "stiffness, lead_cap, compliant_damping (default: all)")
    study.add_argument("--configs", default="A,B,C,D,E", help="(default: %(default)s)")
    study.add_argument("--reps", type=_positive_int, default=1, help="(default: 1)")
    study.add_argument("--from", dest="start", type=float, default=4.0,
                       help="deg (default: %(default)s)")
    study.add_argument("--step", type=float, default=2.0, help="deg (default: %(default)s)")
    study.add_argument("--to", dest="stop", type=float, default=16.0,
                       help="deg (default: %(default)s)")
    study.add_argument("--workers", type=int, default=2,
                       help="local worker processes (default: 2)")
    study.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://host:8786) instead")
    study.add_argument("--out", default="results", help="(default: %(default)s)")
    study.add_argument("--json", action="store_true", help="print one JSON object")

    health = _command(sub, "health",
                      "exit 0 if a service of the cell is alive (compose health checks)",
                      "cell health sim", "cell health router --connect tcp/127.0.0.1:7447")
    health.add_argument("service", help="a service name: " + ", ".join(s.name for s in SERVICES))
    health.add_argument("--timeout", type=float, default=5.0,
                        help="seconds to wait for its liveliness token (default: %(default)s)")

    topics = _command(sub, "topics", "the live keys of a cell with their types and rates",
                      "cell topics", "cell topics --duration 5 --json")
    topics.add_argument("--duration", type=float, default=2.0,
                        help="seconds to listen (default: %(default)s)")
    topics.add_argument("--json", action="store_true", help="print one JSON object")

    echo = _command(sub, "echo", "print a key's decoded samples as JSON lines as they arrive",
                    "cell echo master/status --count 5", "cell echo events",
                    "cell echo cell/default/v1/slave/state --duration 1")
    echo.add_argument("key", help="a key relative to cell/<id>/v1/ (e.g. master/state) or full")
    echo.add_argument("--count", type=_positive_int, default=None,
                      help="stop after this many samples (default: Ctrl-C)")
    echo.add_argument("--duration", type=float, default=None, help="stop after this many seconds")

    compose = sub.add_parser(
        "compose", help="write docker-compose.yml from the service table",
        epilog="examples:\n  cell compose                   writes docker-compose.yml\n"
               "  cell compose --check           exit 1 if it is not up to date\n"
               "  cell compose --out -           print it",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    compose.add_argument("--out", default="docker-compose.yml", help="(default: %(default)s)")
    compose.add_argument("--check", action="store_true",
                         help="compare instead of writing; exit 1 if the file differs")

    keys = sub.add_parser(
        "keys", help="write the cell's credentials (one password per role) if missing",
        epilog="examples:\n  cell keys                      writes keys/ in this directory\n"
               "  cell keys --keys /data/keys    where compose's volume is\n"
               "  cell keys --rotate master      a new password for the master (restart it "
               "and the router)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    keys.add_argument("--keys", default=os.environ.get("CELL_KEYS", "keys"), metavar="DIR",
                      help="(env CELL_KEYS; default: %(default)s)")
    keys.add_argument("--rotate", default="", metavar="USER[,USER]",
                      help="replace these users' passwords")

    _command(sub, "router", "a Zenoh router the services of a cell connect to (several machines)",
             "cell router --listen tcp/0.0.0.0:7447",
             "cell router --listen tcp/0.0.0.0:7447 --connect tcp/10.0.0.1:7447   a second "
             "machine's router")

    fused = sub.add_parser("fused", help="sim and hold controllers in one process, in memory",
                           epilog="example:\n  cell fused --ticks 2000 --json",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    fused.add_argument("--ticks", type=_positive_int, default=2000)
    fused.add_argument("--angle", type=_angle, default=0.0)
    fused.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _read_json(path: str) -> dict:
    try:
        with open(path) as f:
            return json.load(f)
    except OSError as err:
        raise ValueError(f"cannot read {path}: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not JSON: {err}") from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(message)s", stream=sys.stderr)
    try:
        return _dispatch(args)
    except ValueError as err:  # bad configuration: say what, not a traceback
        print(f"cell {args.command}: error: {err}", file=sys.stderr)
        return 2
    except (CellLost, CellTimeout) as err:  # the cell went away or never answered
        print(f"cell {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.command not in ("sweep", "paper", "robustness", "study"):
            raise
        print(f"cell {args.command}: interrupted", file=sys.stderr)  # its cluster is closed
        return 130


def _dispatch(args: argparse.Namespace) -> int:
    # lazy: only this sub-command's stack (each service process starts faster)
    from .sim_cell.scene import JointFriction, SceneOptions
    from .sim_cell.service import SimConfig

    if args.command == "sim":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.processes import sim_main

        scene = SceneOptions(friction=JointFriction(enabled=not args.no_joint_friction))
        config = SimConfig(mode=args.time_mode, deadline_s=args.deadline,
                           evict_after_s=args.evict_after, max_command_age_s=args.max_command_age,
                           tick_log=args.tick_log, scene=scene, driver=args.driver)
        return sim_main(bus_config_from_args(args), config)
    if args.command == "controller":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.processes import controller_main

        options = ({"status_every": args.status_every, "max_jump": args.max_jump_mm / 1000,
                    "max_jump_rot": math.radians(args.max_jump_deg)}
                   if args.kind == "impedance" else {})
        return controller_main(bus_config_from_args(args), args.kind, args.arm,
                               args.service or args.arm, args.log, **options)
    if args.command == "run":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .experiments.episode import EpisodeRequest, print_result, run_request

        scene = SceneOptions(friction=JointFriction(enabled=not args.no_joint_friction))
        axes = PAPER_AXES if args.learned is None else Axes.from_learned(_read_json(args.learned))
        request = EpisodeRequest(config=args.config, angle_deg=args.angle, seed=args.seed,
                                 scene=scene, axes=axes, reset=args.reset)
        result = run_request(request, fused=args.fused, bus=bus_config_from_args(args),
                             record=args.record, join=args.join)
        if args.json:
            print(json.dumps(result))
        else:
            print_result(result)
        return 0 if result["outcome"] == "success" else 1
    if args.command == "dashboard":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .dashboard.bridge import DashboardConfig
        from .dashboard.run import dashboard_main

        return dashboard_main(bus_config_from_args(args), args.save, args.spawn, args.serve_web,
                              args.memory_limit, DashboardConfig(args.every, args.every_3d),
                              (args.web_port, args.grpc_port))
    if args.command == "up":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.launcher import UpConfig, up_main

        without = tuple(n.strip() for n in args.without.split(",") if n.strip())
        return up_main(UpConfig(bus=bus_config_from_args(args), ticks=args.ticks,
                                angle_deg=args.angle, mode=args.time_mode, record=args.record,
                                without=without))
    if args.command == "demo":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .experiments.demo import DemoConfig, print_summary, record_demo

        mode = args.time_mode or ("realtime" if args.source == "keyboard" else "lockstep")
        cfg = DemoConfig(out=args.out, source=args.source, angle_deg=args.angle, seed=args.seed,
                         standoff_m=args.standoff_mm / 1000, replay=args.replay, mode=mode,
                         bus=bus_config_from_args(args), join=args.join, fused=args.fused)
        summary = record_demo(cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
        if args.json:
            print(json.dumps(summary))
        else:
            print_summary(summary)
        return 0 if summary["rows"] > 0 else 1
    if args.command == "learn":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .learner.report import learn_main

        return learn_main(args.file, args.json, args.wrench)
    if args.command == "robustness":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .experiments.robustness import RobustnessConfig, print_table, run_robustness

        cfg = RobustnessConfig(seeds=args.seeds,
                               angles=tuple(float(a) for a in args.angles.split(",")),
                               vary_teacher=not args.default_teacher, workers=args.workers,
                               scheduler=args.scheduler,
                               out=None if args.no_out else args.out)
        summary = run_robustness(cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
        if args.json:
            print(json.dumps(summary))
        else:
            print_table(summary)
        return 0
    if args.command == "learner":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .learner.service import learner_main

        return learner_main(bus_config_from_args(args), args.config, args.push_uncertain,
                            args.data_dir)
    if args.command == "sweep":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .experiments.pool import Progress
        from .experiments.sweep import SweepConfig, print_sweep, run_sweep

        axes = PAPER_AXES if args.learned is None else Axes.from_learned(_read_json(args.learned))
        signs = tuple({"+": 1, "-": -1}[x.strip()] for x in args.signs.split(",") if x.strip())
        cfg = SweepConfig(configs=tuple(c.strip().upper() for c in args.configs.split(",")),
                          reps=args.reps, start=args.start, step=args.step, stop=args.stop,
                          signs=signs, workers=args.workers, scheduler=args.scheduler,
                          axes=axes, friction=not args.no_joint_friction)
        bar = Progress("[sweep]")
        try:
            result = run_sweep(cfg, progress=bar)
        finally:
            bar.close()
        if args.json:
            print(json.dumps(result.to_json()))
        else:
            print_sweep(result)
        return 0
    if args.command == "paper":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .experiments.paper import QUICK, PaperConfig, print_paper, run_paper

        base = QUICK if args.quick else PaperConfig()
        given = {k: v for k, v in (("reps", args.reps), ("step", args.step), ("stop", args.stop))
                 if v is not None}
        sweep = dataclasses.replace(base.sweep, workers=args.workers, scheduler=args.scheduler,
                                    **given)
        cfg = dataclasses.replace(base, out=args.out, sweep=sweep, **(
            {"metric_reps": args.metric_reps} if args.metric_reps is not None else {}))
        summary = run_paper(cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
        if args.json:
            print(json.dumps({k: v for k, v in summary.items() if k != "sweep"}, default=str))
        else:
            print_paper(summary, args.out)
        return 0
    if args.command == "study":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .experiments.study import PARAMETERS, StudyConfig, print_study, run_study, write_study

        names = tuple(PARAMETERS) if args.parameters is None else tuple(
            x.strip() for x in args.parameters.split(",") if x.strip())
        cfg = StudyConfig(parameters=names, configs=tuple(
            c.strip().upper() for c in args.configs.split(",")), reps=args.reps,
            start=args.start, step=args.step, stop=args.stop, workers=args.workers,
            scheduler=args.scheduler)
        result = run_study(cfg, log=lambda m: print(m, file=sys.stderr, flush=True))
        write_study(Path(args.out), result)
        if args.json:
            print(json.dumps(result, default=str))
        else:
            print_study(result)
        return 0
    if args.command == "health":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.introspect import health_main

        return health_main(bus_config_from_args(args), args.service, args.timeout)
    if args.command == "topics":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.introspect import topics_main

        return topics_main(bus_config_from_args(args), args.duration, args.json)
    if args.command == "echo":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.introspect import echo_main

        return echo_main(bus_config_from_args(args), args.key, args.count, args.duration)
    if args.command == "compose":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.compose import compose_main

        return compose_main(args.out, args.check)
    if args.command == "keys":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .protocol.acl import ROLES, ensure_keys

        rotate = [u.strip() for u in args.rotate.split(",") if u.strip()]
        for user in rotate:
            if user not in ROLES:
                raise ValueError(f"no role {user!r}: one of {', '.join(ROLES)}")
            Path(args.keys, f"{user}.key").unlink(missing_ok=True)
        d = ensure_keys(args.keys)
        print(f"credentials of {', '.join(ROLES)} in {d}/ (never commit them)")
        return 0
    if args.command == "router":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.router import router_main

        return router_main(bus_config_from_args(args))
    if args.command == "fused":
        # lazy: only this sub-command's stack (each service process starts faster)
        from .services.fused import run_fused

        summary = run_fused(args.ticks, args.angle, 0, SimConfig(wait_for_controllers_s=1.0))
        if args.json:
            print(json.dumps(summary.to_json()))
        else:
            # lazy: only this sub-command's stack (each service process starts faster)
            from .services.launcher import print_summary

            print_summary(summary)
        return 0
    raise AssertionError(args.command)


if __name__ == "__main__":
    sys.exit(main())
