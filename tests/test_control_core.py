"""The controller core without I/O (``control.core``): the straight-line law on buffers equals
the law written with the reference functions of ``control``, allocates nothing per tick, and the
physics step spares the repeated stages without changing a bit."""

from __future__ import annotations

import tracemalloc

import mujoco
import numpy as np
import pytest

from compliant_cell.control import (
    TORQUE_LIMIT,
    TORQUE_RATE_LIMIT,
    ArmKinematics,
    advance_line,
    check_params,
    impedance_wrench,
    limit_torque,
    rotation_error,
    wrench_to_torque,
)
from compliant_cell.control.core import LawState, step
from compliant_cell.control.workpieces import TOOLTIP_OFFSETS
from compliant_cell.protocol import ImpedanceParams
from compliant_cell.sim_cell.physics import Cell

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _params(speed: float, max_lead: float = 0.01):
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3))
    k_f = a @ a.T * 300.0  # anisotropic, off-diagonal, positive definite
    return check_params("master", ImpedanceParams(
        sender="test", arm="master", version=1, coc="tooltip", k_f=k_f.tolist(),
        k_theta=np.diag([80.0, 0.0, 50.0]).tolist(), damping_ratio=0.9,
        compliant_damping_f=20.0, compliant_damping_theta=1.0, direction=[0.0, 0.6, 0.8],
        speed=speed, max_lead=max_lead, nullspace_stiffness=10.0))


def _reference(kin, offset, x_star, r_star, q_null, tau_prev, q, dq, dt, p):
    """The law as the services computed it before the core: one function per equation."""
    kin.update(q)
    x, r = kin.pose_at(offset)
    jac = kin.jacobian_at(offset)
    twist = jac @ dq
    if p.speed > 0:
        x_star = advance_line(x_star, x, r @ p.direction, p.speed, dt, p.max_lead)
    pos_err = r.T @ (x_star - x)
    rot_err = rotation_error(r_star, r)
    wrench = impedance_wrench(pos_err, rot_err, r.T @ twist[:3], r.T @ twist[3:], p.gains)
    tau_req = wrench_to_torque(jac, np.concatenate([r @ wrench[:3], r @ wrench[3:]]), q, dq,
                               q_null, p.nullspace_stiffness)
    tau = limit_torque(tau_req, tau_prev, TORQUE_LIMIT, TORQUE_RATE_LIMIT, 0.001)
    return tau, wrench, np.concatenate([pos_err, rot_err]), tau_req, x_star


