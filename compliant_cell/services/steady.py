"""The sweep path's steady tick: both arms' laws, their limit check and their actuation in one
compiled call.

From tick 1 of an episode on the sweep path (tick 0 gives the parameters, anchors the laws and
answers through the followers as over the bus), while nothing but the law runs (no parameters
waiting, no reset by motion, no leader, no smooth start), a tick of :class:`SteadyTick` is
:func:`commands_kernel` (both arms' states as their drivers report them, the sensing noise
included, each arm's law with its CoC and published tooltip, the sim's check of both commands
against the Panda's limits, both actuations) and then the sim core's step, referee and events
(:meth:`~..sim_cell.core.SimCore.advance`). The ticks due no event of the sim, nine in ten, go
several at a time through :func:`steady_ticks`: that kernel, MuJoCo's step called by address
(:mod:`~..sim_cell.mjcall`), the sensing's and the referee's kernels, in one compiled loop.

The kernel calls the compiled pieces a follower's tick and the sim's tick call, in their order
(``control.core``'s :func:`~..control.core.observe_kernel`,
:func:`~..control.core.move_coc_kernel`, :func:`~..control.core.law_kernel`,
:func:`~..control.core.point_kernel`; ``control.limits``' check; ``sim_cell.kernels``'
:func:`~..sim_cell.kernels.clip_torque`) on the same buffers: an episode is the same, bit for
bit, as through the followers and over the bus (``tests/test_bit_identity.py``). What it skips
is what the sweep path never reads: the commands and tooltips as messages, the controllers'
outboxes. A command beyond the limits ends the steady ticks before it is applied; that tick
goes through the followers' commands and :meth:`~..sim_cell.core.SimCore.end_tick`, as every
fault does.
"""

from __future__ import annotations

import numba
import numpy as np

from ..control import limits
from ..control.core import (
    OFFSETS,
    law_kernel,
    move_coc_kernel,
    observe_kernel,
    other_coc_kernel,
    point_kernel,
)
from ..control.limits import _over
from ..controllers.follower import DT, Follower
from ..protocol.messages import ARMS
from ..sim_cell.core import SimCore
from ..sim_cell.kernels import clip_torque, referee_decide, referee_tick, sense_arms
from ..sim_cell.mjcall import call_model_data, step_addresses
from ..sim_cell.noise import SensingNoise
from ..sim_cell.scene import TORQUE_LIMIT as ACTUATOR_LIMIT

__all__ = ["SteadyTick", "commands_kernel", "steady_ticks"]

_Q, _DQ, _TAU = OFFSETS["q"], OFFSETS["dq"], OFFSETS["tau"]
#: The columns of an arm's row of the kernel's ``arm_f``: the speed along eq. 2 (m/s), whether
#: the CoC is the other arm's tooltip, whether the arm publishes its tooltip, its own tooltip in
#: its flange frame (m), the other arm's base in this arm's (rotation, then translation, m).
_SPEED, _OTHER_COC, _PUBLISHES, _OWN_TIP, _ROT, _SHIFT, _ARM_F = 0, 1, 2, 3, 6, 15, 18
#: A row of the kernel's ``idx``: the arm's joints' addresses in ``qpos``, its dofs', its
#: first actuator.
_QADR, _DOFADR, _ACT0, _IDX = 0, 7, 14, 15
#: A state's noise per arm in a row of ``SensingNoise.rows``: its joints' first.
_NOISE_PER_ARM = SensingNoise._PER_ARM


@numba.njit("i8(f8[::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[:], f8[:], f8[:], "
            "i8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8, f8[:], "
            "f8, f8, f8[:], f8[:, ::1], i8, f8)", cache=True, nogil=True)
