"""The MuJoCo scene: stability, contact quality, jamming, kinematics, sensing."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from compliant_cell.control.workpieces import HOLE_RADIUS, PEG_FILLET, PEG_RADIUS
from compliant_cell.sim_cell.initial import InitialCondition, solve_ik, tool_targets
from compliant_cell.sim_cell.physics import Cell
from compliant_cell.sim_cell.scene import JointFriction, SceneOptions, build_scene

from helpers import push_along_peg

SEED = 20261213  # fixed and printed in failures: the noise is replayable

SCENES = {
    "default": SceneOptions(),
    "no_joint_friction": SceneOptions(friction=JointFriction(enabled=False)),
    "frictionless_pvc": SceneOptions(pvc_friction=0.0),
    "capsule_tip": SceneOptions(tip_fillet=None),
}


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("angle", [0.0, 8.0])
def test_scene_steps_two_seconds_with_noise_and_no_warning(name, angle):
    cell = Cell(SCENES[name])
    cell.reset(InitialCondition(angle))
    rng = np.random.default_rng(SEED)
    for _ in range(int(2.0 / cell.dt)):
        for arm in cell.arms:
            cell.actuate(arm, cell.hold_torque(arm) + rng.normal(0, 0.5, 7))
        cell.step()
    assert cell.warnings() == {}, f"seed {SEED}: MuJoCo warnings {cell.warnings()}"
    assert np.all(np.isfinite(cell.data.qpos))


def test_clearance_is_the_papers():
    assert HOLE_RADIUS - PEG_RADIUS == pytest.approx(0.00025)
    assert PEG_RADIUS == 0.0165


def test_ik_puts_the_tip_at_the_mouth_with_the_requested_tilt():
    scene = build_scene()
    for angle in (-12.0, 0.0, 8.0):
        d = mujoco.MjData(scene.model)
        d.qpos[:] = solve_ik(scene, InitialCondition(angle))
        mujoco.mj_kinematics(scene.model, d)
        m, s = scene.arms["master"], scene.arms["slave"]
        tip, mouth = d.site_xpos[m.tooltip_site], d.site_xpos[s.tooltip_site]
        assert np.linalg.norm(tip - mouth) < 1e-5
        peg_axis = d.site_xmat[m.tooltip_site].reshape(3, 3)[:, 2]
        hole_in = -d.site_xmat[s.tooltip_site].reshape(3, 3)[:, 2]
        tilt = np.degrees(np.arccos(np.clip(peg_axis @ hole_in, -1, 1)))
        assert tilt == pytest.approx(abs(angle), abs=1e-3)
        # the tilt is about the master's tool y axis
        y_tool = d.site_xmat[m.tooltip_site].reshape(3, 3)[:, 1]
        assert abs(y_tool @ np.cross(hole_in, peg_axis)) == pytest.approx(
            np.sin(np.radians(abs(angle))), abs=1e-6)
    targets = tool_targets(InitialCondition(0.0))
    assert np.allclose(targets["master"][1][:, 2], [0, -1, 0])  # from the left arm to the right
    assert np.allclose(targets["slave"][1][:, 2], [0, 1, 0])


@pytest.mark.parametrize("angle", [-16.0, -8.0, 0.0, 4.0, 8.0, 12.0, 16.0])
def test_initial_poses_keep_away_from_singular_wrists_and_limits(angle):
    """Every initial pose: joint 6 at least 45 deg from 0 and from pi, every joint 0.3 rad inside
    its limits, the tooltip Jacobian's condition number under 12."""
    cell = Cell()
    cell.reset(InitialCondition(angle))
    model = cell.model
    for arm, h in cell.arms.items():
        q = cell.data.qpos[h.qpos]
        lo, hi = model.jnt_range[[model.dof_jntid[d] for d in h.dof]].T
        assert np.min(np.minimum(q - lo, hi - q)) >= 0.3, (arm, q)
        assert min(abs(q[5]), abs(np.pi - q[5])) >= np.pi / 4, (arm, q)
        report = cell.initial[arm]
        assert report["q"] == pytest.approx(list(q), abs=1e-5)
        assert report["tcs_jacobian_condition"] < 12, (arm, report)


def test_aligned_peg_enters_30mm_with_little_penetration():
    cell = Cell()
    cell.reset(InitialCondition(0.0))
    result = push_along_peg(cell, seconds=2.5)
    assert result["depth"] > 0.030, result
    assert result["penetration"] < 0.00005, result
    assert cell.warnings() == {}


def test_peg_tilted_8_degrees_pushed_stiffly_jams():
    cell = Cell()
    cell.reset(InitialCondition(8.0))
    first = push_along_peg(cell, seconds=2.0)
    later = push_along_peg(cell, seconds=0.5)  # the push goes on: no further progress
    # Two-point contact (Whitney): the cylinder wedges once l sin(t) + 2 r cos(t) = 2 R with l
    # the cylinder length inside; the rounded tip edge adds its radius.
    t = np.radians(8.0)
    jam_depth = (2 * HOLE_RADIUS - 2 * PEG_RADIUS * np.cos(t)) / np.sin(t) + PEG_FILLET
    assert first["depth"] < jam_depth + 0.001, first
    assert later["depth"] - first["depth"] < 0.0005, (first, later)
    assert later["depth"] < 0.030, "a jammed peg is not inserted"
    force = sum(np.linalg.norm(f) for _, f in cell.workpiece_contacts())
    assert force > 5.0, f"the peg is pushed against the walls, not resting: {force:.1f} N"


