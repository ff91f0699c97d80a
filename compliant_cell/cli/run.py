"""``cell run``: run one episode of a configuration (the paper's, an analysis case, or one of
one's own from a file or the arm flags) and print it."""

from __future__ import annotations

import argparse
import json

from ..control.presets import CONFIGS, find_configuration, with_configurations
from ..protocol import UserError, bus_config_from_args
from .common import (
    add_episode_args,
    angle,
    command,
    config_name,
    defaults,
    episode_args,
    output_file,
    seed,
)


def add_parser(sub) -> argparse.ArgumentParser:
    return command(sub, "run", "run one episode of a configuration and print it",
                   "cell run --config E --angle 8",
                   "cell run --config B --angle 12 --seed 3 --fused --json",
                   "cell run --config E --angle 8 --reset motion",
                   "cell run --config E --angle 8 --gains franka_ros_largest --joint-stiction 1 "
                   "--fused",
                   "cell run --config M-rot-wrist --angle 8 --fused",
                   "cell run --configs-file examples/configurations.toml --config "
                   "E-tilted-slave --angle 8 --fused",
                   "cell run --master-rotation task --slave-coc wrist --slave-rotation 0,1,0 "
                   "--angle 8 --fused",
                   flags=_flags)


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.episode import EpisodeRequest

    d = defaults(EpisodeRequest)
    parser.add_argument("--config", type=config_name, default=None, metavar="NAME",
                        help="; ".join(f"{k}: {c.description}" for k, c in CONFIGS.items())
                        + "; or a name of --configs-file (any case; default: the arm flags' "
                          "configuration)")
    parser.add_argument("--angle", type=angle, required=True,
                        help="initial orientation error about the tool y axis, degrees")
    parser.add_argument("--seed", type=seed, default=d.seed, help="seed of the initial-pose noise")
    parser.add_argument("--fused", action="store_true",
                        help="run the cell in this process: on the sweep path (the sim's and "
                             "both controllers' cores, no bus), or with --record or --reset "
                             "motion on the in-memory bus")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--reset", choices=("teleport", "motion"), default=d.reset,
                        help="teleport: the sim writes the initial joints (sweeps); motion: the "
                             "arms start at the home pose and the controllers drive them to the "
                             "initial condition by jerk-limited trajectories, the sim as a robot "
                             "driver (--driver) that never writes joints")
    parser.add_argument("--record", type=output_file, default=None, metavar="FILE.rrd",
                        help="record the episode with the dashboard (open with: rerun FILE.rrd)")
    parser.add_argument("--pin", action="store_true",
                        help="over processes: the sim and controllers on CPUs of their own, as "
                             "cell up --pin")
    parser.add_argument("--join", action="store_true",
                        help="run on the cell already up at --connect (cell up, compose) instead "
                             "of starting one")
    add_episode_args(parser)


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.episode import EpisodeRequest, print_result, run_request

    scene, gains, axes, custom, own = episode_args(args)
    if args.config is None and own is None:
        raise UserError("say what to run: --config NAME, or a configuration of one's own by "
                        "the arm flags (--master-coc, --slave-rotation, ...)")
    if args.config is not None and own is not None and args.config != own.name:
        raise UserError(f"the arm flags define configuration {own.name!r} (--name), and "
                        f"--config names {args.config!r}: one or the other")
    config = own if args.config is None else find_configuration(
        args.config, with_configurations(custom))
    request = EpisodeRequest(config=config.name, angle_deg=args.angle, seed=args.seed,
                             scene=scene, axes=axes, reset=args.reset, gains=gains,
                             configuration=config)
    result = run_request(request, fused=args.fused, bus=bus_config_from_args(args),
                         record=args.record, join=args.join, pin=args.pin)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print_result(result)
    return 0 if result.outcome == "success" else 1