@pytest.mark.parametrize("speed,lead", [(0.0, 0.004), (0.01, 0.004), (0.1, 0.004), (0.1, None)])
def test_the_core_computes_the_reference_law(speed, lead):
    rng = np.random.default_rng(int(speed * 1000))
    kin = ArmKinematics(TOOLTIP_OFFSETS["master"])
    law = LawState(kin)
    offset = np.array([0.0, 0.0, kin.tooltip_offset])
    p = _params(speed, max_lead=lead)
    law.observe(Q0)
    law.anchor(offset)
    law.x_star += [0.003, -0.002, 0.005]  # an error to correct, beyond the lead cap
    turn = np.empty(4)
    mujoco.mju_axisAngle2Quat(turn, np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8]),
                              0.05)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, turn)
    law.r_star[:] = law.r_star @ mat.reshape(3, 3)
    x_star, r_star, q_null, tau_prev = (law.x_star.copy(), law.r_star.copy(), law.q_null.copy(),
                                        law.tau.copy())
    for _ in range(20):  # successive ticks: the rate limit and the line carry over
        q = Q0 + rng.normal(0, 0.05, 7)
        dq = rng.normal(0, 0.3, 7)
        tau_ref, wrench, err, tau_req, x_star = _reference(kin, offset, x_star, r_star, q_null,
                                                           tau_prev, q, dq, 0.001, p)
        law.observe(q)
        tau, status = step(law, dq, 0.001, p)
        np.testing.assert_allclose(law.x_star, x_star, rtol=0, atol=1e-15)
        np.testing.assert_allclose(status.wrench, wrench, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(status.pose_error, err, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(status.tau_requested, tau_req, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-9, atol=1e-9)
        tau_prev = tau_ref
    assert np.abs(tau).max() > 1.0  # the comparison was not between zeros


def test_a_tick_allocates_no_arrays():
    kin = ArmKinematics(TOOLTIP_OFFSETS["slave"])
    law = LawState(kin)
    p = _params(0.01)
    dq = np.full(7, 0.1)
    law.observe(Q0)
    law.anchor(np.array([0.0, 0.0, kin.tooltip_offset]))
    for _ in range(10):
        step(law, dq, 0.001, p)
    tracemalloc.start()
    try:
        before, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for _ in range(200):
            law.observe(Q0)
            step(law, dq, 0.001, p)
        after, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # the smallest array numpy allocates (7 floats) takes 56 B of data plus its object: a tick
    # that allocated one per tick would keep or peak far above this
    assert after - before < 512 and peak - before < 1024, (after - before, peak - before)


def test_the_cells_step_is_mj_step_bit_for_bit_with_the_new_states_kinematics():
    """The same motion as ``mj_step``; the F/T read after it is ``mj_step``'s (of the step's
    start, with the command just applied); joints, poses and contacts are the new state's."""
    ours, ref = Cell(), Cell()
    at_end = mujoco.MjData(ref.model)
    ft = np.concatenate([np.arange(h.ft_force_adr, h.ft_force_adr + 3) for h in ours.arms.values()]
                        + [np.arange(h.ft_torque_adr, h.ft_torque_adr + 3)
                           for h in ours.arms.values()])
    rng = np.random.default_rng(0)
    for i in range(300):  # the arms pushed about: the pieces move, the solver works
        tau = {a: rng.normal(0, 5.0, 7) for a in ours.arms}
        for cell in (ours, ref):
            for a, t in tau.items():
                cell.actuate(a, t)
        ours.step()
        mujoco.mj_step(ref.model, ref.data)
        assert np.array_equal(ours.data.qpos, ref.data.qpos), i
        assert np.array_equal(ours.data.qvel, ref.data.qvel), i
        assert np.array_equal(ours.data.sensordata[ft], ref.data.sensordata[ft]), i
        mujoco.mj_copyData(at_end, ref.model, ref.data)
        mujoco.mj_forward(ref.model, at_end)
        assert np.array_equal(ours.data.site_xpos, at_end.site_xpos), i
        assert ours.data.ncon == at_end.ncon, i
    assert np.abs(ours.data.qvel).max() > 1e-3  # it moved


def test_the_reflex_reads_the_flange_force_in_each_arms_base_frame():
    """The referee's reflex (franka_ros's Cartesian collision stop) on plain floats: the flange
    force's largest component in the arm's base frame, counted over consecutive ticks, equals
    ``|R_base^T R_flange f|`` computed with arrays."""
    from compliant_cell.sim_cell.outcome import OutcomeCriteria, Referee

    cell = Cell()
    referee = Referee(cell, OutcomeCriteria(reflex_force=20.0, reflex_ticks=3))
    d = cell.data
    rng = np.random.default_rng(5)
    forces = {arm: tuple(rng.normal(0.0, 30.0, 3).tolist()) for arm in cell.arms}
    expected = {}
    for arm, h in cell.arms.items():
        r = d.xmat[h.base_body].reshape(3, 3).T @ d.site_xmat[h.flange_site].reshape(3, 3)
        expected[arm] = float(np.abs(r @ np.array(forces[arm])).max())
    over = [a for a in cell.arms if expected[a] > 20.0]
    big = {a: (f if a in over else (0.0, 0.0, 0.0)) for a, f in forces.items()}
    assert over, expected  # seed 5: at least one arm over 20 N
    assert referee._reflex(big) is None and referee._reflex(big) is None
    arm, force = referee._reflex(big)  # the third tick over the threshold
    assert arm == over[0]
    assert force == pytest.approx(expected[arm], rel=1e-12)
    assert referee._reflex({a: (0.0, 0.0, 0.0) for a in cell.arms}) is None  # the count restarts


@pytest.mark.parametrize("arm", ["master", "slave"])
def test_the_compiled_flange_kinematics_are_mujocos(arm):
    """The law's flange pose and Jacobian (``flange_kinematics`` on the arm's chain) against
    ``mj_kinematics`` and ``mj_jacSite`` of the same model, over the joints' whole range."""
    from compliant_cell.control.kinematics import flange_kinematics

    kin = ArmKinematics(TOOLTIP_OFFSETS[arm])
    lo, hi = kin.model.jnt_range[:7].T
    rng = np.random.default_rng(11)
    x, r, jac = np.zeros(3), np.zeros((3, 3)), np.zeros((6, 7))
    for _ in range(100):
        q = rng.uniform(lo, hi)
        flange_kinematics(kin.chain, q, x, r, jac)
        kin.update(q)
        x_ref, r_ref = kin.pose("wrist")
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-13)
        np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-13)
        np.testing.assert_allclose(jac, kin.jacobian("wrist"), rtol=0, atol=1e-13)