def test_tooltip_jacobian_matches_finite_differences():
    scene = build_scene()
    model = scene.model
    d = mujoco.MjData(model)
    d.qpos[:] = solve_ik(scene, InitialCondition(5.0))
    for arm, h in scene.arms.items():
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, d, jp, jr, h.tooltip_site)
        x0 = d.site_xpos[h.tooltip_site].copy()
        r0 = d.site_xmat[h.tooltip_site].reshape(3, 3).copy()
        eps = 1e-6
        for i, dof in enumerate(h.dof):
            d2 = mujoco.MjData(model)
            d2.qpos[:] = d.qpos
            d2.qpos[h.qpos[i]] += eps
            mujoco.mj_kinematics(model, d2)
            dx = (d2.site_xpos[h.tooltip_site] - x0) / eps
            q = np.empty(4)
            mujoco.mju_mat2Quat(q, (d2.site_xmat[h.tooltip_site].reshape(3, 3) @ r0.T).ravel())
            w = np.empty(3)
            mujoco.mju_quat2Vel(w, q, eps)
            np.testing.assert_allclose(dx, jp[:, dof], atol=1e-5, err_msg=f"{arm} joint {i + 1}")
            np.testing.assert_allclose(w, jr[:, dof], atol=1e-5, err_msg=f"{arm} joint {i + 1}")


def test_gravity_is_compensated_and_free_space_wrench_is_zero():
    cell = Cell()
    cell.reset(InitialCondition(0.0, standoff=0.01))
    q0 = {a: cell.data.qpos[h.qpos].copy() for a, h in cell.arms.items()}
    for _ in range(500):  # zero torque: a gravity-compensated arm with joint friction stays put
        for arm in cell.arms:
            cell.actuate(arm, np.zeros(7))
        cell.step()
    for arm, h in cell.arms.items():
        assert np.abs(cell.data.qpos[h.qpos] - q0[arm]).max() < 1e-3
        assert np.abs(cell.sense(arm).wrench_ext).max() < 0.05


def test_ft_sensor_reads_an_applied_external_force():
    cell = Cell(SceneOptions(friction=JointFriction(enabled=False)))
    cell.reset(InitialCondition(0.0, standoff=0.01))
    h = cell.arms["master"]
    push = np.array([0.0, 0.0, 4.0])  # world z, on the tool at its centre of mass
    cell.data.xfrc_applied[h.tool_body, :3] = push
    for _ in range(300):  # hold the arm stiffly so the reading is quasi-static
        cell.actuate("master", cell.hold_torque("master") * 5)  # x20 rings
        cell.actuate("slave", cell.hold_torque("slave"))
        cell.step()
    r = cell.data.site_xmat[h.flange_site].reshape(3, 3)
    measured = cell.sense("master").wrench_ext
    np.testing.assert_allclose(measured[:3], r.T @ push, atol=0.15)


def test_a_joint_at_rest_breaks_away_harder_than_it_keeps_moving():
    """``JointFriction.breakaway``: joint 7 at rest, given a torque between its moving and its
    at-rest static friction, stays; the same torque keeps it turning once it turns."""
    friction = JointFriction(breakaway=1.0, stribeck_velocity=0.01)
    at_rest, moving = friction.stribeck()
    tau7 = (at_rest[6] + moving[6]) / 2  # 0.12 N m: above 0.021 moving, below 0.21 at rest
    cell = Cell(SceneOptions(friction=friction))
    dofs = np.concatenate([h.dof for h in cell.arms.values()])
    assert np.allclose(cell.model.dof_frictionloss[dofs], np.tile(at_rest, 2))  # starts at rest

    def turn(kick: float) -> float:
        cell.reset(InitialCondition(0.0, standoff=0.05))
        h = cell.arms["master"]
        cell.begin_hold("master")
        cell.data.qvel[h.dof[6]] = kick
        q0 = cell.data.qpos[h.qpos[6]]
        for _ in range(500):
            tau = cell.hold_torque("master")
            tau[6] = tau7 if kick >= 0 else -tau7
            cell.actuate("master", tau)
            cell.actuate("slave", cell.hold_torque("slave"))
            cell.step()
        return float(cell.data.qpos[h.qpos[6]] - q0)

    assert abs(turn(0.0)) < 1e-3  # rad in 0.5 s: held by its breakaway friction
    assert turn(0.05) > 0.05  # kept turning (0.05 rad/s at the start, accelerating)


def test_the_links_meshes_change_no_physics():
    """The sim's model leaves the links' meshes out (a fiftieth of the memory); a model that
    keeps them to be rendered moves the same, bit for bit, in contact too."""
    plain, drawn = Cell(), Cell(SceneOptions(link_meshes=True))
    assert plain.model.nbuffer * 20 < drawn.model.nbuffer
    for cell in (plain, drawn):
        cell.reset(InitialCondition(8.0))
        push_along_peg(cell, seconds=1.5)
    assert plain.workpiece_contacts(), "the peg is in contact"
    assert np.array_equal(plain.data.qpos, drawn.data.qpos)
    assert np.array_equal(plain.data.sensordata, drawn.data.sensordata)
