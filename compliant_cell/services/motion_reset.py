"""A reset by motion, orchestrated from outside the cell: what a cell's sequencer does with real
robots.

:func:`reset_by_motion` asks the sim for a ``motion`` reset (a new episode, nothing written; the
sim reports the arms' joints and the initial condition it drew), plans the way there
(:func:`..sim_cell.approach.plan_reset`: ruckig segments within the Panda's limits), gives each
controller its waypoints (``JointMotion``), and runs that episode as the phase ``reset`` for the
plan's duration. The controllers track the trajectories with joint torques through the usual
command keys; the sim only steps. The episode that follows (a second ``motion`` reset, which
writes nothing either) starts where the arms came to rest.
"""

from __future__ import annotations

import math

from ..protocol.messages import ARMS
from ..sim_cell.approach import plan_reset
from ..sim_cell.initial import InitialCondition
from .client import CellClient

__all__ = ["reset_by_motion"]


def reset_by_motion(client: CellClient, angle_deg: float, seed: int = 0,
                    standoff_m: float = 0.0, timeout: float = 600.0) -> dict:
    """Drive both arms to the initial condition of ``angle_deg`` (noise from ``seed``); return
    the reset episode's summary (the sim's ``finished`` event) with the plan's ``phases``.
    Raises ``ValueError`` if a controller refuses its waypoints."""
    mark = client.mark()
    event = client.reset_event(angle_deg, seed, standoff_m, mark, mode="motion")
    d = event.detail
    ic = InitialCondition(angle_deg=d["angle_deg"], standoff=d["standoff"],
                          lateral=tuple(d["lateral"]))
    plan = plan_reset(d["q"], ic)
    versions = {arm: client.send_motion(arm, episode=event.episode, start_tick=0,
                                        **plan.message_fields(arm)) for arm in ARMS}
    for arm, version in versions.items():
        ack = client.wait_ack(arm, version, timeout=60.0, scheduled=True)
        if not ack.accepted:
            raise ValueError(f"{arm} refused its reset motion: {ack.reason}")
    client.control("start", ticks=math.ceil(plan.duration / d["dt_s"]), phase="reset")
    summary = dict(client.wait_event("finished", timeout=timeout, after=mark).detail)
    summary["phases"] = [[name, round(t0, 4), round(t1, 4)] for name, t0, t1 in plan.phases]
    return summary
