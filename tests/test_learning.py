"""The learner on synthetic demonstrations with known answers (the method's self-check)."""

from __future__ import annotations

import numpy as np
import pytest

from compliant_cell.control.presets import Axes
from compliant_cell.learner.method import LearnError, NoContact, Samples, learn
from compliant_cell.learner.synthetic import chamfered_hole_demo, free_space_demo


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(np.dot(a, b)))))))


@pytest.mark.parametrize("noise", ["none", "teleop"])
@pytest.mark.parametrize("mu", [0.2, 0.3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_chamfered_hole_from_both_sides_gives_the_known_answer(noise, mu, seed):
    r = learn([chamfered_hole_demo(+1, seed=seed, mu=mu, noise=noise),
               chamfered_hole_demo(-1, seed=seed + 100, mu=mu, noise=noise)])
    assert _angle(r.direction, [0, 0, -1]) < 3.0
    assert r.direction[2] < 0  # a direction, not an axis: into the hole
    assert len(r.compliant_translation) == 1
    assert _angle(r.compliant_translation[0], [1, 0, 0]) < 10.0
    assert r.rotation_direction is None and r.compliant_rotation == []
    assert abs(r.report["mu_hat"] - mu) < 0.05  # the friction the sectors were built with
    assert r.speed_mps == pytest.approx(0.01, rel=0.2)
    chosen = [row for row in r.bic["translation"] if row["chosen"]]
    assert len(chosen) == 1 and chosen[0]["k"] >= 1  # then the travel check keeps x only
    assert min(row["bic"] for row in r.bic["translation"]) == chosen[0]["bic"]
    # determined, and it says how sure it is
    assert r.warnings == []
    u = r.uncertainty
    assert u["translation"]["bic_gap"] >= 2.0 and u["translation"]["compliant"] == 1
    assert u["translation"]["travel_over_needed"][0] > 1 > u["translation"]["travel_over_needed"][1]
    assert u["direction"]["tie_radius_deg"] > 0


def test_a_straight_push_into_an_aligned_hole_is_learned_but_warned_about():
    """No chamfer contact (offset 0): the peg slides down a wall without moving aside. A
    direction, but nothing shows which axis must give: a warning with the reason."""
    r = learn([chamfered_hole_demo(+1, seed=0, offset=0.0), chamfered_hole_demo(-1, seed=1,
                                                                               offset=0.0)])
    assert _angle(r.direction, [0, 0, -1]) < 3.0
    assert r.compliant_translation == []
    assert any("no compliant translation axis" in w for w in r.warnings), r.warnings


def test_the_likelihood_sklearn_evaluates_is_the_method_s_gaussian():
    """M_k's log-likelihood by sklearn's probabilistic PCA with the method's parameters equals
    the explicit sum of normal log-densities: compliant axes N(mu_i, s_i^2), the rest
    N(0, sigma_n^2)."""
    from scipy.stats import norm
    from sklearn.decomposition import PCA

    from compliant_cell.learner.method import _gaussian

    rng = np.random.default_rng(4)
    e, _ = np.linalg.qr(rng.normal(size=(3, 3)))  # orthonormal axes (columns)
    c = np.column_stack([rng.normal(2e-4, 3e-4, 200), rng.normal(0, 2e-5, 200),
                         rng.normal(0, 2e-5, 200)])
    u = c @ e.T
    template = PCA(n_components=3).fit(u)
    sigma = 2.5e-5
    for k in range(4):
        mu, var = c[:, :k].mean(axis=0), np.maximum(c[:, :k].var(axis=0), sigma**2 * 1.000001)
        model = _gaussian(e[:, :k].T, e[:, :k] @ mu, var, sigma**2, template)
        explicit = sum(norm.logpdf(c[:, i], mu[i], np.sqrt(var[i])).sum() for i in range(k)) \
            + sum(norm.logpdf(c[:, i], 0.0, sigma).sum() for i in range(k, 3))
        assert model.score_samples(u).sum() == pytest.approx(explicit, rel=1e-9)


def test_the_soft_margin_runs_from_the_worst_case_to_the_mean():
    from compliant_cell.learner.method import soft_margin

    m = np.array([[-3.0], [1.0], [2.0], [4.0]])
    w = np.array([1.0, 1.0, 1.0, 1.0])
    assert soft_margin(m, w, 0.25)[0] == pytest.approx(-3.0)  # the worst alone
    assert soft_margin(m, w, 0.5)[0] == pytest.approx(-1.0)  # mean of the worst half
    assert soft_margin(m, w, 1.0)[0] == pytest.approx(1.0)  # the mean
    # weights: the worst constraint carrying half the weight is the worst half by itself
    assert soft_margin(m, np.array([3.0, 1.0, 1.0, 1.0]), 0.5)[0] == pytest.approx(-3.0)


def test_one_sided_demonstration_is_not_pulled_toward_its_wall():
    """Sliding along one wall only, the sectors leave the direction free toward that wall up to
    the free-space cone (7.5 deg); the tie-break toward the teacher's untouched approach keeps
    it on the axis. (Toward the mean applied force, into that wall, it went 0.5-7.5 deg there.)"""
    r = learn(chamfered_hole_demo(+1, seed=0))
    assert _angle(r.direction, [0, 0, -1]) < 1.0
    assert r.report["direction"]["quiet_force_n"] == pytest.approx(0.1)  # the floor: no noise


def test_a_peg_turning_into_line_is_compliant_about_y_with_no_desired_rotation():
    r = learn([chamfered_hole_demo(+1, seed=3, tilt_deg=6.0, noise="teleop")])
    assert r.rotation["net_deg"] > 5.0 and r.rotation["work_j"] < 0  # turned by the contact
    assert r.rotation_direction is None
    assert len(r.compliant_rotation) == 1
    assert _angle(r.compliant_rotation[0], [0, 1, 0]) < 10.0


def test_free_space_only_is_no_contact_not_axes():
    with pytest.raises(NoContact, match="no contact"):
        learn(free_space_demo(seed=0))


def test_bad_samples_are_refused_with_the_reason():
    s = free_space_demo(seed=0, noise="none")
    with pytest.raises(LearnError, match="non-finite"):
        bad = s.wrench.copy()
        bad[5, 2] = np.nan
        Samples(s.t, s.pos, s.rot, bad)
    with pytest.raises(LearnError, match="increasing"):
        Samples(s.t[::-1].copy(), s.pos, s.rot, s.wrench)
    with pytest.raises(LearnError, match="shape"):
        Samples(s.t, s.pos[:, :2], s.rot, s.wrench)
    still = Samples(s.t, np.zeros_like(s.pos), s.rot, s.wrench)
    with pytest.raises(LearnError, match="hardly moved"):
        learn(still)


def test_learned_axes_become_controller_parameters_and_a_desired_rotation_is_refused():
    r = learn([chamfered_hole_demo(+1, seed=0), chamfered_hole_demo(-1, seed=1)]).to_dict()
    axes = Axes.from_learned(r)
    assert axes.speed == pytest.approx(r["speed_mps"])
    with pytest.raises(ValueError, match="desired rotation"):
        Axes.from_learned({**r, "rotation_direction": [0.0, 1.0, 0.0]})


def test_the_friction_taken_out_of_the_estimate_does_the_joints_friction_work():
    """The friction part of ``--wrench est`` (tool frame, about the flange), times the flange's
    twist, is the power the joints' friction torques take (for a joint motion the task space
    produces), and with the joints still only the Coulomb term's smoothing is left: none."""
    from scipy.spatial.transform import Rotation

    from compliant_cell.control.kinematics import ArmKinematics
    from compliant_cell.control.workpieces import TOOLTIP_OFFSETS
    from compliant_cell.learner.wrench import friction_compensated
    from compliant_cell.sim_cell.scene import JointFriction

    kin = ArmKinematics(TOOLTIP_OFFSETS["master"])
    q = np.array([0.1, -0.4, 0.05, -2.2, 0.03, 1.9, 0.8])
    kin.update(q)
    j = kin.jacobian("wrist")
    _, r = kin.pose("wrist")
    twist = np.array([0.004, -0.002, 0.008, 0.01, -0.03, 0.02])  # base frame, m/s and rad/s
    dq = np.linalg.pinv(j) @ twist
    quat = Rotation.from_matrix(r).as_quat()[[3, 0, 1, 2]]
    est = np.array([[1.0, -2.0, 3.0, 0.1, -0.2, 0.05]] * 2)
    cols = {"q": np.array([q, q]), "dq": np.array([dq, 0 * dq]), "quat": np.array([quat, quat]),
            "wrench_est": est}
    comp, doubt = friction_compensated(cols, TOOLTIP_OFFSETS["master"])
    part = comp - est
    static, viscous = JointFriction().values()
    tau = static * np.tanh(dq / 1e-3) + viscous * dq
    base = np.concatenate([r @ part[0, :3], r @ part[0, 3:]])
    assert base @ twist == pytest.approx(tau @ dq, rel=1e-3)
    assert tau @ dq > 0  # the controller works against the friction
    np.testing.assert_allclose(part[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(doubt, 0.5 * part)


@pytest.mark.parametrize("share, compliant", [(0.15, 1), (0.6, 2)])
def test_a_second_axis_needs_a_share_of_the_first_axis_travel(share, compliant):
    """In contact a stiff axis drifts along with the compliant one: a second axis that moved
    15 % of the first is stiff, one that moved 60 % is compliant (``min_travel_share``, 25 %),
    though BIC and the noise check take both."""
    from compliant_cell.learner.method import LearnerSettings, compliant_axes

    rng = np.random.default_rng(4)
    n = 60
    free = np.zeros(2 * n, bool)
    free[n:] = True  # free space: noise only, 0.02 mm per increment
    inc = rng.normal(0.0, 2e-5, (2 * n, 3))
    inc[: n // 2, 0] += 8e-3 / (n // 2)  # 8 mm along x in the first half of the contact
    inc[n // 2 : n, 1] += share * 8e-3 / (n - n // 2)  # then a steady drift along y
    fit = compliant_axes(inc, free, np.array([0.0, 0.0, 1.0]), 5e-4, LearnerSettings())
    assert fit.bic_chosen == 2  # the drift is no noise: BIC wants it
    assert len(fit.axes) == compliant
    if compliant == 1:
        assert _angle(fit.axes[0], [1, 0, 0]) < 10.0  # the one kept is x


def test_the_learner_service_pushes_with_the_gains_it_is_given(tmp_path, monkeypatch):
    """``cell learner --gains``: the learned axes go to both arms with the named settings, not
    always the cell's."""
    from types import SimpleNamespace

    from compliant_cell.control.gains import FRANKA_ROS_LARGEST
    from compliant_cell.control.presets import PAPER_AXES
    from compliant_cell.learner import service
    from compliant_cell.protocol import ARMS, PARAMS, DemoRecorded, MemoryHub, Node

    learned = SimpleNamespace(warnings=[], direction=PAPER_AXES.direction, summary=lambda: None)
    monkeypatch.setattr(service, "learn_file",
                        lambda _: SimpleNamespace(axes=lambda: PAPER_AXES, learned=learned))
    hub, sent = MemoryHub(messages=True), []
    watcher = Node(hub.transport(), "gains", "watcher")
    for arm in ARMS:
        watcher.subscribe(PARAMS, sent.append, arm=arm)
    learner = service.LearnerService(Node(hub.transport(), "gains", "learner"), "E",
                                     ack_timeout_s=0.05, data_dir=tmp_path,
                                     gains=FRANKA_ROS_LARGEST)
    try:
        learner.handle(DemoRecorded(sender="test", path="demo.arrows", rows=1))
    finally:
        learner.close()
    assert sorted(m.arm for m in sent) == ["master", "slave"]
    for m in sent:  # E: compliant along the task's axes, stiff at franka_ros's largest
        assert max(np.linalg.eigvalsh(m.k_f)) == pytest.approx(FRANKA_ROS_LARGEST.stiff_k_f)
        assert max(np.linalg.eigvalsh(m.k_theta)) == pytest.approx(
            FRANKA_ROS_LARGEST.stiff_k_theta)
