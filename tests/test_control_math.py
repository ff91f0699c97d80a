"""Control math: the impedance law at the CoC, frames, limits, parameter checks, kinematics."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from pydantic import ValidationError

from compliant_cell.control import (
    CELL_GAINS,
    TORQUE_LIMIT,
    TORQUE_RATE_LIMIT,
    ArmKinematics,
    Gains,
    ImpedanceGains,
    ParamError,
    advance_line,
    check_fields,
    check_params,
    damping_matrix,
    impedance_wrench,
    limit_torque,
    rotation_error,
    wrench_to_torque,
)
from compliant_cell.control.presets import CONFIGS, PAPER_AXES, ArmSetup, Axes, arm_params
from compliant_cell.control.workpieces import TOOLTIP_OFFSETS
from compliant_cell.protocol import ImpedanceParams, UserError
from compliant_cell.sim_cell.initial import InitialCondition
from compliant_cell.sim_cell.physics import Cell
from compliant_cell.sim_cell.scene import JointFriction, SceneOptions

K_F = np.eye(3) * CELL_GAINS.stiff_k_f  # the cell's stiff gains, as the controllers use them
K_T = np.eye(3) * CELL_GAINS.stiff_k_theta


@pytest.fixture(scope="module")
def still_cell():
    """The real arm model with gravity, contacts and joint friction off: only our torques act."""
    cell = Cell(SceneOptions(friction=JointFriction(enabled=False)))
    cell.model.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_GRAVITY
                                    | mujoco.mjtDisableBit.mjDSBL_CONTACT)
    cell.reset(InitialCondition(5.0, standoff=0.01))
    return cell


def _joint_accelerations(cell: Cell, arm: str, tau: np.ndarray) -> np.ndarray:
    """Joint accelerations when ``tau`` acts and nothing else: zero iff ``tau`` is static."""
    d = cell.data
    d.qvel[:] = 0
    d.ctrl[:] = 0
    d.ctrl[cell.arms[arm].actuators] = tau
    mujoco.mj_forward(cell.model, d)
    return d.qacc[cell.arms[arm].dof].copy()


@pytest.mark.parametrize("arm", ["master", "slave"])
@pytest.mark.parametrize("coc", ["wrist", "tooltip"])
def test_one_centimetre_offset_gives_k_times_it_at_the_coc(still_cell, arm, coc):
    cell = still_cell
    h = cell.arms[arm]
    kin = ArmKinematics(TOOLTIP_OFFSETS[arm])
    q = cell.data.qpos[h.qpos].copy()
    kin.update(q)
    x, r = kin.pose(coc)
    offset_tool = np.array([0.0, 0.01, 0.0])  # 1 cm along the tool y axis
    gains = ImpedanceGains.from_stiffness(K_F, K_T, 1.0, 20.0, 1.0)
    wrench_tool = impedance_wrench(offset_tool, np.zeros(3), np.zeros(3), np.zeros(3), gains)
    np.testing.assert_allclose(wrench_tool[:3], [0.0, 15.0, 0.0])
    wrench = np.concatenate([r @ wrench_tool[:3], r @ wrench_tool[3:]])
    tau = wrench_to_torque(kin.jacobian(coc), wrench, q, np.zeros(7), q_null=q, k_null=10.0)
    # Physically: an opposite external force of 15 N applied at the CoC leaves the arm static.
    site = h.flange_site if coc == "wrist" else h.tooltip_site
    d = cell.data
    d.qpos[h.qpos] = q
    mujoco.mj_kinematics(cell.model, d)
    body = cell.model.site_bodyid[site]
    d.xfrc_applied[:] = 0
    qfrc = np.zeros(cell.model.nv)
    p_world = d.site_xpos[site].copy()
    f_world = cell.data.xmat[h.base_body].reshape(3, 3) @ wrench[:3]
    mujoco.mj_applyFT(cell.model, d, -f_world, np.zeros(3), p_world, body, qfrc)
    d.qfrc_applied[:] = qfrc
    qacc = _joint_accelerations(cell, arm, tau)
    d.qfrc_applied[:] = 0
    assert np.abs(qacc).max() < 1e-6, qacc


def test_a_compliant_axis_gives_no_spring_force():
    k = np.diag([0.0, CELL_GAINS.stiff_k_f, CELL_GAINS.stiff_k_f])  # compliant along x
    gains = ImpedanceGains.from_stiffness(k, K_T, 1.0, 20.0, 1.0)
    w = impedance_wrench(np.array([0.05, 0.0, 0.0]), np.zeros(3), np.zeros(3), np.zeros(3), gains)
    assert np.all(w == 0)
    w = impedance_wrench(np.zeros(3), np.zeros(3), np.array([0.1, 0.0, 0.0]), np.zeros(3), gains)
    np.testing.assert_allclose(w[:3], [-2.0, 0.0, 0.0])  # damping stays: 20 N s/m * 0.1 m/s


def test_damping_follows_stiffness_with_a_ratio():
    k = np.array([[1000.0, 0, 0], [0, 0.0, 0], [0, 0, 400.0]])
    d = damping_matrix(k, ratio=0.7, compliant_damping=5.0)
    np.testing.assert_allclose(np.diag(d), [2 * 0.7 * np.sqrt(1000), 5.0, 2 * 0.7 * 20.0])
    # a rotated stiffness gets its damping in the same principal axes
    rot = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    np.testing.assert_allclose(damping_matrix(rot @ k @ rot.T, 0.7, 5.0), rot @ d @ rot.T,
                               atol=1e-9)


def test_wrench_at_tooltip_and_wrist_are_related_by_the_lever():
    kin = ArmKinematics(TOOLTIP_OFFSETS["master"])
    kin.update(np.array([0.1, 0.2, -0.1, -1.4, 0.3, 2.8, -1.2]))
    x_w, _ = kin.pose("wrist")
    x_t, _ = kin.pose("tooltip")
    f, t = np.array([3.0, -2.0, 7.0]), np.array([0.2, 0.1, -0.3])
    tau_tip = kin.jacobian("tooltip").T @ np.concatenate([f, t])
    tau_wrist = kin.jacobian("wrist").T @ np.concatenate([f, t + np.cross(x_t - x_w, f)])
    np.testing.assert_allclose(tau_tip, tau_wrist, atol=1e-10)


def test_rotation_error_is_in_the_current_tool_frame():
    r = np.eye(3)
    c, s = np.cos(0.1), np.sin(0.1)
    r_star = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # 0.1 rad about y
    np.testing.assert_allclose(rotation_error(r_star, r), [0, 0.1, 0], atol=1e-12)
    np.testing.assert_allclose(rotation_error(r_star, r_star), 0, atol=1e-12)


def test_torques_respect_the_pandas_limits():
    tau_prev = np.zeros(7)
    huge = np.full(7, 500.0)
    for _ in range(200):
        tau = limit_torque(huge, tau_prev, TORQUE_LIMIT, TORQUE_RATE_LIMIT, 0.001)
        assert np.all(np.abs(tau - tau_prev) <= TORQUE_RATE_LIMIT * 0.001 + 1e-12)
        assert np.all(np.abs(tau) <= TORQUE_LIMIT)
        tau_prev = tau
    np.testing.assert_allclose(tau, np.minimum(200 * 1.0, TORQUE_LIMIT))


def test_the_line_target_cannot_run_away_from_a_jammed_arm():
    x = np.zeros(3)
    x_star = np.zeros(3)
    d = np.array([0.0, 0.0, 1.0])
    for _ in range(10_000):  # 10 s at 1 cm/s against a wall
        x_star = advance_line(x_star, x, d, 0.01, 0.001, max_lead=0.01)
    assert x_star @ d == pytest.approx(0.01)
    free = advance_line(np.zeros(3), np.zeros(3), d, 0.01, 0.001, 0.01)
    assert free @ d == pytest.approx(1e-5)


def _valid(**over) -> ImpedanceParams:
    """A set of the slave's parameters as the wire brings it (every field within its bounds),
    with fields ``over`` replaced; built without the message's own validation, so the check
    meets what decoding lets through."""
    fields = dict(sender="test", arm="slave", version=1, coc="tooltip", k_f=K_F.tolist(),
                  k_theta=K_T.tolist(),
                  damping_ratio=1.0, compliant_damping_f=20.0, compliant_damping_theta=1.0,
                  direction=[0.0, 0.0, 1.0], speed=0.01, max_lead=0.01)
    fields.update(over)
    return ImpedanceParams.model_construct(**fields)


@pytest.mark.parametrize("over, words", [
    ({"k_f": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, "k_f is not symmetric"),
    ({"k_theta": np.diag([10.0, -5.0, 10.0]).tolist()}, "k_theta is not positive semi-definite"),
    ({"k_f": (np.ones((3, 3)) * 2000.0).tolist()}, "k_f eigenvalue 6000 N/m exceeds 5000"),
    ({"direction": [0.0, 0.0, 0.9]}, "unit 3-vector"),
])
def test_invalid_parameters_are_refused_with_the_reason(over, words):
    """What no field can say: each entry of that stiffness is within its bound."""
    with pytest.raises(ParamError) as err:
        check_params("slave", _valid(**over))
    assert words in str(err.value) and "slave" in str(err.value)


@pytest.mark.parametrize("over, words", [
    ({"coc": "elbow"}, "coc: Input should be 'wrist', 'tooltip' or 'other_tooltip'"),
    ({"k_f": np.diag([1e5, 1.0, 1.0]).tolist()}, "k_f.0.0: Input should be less than or equal "
                                                 "to 5000"),
    ({"k_f": [[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]]}, "k_f.0.0: Input should be a finite"),
    ({"speed": -0.01}, "speed: Input should be greater than or equal to 0"),
    ({"damping_ratio": float("inf")}, "damping_ratio: Input should be a finite number"),
    ({"max_lead": 0.06}, "max_lead: Input should be less than or equal to 0.05"),
])
def test_the_fields_bounds_are_the_messages_checked_without_a_bus(over, words):
    with pytest.raises(ParamError) as err:
        check_fields("slave", over)
    assert str(err.value).startswith(f"slave: {words}"), err.value
    assert err.value.field == next(iter(over))
    with pytest.raises(ValidationError):  # the same bounds a decoder holds the wire to
        ImpedanceParams(sender="test", arm="slave", version=1, **over)


def test_the_messages_defaults_are_the_cells_one_table():
    """``Gains()`` is the cell's, every figure of it the message's default; an arm's start
    (stiff at its tooltip, still) is the message with nothing set."""
    assert Gains() == CELL_GAINS
    assert ImpedanceParams(sender="t", arm="master", version=1) == ImpedanceParams(
        sender="t", arm="master", version=1, **CELL_GAINS.params(ArmSetup(), PAPER_AXES))
    p = check_fields("master", {})
    assert np.allclose(p.gains.k_f, np.eye(3) * CELL_GAINS.stiff_k_f)
    assert (p.damping_ratio, p.compliant_damping_f, p.compliant_damping_theta,
            p.nullspace_stiffness, p.max_lead, p.speed, p.coc) == (
        CELL_GAINS.damping_ratio, CELL_GAINS.compliant_damping_f,
        CELL_GAINS.compliant_damping_theta, CELL_GAINS.nullspace_stiffness, CELL_GAINS.max_lead,
        0.0, "tooltip")


@pytest.mark.parametrize("over, words", [
    ({"stiff_k_f": 6000.0}, "Gains.stiff_k_f = 6000.0 refused: k_f.0.0: Input should be less "
                            "than or equal to 5000"),
    ({"stiff_k_theta": -1.0}, "Gains.stiff_k_theta = -1.0 refused: k_theta is not positive "
                              "semi-definite"),
    ({"speed": 0.5}, "Gains.speed = 0.5 refused: speed: Input should be less than or equal to "
                     "0.1"),
    ({"nullspace_stiffness": float("nan")}, "Gains.nullspace_stiffness = nan refused: "
                                            "nullspace_stiffness: Input should be a finite"),
])
def test_bad_gains_are_refused_as_they_are_made_in_one_line(over, words):
    with pytest.raises(UserError) as err:
        replace(CELL_GAINS, **over)
    assert str(err.value).startswith(words) and "\n" not in str(err.value), err.value


def test_an_arms_parameters_are_checked_before_any_bus():
    with pytest.raises(UserError, match="^the parameters of an arm with CoC tooltip, .*moving: "
                                        "speed: Input should be less than or equal to 0.1"):
        arm_params(CONFIGS["E"], "master", Axes(speed=0.2))


def test_configurations_make_the_learned_axes_compliant():
    g = CELL_GAINS
    e = arm_params(CONFIGS["E"], "slave", gains=g)
    assert np.allclose(e["k_f"], np.diag([0, g.stiff_k_f, g.stiff_k_f]))
    assert np.allclose(e["k_theta"], np.diag([g.stiff_k_theta, 0, g.stiff_k_theta]))
    assert e["nullspace_stiffness"] == g.nullspace_stiffness and e["max_lead"] == g.max_lead
    assert e["speed"] == 0 and arm_params(CONFIGS["E"], "master")["speed"] > 0
    c_master = arm_params(CONFIGS["C"], "master", gains=g)
    assert np.allclose(c_master["k_f"], K_F) and np.allclose(c_master["k_theta"], K_T)
    assert arm_params(CONFIGS["A"], "master")["coc"] == "wrist"
    for name in "ABCDE":
        for arm in ("master", "slave"):
            check_params(arm, ImpedanceParams(sender="test", arm=arm, version=1,
                                               **arm_params(CONFIGS[name], arm)))


def test_arm_kinematics_agrees_with_the_sim_and_finite_differences():
    cell = Cell()
    cell.reset(InitialCondition(8.0))
    for arm in cell.arms:
        sensed = cell.sense(arm)
        kin = ArmKinematics(TOOLTIP_OFFSETS[arm])
        kin.update(sensed.q)
        pos, rot = kin.pose("wrist")
        np.testing.assert_allclose(pos, sensed.flange_pos, atol=1e-9)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, rot.ravel())
        assert abs(abs(quat @ sensed.flange_quat) - 1) < 1e-9
        jac = kin.jacobian("tooltip")
        eps = 1e-6
        x0, _ = kin.pose("tooltip")
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = eps
            kin.update(sensed.q + dq)
            np.testing.assert_allclose((kin.pose("tooltip")[0] - x0) / eps, jac[:3, i], atol=1e-5)
        kin.update(sensed.q)


def test_the_kinematics_without_the_link_meshes_are_the_same():
    """A controller's model drops the links' meshes (its copy takes under a millisecond); the
    dashboard's keeps them to draw the arm. Both give the same poses and Jacobians, bit for
    bit."""
    rng = np.random.default_rng(3)
    light = ArmKinematics(TOOLTIP_OFFSETS["master"])
    drawn = ArmKinematics(TOOLTIP_OFFSETS["master"], meshes=True)
    assert light.model.nmesh == 0 and drawn.model.nmesh > 0
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 7)
        light.update(q)
        drawn.update(q)
        for frame in ArmKinematics.FRAMES:
            for a, b in zip(light.pose(frame), drawn.pose(frame), strict=True):
                np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(light.jacobian(frame), drawn.jacobian(frame))


def test_a_command_beyond_the_pandas_torque_or_rate_limits_is_named_by_its_worst_joint():
    from compliant_cell.control.limits import TORQUE_LIMIT, torque_violation

    within = (TORQUE_LIMIT * 0.99).tolist()
    assert torque_violation(within, within, 1, 0.001) is None
    over = list(within)
    over[2], over[5] = 88.0, 12.5  # joint 3 by 1 N m, joint 6 by 0.5
    assert torque_violation(over, None, 1, 0.001).startswith("torque limit: joint 3 ")
    assert "joint 7 commanded nan" in torque_violation(within[:6] + [float("nan")], None, 1,
                                                       0.001)
    step = [0.0] * 7
    prev = [0.0, 0.0, 0.0, 0.9, 0.0, -1.2, 0.0]  # 1.2 N m in a 1 ms tick: 1,200 N m/s
    assert torque_violation(step, None, 1, 0.001) is None  # no rate without a last command
    assert torque_violation(step, prev, 1, 0.001).startswith("torque-rate limit: joint 6 ")
    assert torque_violation(step, prev, 2, 0.001) is None  # over two ticks: 600 N m/s
