"""A controller of your own, written only against ``compliant_cell.protocol``: it takes the
place of one arm's controller in a running cell (``cell up --without master``).

    python examples/minimal_controller.py --arm master --connect tcp/127.0.0.1:7447 --keys keys

(``--keys``: the credentials ``cell up`` wrote; its session authenticates as the arm, the role
whose place it takes.)

It answers every state of its arm with joint torques for the same episode and tick (a
joint-space PD that holds the posture the arm had when the episode began; gravity is the robot's
own business, as on a real Panda): naming the episode, a command still on its way when a stop or
a reset ends the episode is dropped rather than taken for the next one's tick. It refuses
impedance parameters with a reason (so a client is not kept waiting), and announces its
liveliness under the arm's name, which is how the sim knows the arm is driven. Replace
``torque`` with your control law.
"""

from __future__ import annotations

import argparse
import signal
import threading

import numpy as np

from compliant_cell.protocol import (
    ARMS,
    COMMAND,
    PARAMS,
    PARAMS_ACK,
    STATE,
    ArmState,
    ImpedanceParams,
    add_bus_args,
    bus_config_from_args,
    open_node,
)

# franka_ros' joint_impedance_example_controller gains, stable on the real Panda at 1 kHz
STIFFNESS = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])  # N m/rad
DAMPING = np.array([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])  # N m s/rad


def torque(q: np.ndarray, dq: np.ndarray, q_hold: np.ndarray) -> np.ndarray:
    return STIFFNESS * (q_hold - q) - DAMPING * dq


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", choices=ARMS, required=True)
    add_bus_args(parser)
    args = parser.parse_args()
    node = open_node(bus_config_from_args(args), args.arm)  # the service name the sim expects
    command = node.publisher(COMMAND, args.arm)
    ack = node.publisher(PARAMS_ACK, args.arm)
    hold = {"episode": None, "q": np.zeros(7)}

    def on_state(s: ArmState) -> None:
        q, dq = np.asarray(s.q), np.asarray(s.dq)
        if s.episode != hold["episode"]:  # a new episode: hold where the arm is now
            hold.update(episode=s.episode, q=q.copy())
        command.put(arm=args.arm, episode=s.episode, tick=s.tick, stamp_ns=s.stamp_ns,
                    tau=torque(q, dq, hold["q"]).tolist())

    def on_params(p: ImpedanceParams) -> None:
        ack.put(arm=args.arm, version=p.version, accepted=False,
                reason="the minimal controller takes no impedance parameters")

    node.subscribe(STATE, on_state, arm=args.arm)
    node.subscribe(PARAMS, on_params, arm=args.arm)
    node.announce()
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"minimal controller of the {args.arm} arm in cell {args.cell_id!r}", flush=True)
    stop.wait()
    node.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
