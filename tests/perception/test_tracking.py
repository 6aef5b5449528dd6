"""The tracker on hand-written beliefs: no simulator, no skills."""

import numpy as np
import pytest

from nesy_maniskill.perception.tracking import CHI2_99_4D, Track, Tracker
from nesy_maniskill.symbolic.actions import Moved
from nesy_maniskill.symbolic.atoms import (
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    SymbolicState,
    diagonal_covariance,
)

OBJECTS = ("a", "b", "c")
PLACED = diagonal_covariance(0.003, 0.003, 0.003, 0.05)  # what a skill reports
VIEW = diagonal_covariance(0.006, 0.006, 0.004, 0.1)  # a scene view's


def _commanded() -> ObjectEstimate:
    return ObjectEstimate("a", (0.10, 0.05, 0.08), (0.04, 0.03, 0.05), yaw=0.4, visibility=0.0, covariance=PLACED)


def _belief(**estimates: ObjectEstimate) -> ProbabilisticSymbolicState:
    state = SymbolicState.from_atoms(OBJECTS, [On("a", "b")])
    return ProbabilisticSymbolicState.from_state(state, 0.9, 0.1, estimates)


def _view(name: str, x: float, y: float = 0.05, yaw: float = 0.4, visibility: float = 0.7) -> ObjectEstimate:
    return ObjectEstimate(name, (x, y, 0.08), (0.04, 0.03, 0.05), yaw=yaw, visibility=visibility, covariance=VIEW)


def _placed() -> Tracker:
    return Tracker().moved(Moved("a", _commanded()))


def test_a_moved_object_is_the_commanded_pose_with_its_covariance():
    tracker, belief = _placed().perceived(_belief(b=_view("b", 0.1)))  # the view does not see a
    est = belief.estimates["a"]
    assert est.position == _commanded().position and est.yaw == _commanded().yaw
    assert est.covariance == PLACED and est.visibility == 0.0
    assert belief[On("a", "b")] == pytest.approx(0.9)  # the probabilities are the view's
    assert tracker.tracks["a"].commanded == _commanded()


def test_a_consistent_view_fuses_and_sharpens():
    view = _view("a", 0.106, yaw=0.4 + np.pi)  # 6 mm off (one view std), the box turned by half a turn
    tracker, belief = _placed().perceived(_belief(a=view))
    est = belief.estimates["a"]
    assert 0.10 < est.position[0] < 0.106
    w = (1 / 0.003**2) / (1 / 0.003**2 + 1 / 0.006**2)  # the report is the sharper: nearer it
    assert est.position[0] == pytest.approx(0.10 * w + 0.106 * (1 - w), abs=1e-6)
    assert est.position_std[0] < min(0.003, 0.006) and est.visibility == 0.7
    assert est.yaw == pytest.approx(0.4, abs=1e-9)
    assert tracker.tracks["a"] == Track(_commanded(), est)


def test_each_view_is_fused_with_the_report_not_with_the_last_fusion():
    """The same view twice gives the same estimate: the camera is not counted again."""
    view = _belief(a=_view("a", 0.106))
    tracker, first = _placed().perceived(view)
    _, second = tracker.perceived(view)
    assert second.estimates["a"] == first.estimates["a"]


def test_an_inconsistent_view_replaces_the_report():
    """The object fell 5 cm off where the skill put it: the view says otherwise and wins."""
    fallen = _view("a", 0.15)
    tracker, belief = _placed().perceived(_belief(a=fallen))
    assert belief.estimates["a"] == fallen and "a" not in tracker.tracks
    _, later = tracker.perceived(_belief())  # and it is not carried any more once hidden
    assert "a" not in later.estimates


def test_a_view_without_covariance_cannot_be_weighed_and_wins():
    bare = ObjectEstimate("a", (0.101, 0.05, 0.08), (0.04, 0.03, 0.05), yaw=0.4, visibility=0.5)
    tracker, belief = _placed().perceived(_belief(a=bare))
    assert belief.estimates["a"] == bare and not tracker.tracks


def test_the_gate_is_the_99_percent_chi_square_quantile():
    """A view at a squared distance just inside the gate fuses, just outside it replaces:
    x alone differs, with variance 0.003**2 + 0.006**2."""
    std = np.hypot(0.003, 0.006)
    inside, outside = (0.10 + f * std * np.sqrt(CHI2_99_4D) for f in (0.99, 1.01))
    assert "a" in _placed().perceived(_belief(a=_view("a", inside)))[0].tracks
    assert "a" not in _placed().perceived(_belief(a=_view("a", outside)))[0].tracks
    with pytest.raises(ValueError, match="gate"):
        Tracker(gate=0.0)


def test_a_missing_view_keeps_the_carried_estimate():
    """Seen once (fused), then covered: the fused estimate stands, unseen."""
    tracker, seen = _placed().perceived(_belief(a=_view("a", 0.104)))
    tracker, hidden = tracker.perceived(_belief(b=_view("b", 0.1)))
    kept = hidden.estimates["a"]
    assert kept.position == seen.estimates["a"].position and kept.covariance == seen.estimates["a"].covariance
    assert kept.visibility == 0.0 and "a" in tracker.tracks


def test_untouched_objects_follow_the_view():
    view = _belief(a=_view("a", 0.1), b=_view("b", 0.2), c=_view("c", -0.1))
    _, belief = _placed().perceived(view)
    assert belief.estimates["b"] == view.estimates["b"] and belief.estimates["c"] == view.estimates["c"]
    assert "c" not in _placed().perceived(_belief(a=_view("a", 0.1)))[1].estimates  # nothing invented
    untracked = Tracker()
    assert untracked.perceived(view) == (untracked, view)


def test_a_pick_drops_the_report_and_the_held_object_is_as_the_view_says():
    tracker = _placed().moved(Moved("a"))  # picked: in the hand, no resting pose
    assert not tracker.tracks
    in_hand = _view("a", -0.3, visibility=0.2)
    assert tracker.perceived(_belief(a=in_hand))[1].estimates["a"] == in_hand
    assert "a" not in tracker.perceived(_belief())[1].estimates
    assert _placed().moved(None) == _placed()  # a skill that never moved the arm moved nothing


def test_a_new_placement_replaces_the_old_report():
    again = ObjectEstimate("a", (-0.1, 0.0, 0.025), (0.04, 0.03, 0.05), visibility=0.0, covariance=PLACED)
    tracker = _placed().moved(Moved("a", again))
    assert tracker.perceived(_belief())[1].estimates["a"].position == again.position
    with pytest.raises(ValueError, match="names"):
        Moved("b", again)
