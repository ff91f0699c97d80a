"""``cell demo``: record a teleoperated demonstration of the master (slave held stiff)."""

from __future__ import annotations

import argparse
import json
import sys

from ..protocol import bus_config_from_args
from ..teleop.sources import SOURCES
from .common import angle, command, defaults, non_negative, output_file, seed


def add_parser(sub) -> argparse.ArgumentParser:
    return command(
        sub, "demo", "record a teleoperated demonstration of the master (slave held stiff)",
        "cell demo --out demo.arrows                  scripted teacher, 6 deg",
        "cell demo --source keyboard --out mine.arrows   drive it yourself (real time, the "
        "cell in this process)",
        "cell demo --source replay --replay demo.arrows --out again.arrows",
        flags=_flags,
        notes="format: an Arrow IPC stream, one row per tick (see cell learn, README)")


def _flags(parser: argparse.ArgumentParser) -> None:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.demo import DemoConfig

    d = defaults(DemoConfig)
    parser.add_argument("--source", choices=sorted(SOURCES), default=d.source,
                        help="; ".join(f"{k}: {v.description}" for k, v in SOURCES.items()))
    parser.add_argument("--angle", type=angle, default=d.angle_deg,
                        help="initial orientation error about the tool y axis, degrees")
    parser.add_argument("--seed", type=seed, default=d.seed,
                        help="seed of the initial pose noise and of the scripted teacher")
    parser.add_argument("--standoff-mm", type=non_negative, default=round(d.standoff_m * 1000, 9),
                        help="peg tip before the hole mouth at the start, mm")
    parser.add_argument("--replay", default=d.replay, metavar="FILE",
                        help="the demonstration whose leader motions --source replay repeats")
    parser.add_argument("--out", type=output_file, required=True, metavar="FILE.arrows",
                        help="the demonstration file to write")
    parser.add_argument("--time-mode", choices=("lockstep", "realtime"), default=None,
                        help=f"default: realtime for the keyboard, {d.mode} otherwise")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--join", action="store_true",
                        help="record on the cell already up at --connect (cell up, compose) "
                             "instead of starting one")
    cell = parser.add_mutually_exclusive_group()
    cell.add_argument("--fused", action="store_true",
                      help="run the cell in this process (the same demonstration, tick for "
                           "tick, without processes: in lockstep on the sweep path; the "
                           "keyboard's default, in real time on the in-memory bus: no leader "
                           "step is late)")
    cell.add_argument("--processes", action="store_true",
                      help="run the cell as processes (the default but for the keyboard)")
    parser.add_argument("--no-hand", action="store_true",
                        help="keyboard: keys only, the master's target stiff (by default a "
                             "modelled hand gives way to the contact the F/T measures, as a "
                             "person's on a force-feedback device; see README)")


def run(args: argparse.Namespace) -> int:
    # lazy: this command's own stack only (every other command starts without it)
    from ..experiments.demo import DemoConfig, print_summary, record_demo

    keyboard = args.source == "keyboard"
    mode = args.time_mode or ("realtime" if keyboard else defaults(DemoConfig).mode)
    fused = args.fused or (keyboard and not (args.processes or args.join))
    cfg = DemoConfig(out=args.out, source=args.source, angle_deg=args.angle, seed=args.seed,
                     standoff_m=args.standoff_mm / 1000, replay=args.replay, mode=mode,
                     bus=bus_config_from_args(args), join=args.join, fused=fused,
                     hand=not args.no_hand)
    summary = record_demo(cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps(summary))
    else:
        print_summary(summary)
    return 0 if summary["rows"] > 0 else 1
