"""The ``cell`` command: one console script, one sub-command per job, one module per
sub-command (``add_parser``, which builds it with :func:`.common.command`: its help, examples
and flags, each default read from the command's typed config; and ``run``, which builds that
config and calls its ``main``). Argument parsing lives in this package only; every command that
speaks on the bus takes the same bus flags (``protocol.add_bus_args``: ``--cell-id``,
``--mode``, ``--connect``, ``--listen``, ``--zenoh-config``, ``--keys``, ``--user``).
A refusal of the user's input (:class:`~compliant_cell.protocol.UserError`) prints as one line,
exit status 2; any other exception is a bug and prints its traceback, exit status 1.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import traceback

from ..protocol import UserError
from ..services.placement import CPUS_ENV, parse_cpus, pin
from ..sim_cell.client import CellLost, CellTimeout
from . import (
    analysis,
    compose,
    controller,
    dashboard,
    demo,
    echo,
    fused,
    health,
    keys,
    learn,
    learner,
    paper,
    robustness,
    router,
    run,
    schema,
    sim,
    study,
    sweep,
    topics,
    up,
)
from .common import CommandParser

__all__ = ["main", "build_parser", "COMMANDS"]

#: The sub-commands, in the order ``cell --help`` lists them.
COMMANDS = (up, sim, controller, run, demo, learn, robustness, learner, dashboard, sweep, paper,
            study, analysis, health, topics, echo, schema, compose, keys, router, fused)

EPILOG = """examples:
  cell paper                      the paper's experiments end to end, results/ (make run)
  cell sweep --configs E          the convergence region of E (Table I)
  cell analysis                   the paper's Section III-A predictions against the cell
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
  cell up --pin --ticks 3000      the same 3 s, the sim and controllers each on their CPUs
  cell topics                     the live keys of a cell, their types and rates
  cell echo master/status         its samples, decoded, as they arrive
  cell schema                     every key and message of the wire, with their fields
  cell compose                    write docker-compose.yml from the service table
  cell keys                       write the cell's credentials in keys/ (cell up does too)
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cell", description="A dual-arm Panda cell over Zenoh (master-slave compliance).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    p.add_argument("--cpus", default=os.environ.get(CPUS_ENV), metavar="LIST",
                   help="run on these CPUs only, e.g. 0, 0-1 or 0,2 (env CELL_CPUS; default: "
                        "any); cell up --pin gives the sim and controllers theirs")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           parser_class=CommandParser)
    for module in COMMANDS:
        module.add_parser(sub).set_defaults(run=module.run)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(message)s", stream=sys.stderr)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:  # a service installs its own
        signal.signal(signal.SIGTERM, _terminated)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        # started with Ctrl-C ignored (a shell's background job, a parent's window of its own
        # handling): a command stops on it all the same, as the services do
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if args.cpus:  # before any thread starts: they inherit it
            pin(parse_cpus(args.cpus))
        return args.run(args)
    except UserError as err:  # a refusal of the user's input: say what, not a traceback
        print(f"cell {args.command}: error: {err}", file=sys.stderr)
        return 2
    # the cell went away or never answered (protocol.Unreachable is an OSError), or a file,
    # directory or endpoint it cannot use
    except (CellLost, CellTimeout, OSError) as err:
        print(f"cell {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # what it started is stopped, its files removed, on the way here
        print(f"cell {args.command}: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print(f"cell {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except Exception:  # anything else is a bug: its traceback, to be reported
        traceback.print_exc()
        print(f"cell {args.command}: internal error (a bug; the traceback above says where)",
              file=sys.stderr)
        return 1


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread as Ctrl-C is: the command stops what it started and
    removes its temporary files (its credentials) on the way out."""


def _terminated(*_) -> None:
    raise _Terminated


if __name__ == "__main__":
    sys.exit(main())
