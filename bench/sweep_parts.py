"""Where a sweep-path tick goes: each part's thread CPU time, MuJoCo's collision in a bare step,
and the floor of the tick (its C and compiled calls with none of the Python around them).

    .venv/bin/python bench/sweep_parts.py [--ticks 3000]

0. Configuration E at 8 deg on the sweep path (``services.direct``) for ``--ticks`` ticks as
   sweeps run it: nine ticks in ten several at a time in one compiled call
   (``services.steady.steady_ticks``), the tenth (the referee's net force sample) from Python.
1. The same a tick at a time (as the tenth is), every
   part of the tick wrapped in a thread-CPU timer (each wrapper adds about 0.3 us to what it
   times): the compiled commands (``services.steady``: both arms' laws, the limit check, the
   actuation), the sim core's advance and within it the two halves of the physics step, the
   sensing and the referee. Per tick, in microseconds.
2. From the episode's last state (in contact): a bare ``mj_step``, ``mj_collision`` alone, and
   the step without contacts (MuJoCo's ``mjDSBL_CONTACT``).
3. The floor: from that state, the same C and compiled calls a tick makes (the commands'
   kernel, ``mj_step2`` and ``mj_step1``, the sensing and the referee's kernels), back to back
   from Python, beside a bare ``mj_step``. What the real tick costs beyond it is the Python
   bookkeeping around those calls.

The machine's speed drifts within a minute; each figure is the median of 5 rounds (3 and 2).
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco

from compliant_cell.control.presets import CONFIGS, arm_params
from compliant_cell.protocol.messages import ARMS
from compliant_cell.services import steady
from compliant_cell.services.direct import DirectCell
from compliant_cell.sim_cell import core as sim_core
from compliant_cell.sim_cell import outcome, physics
from compliant_cell.sim_cell.config import SimConfig
from compliant_cell.sim_cell.kernels import referee_tick, sense_arms

PARAMS = {arm: arm_params(CONFIGS["E"], arm) for arm in ARMS}
ROUNDS = 5


#: The parts timed, in the order printed: where each is, and its name here.
PARTS = [(steady, "commands_kernel", "both laws, limit check, actuation (compiled)"),
         (sim_core.SimCore, "advance", "the sim core's advance"),
         (physics.mujoco, "mj_step2", "  mj_step2 (forces, solve, integrate)"),
         (physics.mujoco, "mj_step1", "  mj_step1 (kinematics, collision)"),
         (physics.Cell, "_sense", "  sensing (after the step)"),
         (outcome.Referee, "update", "  the referee"),
         (outcome.Referee, "after_solve", "  the referee's net contact force (every 10 ms)")]


def _wrapped(spent: dict[str, int]) -> list[tuple[object, str, object]]:
    """Wrap each part in a thread-CPU timer adding to ``spent``; return what to restore."""
    saved = []
    for owner, name, key in PARTS:
        plain = getattr(owner, name)
        saved.append((owner, name, plain))

        def timed(*args, _plain=plain, _key=key, **kwargs):
            t0 = time.thread_time_ns()
            try:
                return _plain(*args, **kwargs)
            finally:
                spent[_key] = spent.get(_key, 0) + time.thread_time_ns() - t0
        setattr(owner, name, timed)
    return saved


def compiled(ticks: int) -> float:
    """The tick as sweeps run it (us), no part timed."""
    cell = DirectCell(SimConfig())
    cell.run(PARAMS, 8.0, ticks=50, until_outcome=False)  # kernels loaded, caches warm
    t0 = time.thread_time_ns()
    summary = cell.run(PARAMS, 8.0, ticks=ticks, until_outcome=False)
    return (time.thread_time_ns() - t0) / summary.ticks / 1e3


def parts(ticks: int) -> tuple[dict[str, float], float, DirectCell]:
    """A tick at a time: (per part, us a tick), the whole tick (us), and the cell at the
    episode's end."""
    cell = DirectCell(SimConfig())
    cell.run(PARAMS, 8.0, ticks=50, until_outcome=False)  # kernels loaded, caches warm
    spent: dict[str, int] = {}
    several = steady.SteadyTick._several
    steady.SteadyTick._several = lambda self, fixed: None
    saved = _wrapped(spent) + [(steady.SteadyTick, "_several", several)]
    try:
        t0 = time.thread_time_ns()
        summary = cell.run(PARAMS, 8.0, ticks=ticks, until_outcome=False)
        total = time.thread_time_ns() - t0
    finally:
        for owner, name, plain in saved:
            setattr(owner, name, plain)
    n = summary.ticks
    return {k: v / n / 1e3 for k, v in spent.items()}, total / n / 1e3, cell