def commands_kernel(buf0, buf1, pvec0, pvec1, chain0, chain1, qpos, qvel, ctrl, idx, arm_f, tips,
                    last, commanded, applied, allowed, limit, tol, rate_step, actuator_limit,
                    noise, row, dt):  # pragma: no cover - compiled; tested bit for bit
    """One steady tick's commands, checked and applied (see the module). Arm ``a`` (0: the
    master, 1: the slave) has the law buffer and parameters ``buf{a}``, ``pvec{a}``, the chain
    ``chain{a}``, row ``a`` of ``idx``, ``arm_f`` (:data:`_ARM_F` columns), ``tips`` (its
    tooltip published the tick before: position, then 1 if there is one), ``last`` (its command
    the tick before), ``commanded`` and ``applied`` (the sim's buffers). ``noise``: the block of
    the episode's sensing noise and ``row`` this tick's row (-1: none); ``dt``: the period since
    the last state (s); ``allowed``, ``limit``, ``tol``: the sim's check (the torque change a
    tick allows, the Panda's limits, the tolerance); ``rate_step``, ``actuator_limit``: the
    actuators'.

    Returns 0 when both commands were applied; else ``a + 1`` of the first arm whose command is
    beyond the limits, with nothing applied (the caller's fault). The arguments before
    ``noise`` stay the same over an episode (:attr:`SteadyTick.fixed`)."""
    new_tips = np.zeros((2, 4))
    off = np.empty(3)
    for a in range(2):
        buf = buf0 if a == 0 else buf1
        f = arm_f[a]
        for j in range(7):
            if row >= 0:
                buf[_Q + j] = qpos[idx[a, _QADR + j]] + noise[row, _NOISE_PER_ARM * a + j]
            else:
                buf[_Q + j] = qpos[idx[a, _QADR + j]]
        observe_kernel(buf, chain0 if a == 0 else chain1)
        own = f[_OWN_TIP:_OWN_TIP + 3]
        if f[_OTHER_COC] > 0:  # the other arm's tooltip of the tick before, else its own
            if tips[1 - a, 3] > 0:
                other_coc_kernel(buf, f[_ROT:_ROT + 9].reshape((3, 3)), f[_SHIFT:_SHIFT + 3],
                                 tips[1 - a, 0:3], off)
            else:
                off[:] = own
            move_coc_kernel(buf, off)
        for j in range(7):
            buf[_DQ + j] = qvel[idx[a, _DOFADR + j]]
        law_kernel(buf, pvec0 if a == 0 else pvec1, dt, f[_SPEED])
        if f[_PUBLISHES] > 0:
            point_kernel(buf, own, new_tips[a, 0:3])
            new_tips[a, 3] = 1.0
    tips[:, :] = new_tips
    for a in range(2):
        buf = buf0 if a == 0 else buf1
        if _over(buf[_TAU:_TAU + 7], last[a], True, allowed, limit, tol) != 0:
            return a + 1
    for a in range(2):
        buf = buf0 if a == 0 else buf1
        last[a] = buf[_TAU:_TAU + 7]
        commanded[a] = buf[_TAU:_TAU + 7]
        clip_torque(commanded[a], applied[a], rate_step, actuator_limit, ctrl, idx[a, _ACT0])
    return 0


#: Entries of :func:`steady_ticks`' ``clock``: the sim's time (s, ``data.time``), the episode's
#: start (s), the step (s), the latest net contact force (N), the depth (m), angle (deg) and
#: deepest depth (m) the referee has; of its ``stamps``: the stamp (ns) of the last tick
#: applied, whether the outcome was decided before, the stamp of the last tick tried.
_TIME, _T0, _STEP, _FORCE, _DEPTH, _ANGLE, _DEEPEST = range(7)
_PREV, _DECIDED, _TRIED = range(3)


