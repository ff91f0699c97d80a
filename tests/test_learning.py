"""The learner on synthetic demonstrations with known answers (LEARNING.md section 5)."""

from __future__ import annotations

import numpy as np
import pytest

from compliant_cell.experiments.configs import Axes
from compliant_cell.learning import LearnError, NoContact, Samples, learn
from compliant_cell.learning.synthetic import chamfered_hole_demo, free_space_demo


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


def test_one_sided_demonstration_is_biased_toward_its_side_as_documented():
    """LEARNING.md's caveat: sliding along one wall only, the sectors leave the direction free
    toward that wall up to the free-space cone, and the tie-break toward the teacher's intent
    (its push, into that wall) goes there; it stays within the cone (7.5 deg). Demonstrations
    from both sides remove it (the test above)."""
    r = learn(chamfered_hole_demo(+1, seed=0))
    assert 0.5 < _angle(r.direction, [0, 0, -1]) < 7.5
    assert r.direction[0] > 0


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