def _per_call(f, n: int = 300) -> float:
    t0 = time.thread_time_ns()
    for _ in range(n):
        f()
    return (time.thread_time_ns() - t0) / n / 1e3


def physics_split(cell: DirectCell) -> dict[str, float]:
    """From the cell's state: a bare step, the collision alone, the step without contacts (us)."""
    m, d = cell.core.cell.model, cell.core.cell.data
    work = mujoco.MjData(m)

    def from_state(f):
        def run():
            mujoco.mj_copyData(work, m, d)
            f()
        return run
    copy_only = _per_call(from_state(lambda: None))
    out = {"bare mj_step": _per_call(from_state(lambda: mujoco.mj_step(m, work))) - copy_only,
           "  mj_collision alone": _per_call(from_state(lambda: mujoco.mj_collision(m, work)))
           - copy_only}
    flags = m.opt.disableflags
    m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        out["  mj_step without contacts"] = _per_call(
            from_state(lambda: mujoco.mj_step(m, work))) - copy_only
    finally:
        m.opt.disableflags = flags
    return out


def floor(cell: DirectCell) -> tuple[float, float]:
    """(the floor's tick, a bare mj_step) in us, from the cell's state (see the module)."""
    sim = cell.core.cell
    m, d = sim.model, sim.data
    start = mujoco.MjData(m)
    mujoco.mj_copyData(start, m, d)
    ticks = steady.SteadyTick(cell.core, cell.followers)
    fixed, no_noise = ticks.fixed(), ticks._no_noise
    referee = cell.core.run.referee

    def tick():
        steady.commands_kernel(*fixed, no_noise, -1, 0.001)
        mujoco.mj_step2(m, d)
        mujoco.mj_step1(m, d)
        sense_arms(*sim._sense_from, sim._sense_at, sim._tool, sim._sensed)
        referee_tick(referee._q, referee._q_prev, referee._dist_all, *referee._wrench,
                     referee._peak_ft, referee._tip, referee._mouth, referee._hole_z,
                     referee._peg_z)

    work = mujoco.MjData(m)

    def bare():
        mujoco.mj_step(m, work)
    mujoco.mj_copyData(work, m, start)
    bare_us = _per_call(bare, 200)
    mujoco.mj_copyData(d, m, start)
    floor_us = _per_call(tick, 200)
    mujoco.mj_copyData(d, m, start)
    return floor_us, bare_us


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=3000,
                   help="ticks of E at 8 deg timed part by part (default: 3000)")
    args = p.parse_args()
    if args.ticks < 500:
        p.error("--ticks must be at least 500 (the peg reaches the hole after about 400)")
    spent: dict[str, list[float]] = {}
    split: dict[str, list[float]] = {}
    floors, bares, totals, whole = [], [], [], []
    for _ in range(ROUNDS):
        whole.append(compiled(args.ticks))
        per_part, total, cell = parts(args.ticks)
        totals.append(total)
        for k, v in per_part.items():
            spent.setdefault(k, []).append(v)
        for k, v in physics_split(cell).items():
            split.setdefault(k, []).append(v)
        f, b = floor(cell)
        floors.append(f)
        bares.append(b)
    med = statistics.median
    print(f"0. a sweep-path tick of E at 8 deg, {args.ticks} ticks, as sweeps run it: "
          f"{med(whole):.1f} us a tick")
    print(f"1. the same a tick at a time, the parts wrapped in timers: "
          f"{med(totals):.1f} us a tick")
    for _, _, k in PARTS:
        print(f"   {k:48s} {med(spent[k]):7.2f} us")
    print("2. from its last state, in contact:")
    for k, v in split.items():
        print(f"   {k:48s} {med(v):7.2f} us")
    print(f"3. the floor: {med(floors):.1f} us against a bare mj_step of {med(bares):.1f} us from "
          f"the same state: {med(floors) / med(bares):.2f}x")


if __name__ == "__main__":
    main()