@numba.njit(cache=True)  # holds the GIL: the bindings' MuJoCo warning and error handlers
def steady_ticks(buf0, buf1, pvec0, pvec1, chain0, chain1, qpos, qvel, ctrl, idx, arm_f, tips,
                 last, commanded, applied, allowed, limit, tol, rate_step, actuator_limit,
                 noise, row0, mj, xpos, xmat, site_xpos, site_xmat, sensordata, sense_at, tool,
                 sensed, q, q_prev, dist, w_master, w_slave, peak_ft, tip, mouth, hole_z, peg_z,
                 window, window_at, criteria, clock, stamps, ticks):  # pragma: no cover
    """Up to ``ticks`` steady ticks in one call, none of them due an event of the sim (see
    :meth:`SteadyTick.run`): each :func:`commands_kernel` (its arguments first; ``noise`` and
    the first tick's ``row0``, -1: none), the physics step (``mj``: :func:`step_addresses`),
    the sensing (:func:`~..sim_cell.kernels.sense_arms`' arguments) and the referee's
    (:func:`~..sim_cell.kernels.referee_tick`'s, then :func:`referee_decide`'s), in the order
    of a tick through :meth:`~..sim_cell.core.SimCore.advance`. ``clock`` and ``stamps``: see
    their entries (updated).

    Returns how many ticks were stepped and why it stopped: 0 (all of them), the outcome code
    the referee decided on the last (``referee_decide``), or ``-(a + 1)`` when arm ``a``'s
    command of the tick after them is beyond the limits (not applied: the caller's fault)."""
    for k in range(ticks):
        stamp = round(clock[_TIME] * 1e9)
        stamps[_TRIED] = stamp
        dt = (stamp - stamps[_PREV]) / 1e9
        bad = commands_kernel(buf0, buf1, pvec0, pvec1, chain0, chain1, qpos, qvel, ctrl, idx,
                              arm_f, tips, last, commanded, applied, allowed, limit, tol,
                              rate_step, actuator_limit, noise, row0 + k if row0 >= 0 else -1,
                              dt if dt > 0 else DT)
        if bad:
            return k, -bad
        stamps[_PREV] = stamp
        call_model_data(mj[1], mj[2], mj[3])  # mj_step2
        call_model_data(mj[0], mj[2], mj[3])  # mj_step1
        clock[_TIME] += clock[_STEP]  # as mj_step2 advanced data.time
        sense_arms(xpos, xmat, site_xpos, site_xmat, sensordata, sense_at, tool, sensed)
        depth, angle = referee_tick(q, q_prev, dist, w_master, w_slave, peak_ft, tip, mouth,
                                    hole_z, peg_z)
        clock[_DEPTH], clock[_ANGLE] = depth, angle
        if depth > clock[_DEEPEST]:
            clock[_DEEPEST] = depth
        kind = referee_decide(depth, angle, clock[_TIME] - clock[_T0], clock[_FORCE], window,
                              window_at, criteria)
        if kind != 0 and stamps[_DECIDED] == 0:
            return k + 1, kind
    return ticks, 0


