"""``cell sim``: the physics service."""

from __future__ import annotations

import argparse

from ..protocol import bus_config_from_args
from .common import command, defaults, episode_file, positive_float


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "sim", "the physics service",
                   "cell sim --listen tcp/127.0.0.1:7447 --tick-log ep.npz",
                   flags=_flags, bus="listens")


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..sim_cell.service import SimConfig

    d = defaults(SimConfig)
    parser.add_argument("--time-mode", choices=("lockstep", "realtime"), default=d.mode,
                        help="lockstep: each tick waits for the controllers' commands; "
                             "realtime: the sim steps on the wall clock")
    parser.add_argument("--deadline", type=positive_float, default=d.deadline_s,
                        help="lockstep: report a controller slower than this, seconds")
    parser.add_argument("--evict-after", type=positive_float, default=d.evict_after_s,
                        help="lockstep: evict a silent controller after this, seconds")
    parser.add_argument("--max-command-age", type=positive_float, default=d.max_command_age_s,
                        help="realtime: never apply a command older than this, seconds, counted "
                             "in ticks (1 ms each) from the tick it answers")
    parser.add_argument("--tick-log", type=episode_file, default=d.tick_log, metavar="FILE.npz",
                        help="write each episode's per-tick log to this .npz ({episode} expands)")
    parser.add_argument("--no-joint-friction", action="store_true",
                        help="switch the arms' static and viscous joint friction off")
    parser.add_argument("--driver", action="store_true",
                        help="stand in for robot drivers: start at the home pose, never write "
                             "joint positions after start-up (resets by motion only), refuse "
                             "commands beyond the Panda's torque and torque-rate limits, count "
                             "motion beyond its joint limits")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..services.processes import sim_main
    from ..sim_cell.scene import JointFriction, SceneOptions
    from ..sim_cell.service import SimConfig

    scene = SceneOptions(friction=JointFriction(enabled=not args.no_joint_friction))
    config = SimConfig(mode=args.time_mode, deadline_s=args.deadline,
                       evict_after_s=args.evict_after, max_command_age_s=args.max_command_age,
                       tick_log=args.tick_log, scene=scene, driver=args.driver)
    return sim_main(bus_config_from_args(args), config)
