"""The sweep path: an episode's sim core and both arms' controller cores in one thread, with
nothing between them.

:class:`DirectCell` drives the sim's :class:`~..sim_cell.core.SimCore` and one
:class:`~..controllers.follower.Follower` per arm, the same objects the sim and the impedance
controller processes run, in the order a lockstep tick has over the bus: the states of tick k
out, each controller's answer (its tooltip, its command), the step. What the bus adds there is
only transport, so an episode here equals, bit for bit, the same episode over processes and
fused (``tests/test_bit_identity.py``); what it leaves out is what no one of a sweep listens
to: the controllers' status, the events but the outcome, the clock.

From tick 1 on, while each follower would do nothing but its law, a tick is compiled whole
(``services.steady``: both laws, the limit check, the actuation in one call, then the sim
core's step and referee; nine ticks in ten several at a time in one compiled loop with MuJoCo's
step), the same kernels on the same buffers: the same bits again.

With ``listeners`` (a demonstration: ``experiments.demo``) the master's states and statuses of
every tick go out on a node, as the sim and its controller would publish them, and its leader's
targets come back from there; such an episode goes through the followers tick by tick.

A parameter set reaches each controller as the client sends it (an ``ImpedanceParams`` for
tick 0 of the episode, checked by the controller as over the wire), and the result names the
sets each arm applied as the client reports them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from ..controllers.follower import ACK, COMMAND, STATUS, TOOLTIP, Follower
from ..protocol import LEADER, STATE, ImpedanceParams, Node
from ..protocol import STATUS as STATUS_TOPIC
from ..protocol.messages import ARMS
from ..sim_cell.config import SimConfig
from ..sim_cell.core import PendingFault, SimCore, Truth
from ..sim_cell.initial import InitialCondition
from ..sim_cell.summary import EpisodeSummary, ParamsApplied
from .steady import SteadyTick

__all__ = ["DirectCell"]

#: The name the parameters are sent under (a fused or networked episode's client is ``run``).
SENDER = "run"


class _Command(NamedTuple):
    """What the sim reads of a command (``sim_cell.core.Command``)."""

    tau: np.ndarray
    tick: int
    seq: int


class _Tooltip(NamedTuple):
    """What the other arm's follower reads of a tooltip (a ``ToolPose``'s fields)."""

    episode: int
    tick: int
    pos: np.ndarray


class DirectCell:
    """A sim core and one :class:`Follower` per arm, stepped by :meth:`run` (see the
    module). ``config``: the sim's (lockstep; no tick log)."""

    def __init__(self, config: SimConfig | None = None, listeners: Node | None = None):
        """``listeners``: a node on which the master's states and its controller's status of
        every tick are published, as the sim and the controller would, and from which the
        master takes its leader's targets: a demonstration's leader and recorder
        (``experiments.demo``) on the sweep path."""
        config = config or SimConfig()
        if config.mode != "lockstep" or config.tick_log is not None or config.driver:
            raise ValueError("the direct path runs lockstep episodes without a tick log, "
                             "reset by teleport")
        self.core = SimCore(config)
        self.followers = {arm: Follower(arm, status_every=1 if listeners and arm == "master"
                                        else None) for arm in ARMS}
        self._other = {"master": self.followers["slave"], "slave": self.followers["master"]}
        self._version = 0
        self._states = self._statuses = None
        if listeners is not None:
            self._states = listeners.publisher(STATE, "master")
            self._statuses = listeners.publisher(STATUS_TOPIC, "master")
            listeners.subscribe(LEADER, self.followers["master"].on_leader, arm="master")

    def run(self, params: dict[str, dict], angle_deg: float, seed: int = 0,
            ticks: int | None = None, until_outcome: bool = True,
            truth: list[Truth] | None = None, standoff: float = 0.0,
            started: Callable[[int], object] | None = None,
            stop: Callable[[], bool] | None = None) -> EpisodeSummary:
        """Reset to ``angle_deg`` with the seeded noise (the tip ``standoff`` m before the
        mouth), give each arm its ``params`` (the fields of an ``ImpedanceParams``) from tick
        0, and run ``ticks`` ticks, until the outcome or until ``stop()`` says so after a tick;
        return the summary as a client has it (``params``, ``params_changed``). ``truth``:
        collects the sim's ground-truth samples (every ``clock_every`` ticks); ``started``:
        called with the new episode's number after the reset, before its parameters."""
        core, followers = self.core, self.followers
        cfg = core.config
        ic = InitialCondition.noisy(angle_deg, seed, cfg.angle_noise_deg, cfg.lateral_noise)
        core.reset(replace(ic, standoff=standoff), seed)
        if started is not None:
            started(core.episode)
        given = {}
        for arm, fields in params.items():
            self._version += 1
            given[arm] = self._version
            followers[arm].on_params(ImpedanceParams(
                sender=SENDER, arm=arm, version=self._version, apply_episode=core.episode,
                apply_tick=0, **fields))
        refused = [f for arm in ARMS for t, f in followers[arm].take()
                   if t == ACK and not f["accepted"]]
        if refused:
            raise ValueError(f"{refused[0]['arm']} refused its parameters: "
                             f"{refused[0]['reason']}")
        core.begin(dict.fromkeys(ARMS, True), ticks, until_outcome)
        applied: dict[str, list[ParamsApplied]] = {arm: [] for arm in ARMS}
        rejections: dict[str, int] = {}
        going_on = ticks is None or ticks > 0
        steady_tried = False
        while going_on:
            cmds = None
            # from tick 1: compiled, when it can be (not when a caller looks after each tick)
            if not steady_tried and core.tick >= 1 and stop is None:
                steady_tried = True
                steady = SteadyTick.start(core, followers)
                if steady is not None:
                    going_on, stopped = steady.run(truth)
                    if stopped is None:  # the episode ended
                        continue
                    cmds = {arm: _Command(tau, core.tick, 0) for arm, tau in stopped.items()}
            if cmds is None:
                cmds = self._through_followers(given, applied)
            fault = None
            for arm, _, why in core.violations(cmds):
                rejections["limits"] = rejections.get("limits", 0) + 1
                fault = fault or PendingFault(arm, why, core.tick)
            going_on = core.end_tick(cmds, fault) and not (stop is not None and stop())
            core.keep_truth(truth)
        summary = core.finish(rejections, {})
        core.events.clear()
        changed = any(not p.own or p.tick != 0 for runs in applied.values() for p in runs)
        return EpisodeSummary.model_validate({**summary.to_json(), "params": applied,
                                              "params_changed": changed})

    def _through_followers(self, given: dict[str, int],
                           applied: dict[str, list[ParamsApplied]]) -> dict[str, _Command]:
        """A tick's states through both followers: their commands, each arm's tooltip to the
        other, the parameter sets applied (into ``applied``; ``given``: the versions sent)."""
        followers, cmds = self.followers, {}
        for reading in self.core.sense():
            arm = reading.arm
            follower = followers[arm]
            if self._states is not None and arm == "master":
                self._states.put(**reading.fields())
            follower.control(reading)
            for topic, out in follower.take():
                if topic == STATUS and self._statuses is not None:
                    self._statuses.put(**out)
                elif topic == COMMAND:
                    cmds[arm] = _Command(out["tau"], out["tick"], 0)
                elif topic == TOOLTIP:
                    self._other[arm].on_other_tip(_Tooltip(out["episode"], out["tick"],
                                                           out["pos"]))
                elif topic == ACK and out.get("applied_tick") is not None:
                    applied[arm].append(ParamsApplied(
                        version=out["version"], requested_by=out["requested_by"],
                        tick=out["applied_tick"], own=given.get(arm) == out["version"]))
        return cmds