class SteadyTick:
    """The steady ticks of one episode on the sweep path (see the module): made at tick 1 by
    :meth:`start` when every condition of them holds (else ``None``), stepped by :meth:`run`."""

    def __init__(self, core: SimCore, followers: dict[str, Follower]):
        self.core, self.followers = core, followers
        cell = core.cell
        self._laws = [followers[a].law for a in ARMS]
        self._pvecs = [followers[a].law.params_vector(followers[a].params) for a in ARMS]
        self._idx = np.zeros((len(ARMS), _IDX), dtype=np.int64)
        self._arm_f = np.zeros((len(ARMS), _ARM_F))
        self._tips = np.zeros((len(ARMS), 4))
        self._last = np.zeros((len(ARMS), 7))
        for i, arm in enumerate(ARMS):
            h, fol = cell.arms[arm], followers[arm]
            self._idx[i, _QADR:_QADR + 7] = h.qpos
            self._idx[i, _DOFADR:_DOFADR + 7] = h.dof
            self._idx[i, _ACT0] = cell.view(arm).act0
            p = fol.params
            rot, shift = fol._to_own_base
            self._arm_f[i, _SPEED] = p.speed
            self._arm_f[i, _OTHER_COC] = p.coc == "other_tooltip"
            self._arm_f[i, _PUBLISHES] = p.publish_tooltip
            self._arm_f[i, _OWN_TIP:_OWN_TIP + 3] = fol._own_tip
            self._arm_f[i, _ROT:_ROT + 9] = np.asarray(rot).ravel()
            self._arm_f[i, _SHIFT:_SHIFT + 3] = shift
            # its tooltip of the tick before, as the other arm's follower has it
            tip = followers[ARMS[1 - i]].latest_tip(core.tick)
            if tip is not None:
                self._tips[i, :3], self._tips[i, 3] = tip, 1.0
            self._last[i] = core.arms[arm].last_tau
        self._no_noise = np.zeros((1, _NOISE_PER_ARM * len(ARMS)))

    @classmethod
    def start(cls, core: SimCore, followers: dict[str, Follower]) -> SteadyTick | None:
        """The steady ticks from here, if both arms' last commands were those of the tick
        before and each follower runs its law alone (:meth:`Follower.steady`)."""
        if core.driver is not None or core.run is None or core.run.log is not None:
            return None
        for arm in ARMS:
            rec = core.arms[arm]
            if (not rec.active or rec.last_tau is None or rec.last_tick != core.tick - 1
                    or not followers[arm].steady(core.episode, core.tick)):
                return None
        return cls(core, followers)

    def fixed(self) -> tuple:
        """:func:`commands_kernel`'s arguments that stay the same over the episode: the laws'
        buffers, parameters and chains, the sim's data arrays, the arms' addresses and figures,
        their tooltips and last commands, the sim's check (the Panda's limits read now, as the
        sim's own check reads them) and the actuators' limits."""
        cell, laws = self.core.cell, self._laws
        d = cell.data
        return (laws[0].buf, laws[1].buf, *self._pvecs, laws[0].chain, laws[1].chain, d.qpos,
                d.qvel, d.ctrl, self._idx, self._arm_f, self._tips, self._last, cell.commanded,
                cell.applied, limits.rate_allowance(cell.dt), limits.TORQUE_LIMIT,
                limits.TORQUE_TOLERANCE, cell._rate_step, ACTUATOR_LIMIT)

    def run(self, truth: list | None) -> tuple[bool, dict | None]:
        """Steady ticks until the episode ends or a command is beyond the limits: (whether the
        episode goes on, and then the tick's commands as the followers would have sent them, for
        the caller's fault).

        The ticks due no event of the sim go several at a time through :func:`steady_ticks`:
        all but the tick whose step samples the referee's net contact force (its contacts are
        read from Python, every ``force_every_s``); a run of them ends at the tick of a
        ground-truth sample, so the sim's outbox holds what it would after single ticks. A
        cell that needs Python on every tick (a referee with a reflex threshold, joints with
        breakaway friction) takes them one at a time."""
        core, cell = self.core, self.core.cell
        noise, noisy, fixed = core._noise, core._noisy, self.fixed()
        rows = self._no_noise
        stamp = prev = self.followers[ARMS[0]].stamp_ns
        ticks, bad, going_on = 0, 0, True
        several = self._several(fixed)
        while going_on:
            n = 0 if several is None else self._how_many()
            if n:
                stepped, code, stamp, prev = self._ticks(several, n, prev)
                ticks += stepped
                if code < 0:
                    bad = -code
                    break
                if stepped:
                    referee = core.run.referee
                    outcome = (referee.decided(code, cell.data.time - referee.t0) if code
                               else None)
                    going_on = core.stepped(stepped, outcome)
                    core.keep_truth(truth)
                continue
            stamp = cell.time_ns
            dt = (stamp - prev) / 1e9
            if noisy:
                row = noise.next_row()
                rows = noise.rows
            else:
                row = -1
            bad = commands_kernel(*fixed, rows, row, dt if dt > 0 else DT)
            if bad:
                break
            ticks += 1
            prev = stamp
            going_on = core.advance()
            core.keep_truth(truth)
        self._settle(ticks, stamp, bool(bad))
        if not bad:
            return going_on, None
        return True, {arm: law.tau.copy() for arm, law in zip(ARMS, self._laws, strict=True)}

    def _several(self, fixed: tuple) -> tuple | None:
        """:func:`steady_ticks`' arguments that stay the same over the episode (its
        ``commands_kernel`` ones, ``fixed``, then the physics', the sensing's and the
        referee's), or
        ``None`` when this cell needs Python on every tick (see :meth:`run`)."""
        core, cell = self.core, self.core.cell
        referee = core.run.referee
        if (cell._stribeck is not None or referee.c.reflex_force is not None
                or referee._q is None):
            return None
        self._clock = np.zeros(7)  # the time, force and deepest depth are set by each call
        self._clock[_T0], self._clock[_STEP] = referee.t0, cell.dt
        self._stamps = np.zeros(3, dtype=np.int64)
        w_master, w_slave = referee._wrench
        return (fixed, step_addresses(cell.model, cell.data),
                (*cell._sense_from, cell._sense_at, cell._tool, cell._sensed),
                (referee._q, referee._q_prev, referee._dist_all, w_master, w_slave,
                 referee._peak_ft, referee._tip, referee._mouth, referee._hole_z,
                 referee._peg_z, referee._window, referee._window_at, referee._criteria))

    def _how_many(self) -> int:
        """How many of the next ticks may go at once: none if the next one samples the net
        contact force; else up to that sample, the next ground-truth sample (included) and the
        run's last tick (:meth:`_ticks` holds them to the noise block's rows too)."""
        core = self.core
        run, referee = core.run, core.run.referee
        every = referee._force_every
        if referee._n % every == 0:
            return 0
        n = every - referee._n % every
        clock = core.config.clock_every
        n = min(n, clock - core.tick % clock)
        if run.ticks is not None:
            n = min(n, run.ticks - run.n)
        return max(n, 0)

    def _ticks(self, several: tuple, n: int, prev: int) -> tuple[int, int, int, int]:
        """Up to ``n`` ticks through :func:`steady_ticks`, the sim's records brought up to
        date: (ticks stepped, the kernel's code, the stamp of the last tick tried and of the
        last applied)."""
        core, cell = self.core, self.core.cell
        referee = core.run.referee
        fixed, mj, sense, ref = several
        clock, stamps = self._clock, self._stamps
        clock[_TIME], clock[_FORCE] = cell.data.time, referee.force
        clock[_DEEPEST] = referee.max_depth
        stamps[_PREV], stamps[_DECIDED] = prev, referee.outcome is not None
        if core._noisy:  # the rows left in the block: a new one is drawn between calls
            rows, row0, left = core._noise.ahead()
            n = min(n, left)
        else:
            rows, row0 = self._no_noise, -1
        stepped, code = steady_ticks(*fixed, rows, row0, mj, *sense, *ref, clock, stamps, n)
        if core._noisy:
            core._noise.skip(stepped + (code < 0))
        if stepped:
            if clock[_TIME] != cell.data.time:
                raise RuntimeError(f"the compiled ticks' clock ({clock[_TIME]!r} s) left the "
                                   f"sim's ({cell.data.time!r} s)")
            referee._n += stepped
            referee.depth, referee.angle = float(clock[_DEPTH]), float(clock[_ANGLE])
            referee.max_depth = float(clock[_DEEPEST])
            cell._solved = False
        return stepped, int(code), int(stamps[_TRIED]), int(stamps[_PREV])

    def _settle(self, ticks: int, stamp: int, bad: bool) -> None:
        """What the followers and the sim's records hold after the steady ticks, as if each tick
        had gone through them: the tick and stamp each follower saw last (the tick not applied,
        when ``bad``), each arm's commands applied and the last of them."""
        core = self.core
        for i, arm in enumerate(ARMS):
            rec, fol = core.arms[arm], self.followers[arm]
            fol.passed(core.tick if bad else core.tick - 1, stamp)
            if ticks:
                rec.applied += ticks
                rec.last_tau, rec.last_tick = self._last[i].copy(), core.tick - 1
