"""Which hand manipulates: box centres, the cue combination, and the real demonstrations."""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.perception import laterality as L
from ites_agent.perception.grasp import HandAngles, synthesize_hand
from ites_agent.perception.hands import Hand, default_hand_detector, resolve_sides


def _hand(side: str, at, score: float = 0.9, size: float = 30.0) -> Hand:
    lm = synthesize_hand(HandAngles(((30, 30, 20),) * 4))
    img = lm[:, :2] / np.linalg.norm(lm[9] - lm[0]) * size
    return Hand(side=side, score=score, image=img - img[0] + np.asarray(at, float), world=lm)


def test_box_centre_is_the_midpoint_not_the_references_formula():
    box = (100, 40, 140, 80)  # left, top, right, bottom
    np.testing.assert_allclose(L.box_centre(box), [120, 60])
    ref_x, ref_y = box[0] + 0.5 * box[2], box[1] + 0.5 * box[3]  # the reference's formula
    assert not (box[0] <= ref_x <= box[2])  # its "centre" was not even inside the box


def test_nearest_hand_to_the_object_hint_holds_it():
    left, right = _hand("left", (500, 200)), _hand("right", (150, 220))
    holder, how = L.holder_at_grasp([left, right], np.zeros((360, 640, 3), np.uint8), None, None,
                                    np.array([160.0, 250.0]))
    assert holder is right and how == "hint"
    holder, how = L.holder_at_grasp([left], np.zeros((360, 640, 3), np.uint8), None, None, None)
    assert holder is left and how == "only hand"


def test_two_hands_with_one_label_get_both_sides():
    a, b = _hand("right", (100, 100), 0.95), _hand("right", (400, 100), 0.6)
    sides = sorted(h.side for h in resolve_sides([a, b]))
    assert sides == ["left", "right"]


def test_cues_agree_disagree_or_are_missing():
    both = L.decide([{"right": 0.9, "left": 0.1}], {"right": 0.8, "left": 0.02})
    assert both.side == "right" and both.reason is None and both.confidence > 0.9
    clash = L.decide([{"right": 0.9}], {"right": 0.01, "left": 0.9})
    assert clash.side == "right" and "moved farther" in clash.reason and clash.confidence < 0.9
    motion = L.decide([], {"right": 0.0, "left": 0.6})
    assert motion.side == "left" and "motion alone" in motion.reason
    none = L.decide([], {"right": 0.0, "left": 0.0})
    assert none.side is None


def test_side_votes_follow_the_holder_through_still_frames():
    holder = _hand("left", (200, 200), 0.6)
    frames = [[_hand("right", (202, 199), 0.95)], [_hand("right", (198, 201), 0.9)],
              [_hand("left", (600, 50), 0.99)]]  # a far hand does not vote for the holder
    votes = L.vote_side(holder, frames)
    assert votes["right"] == pytest.approx(1.85) and votes["left"] == pytest.approx(0.6)


def test_travel_is_counted_per_side():
    frames = [[_hand("right", (100, 100)), _hand("left", (500, 100))],
              [_hand("right", (300, 100)), _hand("left", (505, 100))]]
    travel = L.travel_by_side(frames, 640)
    assert travel["right"] == pytest.approx(200 / 640) and travel["left"] < 0.01


def test_no_hand_gives_null_with_a_reason(blank_video):
    value = L.determine_laterality(blank_video, [6], (0, 11), detector=default_hand_detector(),
                                   motion_samples=3)
    assert value.value is None and "no hand found" in value.reason


@pytest.fixture(scope="module")
def blank_video(tmp_path_factory):
    import cv2

    path = tmp_path_factory.mktemp("lat") / "blank.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 180))
    for _ in range(12):
        w.write(np.full((180, 320, 3), 120, np.uint8))
    w.release()
    return path


@pytest.mark.parametrize("name", ["throw", "place"])
def test_real_demonstrator_uses_the_right_hand(demos_dir, ground_truth, name):
    """Facing the camera, the demonstrator's right hand is on the image's left."""
    video = ground_truth[name]
    steps = video["steps"]
    grasp = [k for k, s in enumerate(steps) if s["label"] == "GRASP"][0]
    value = L.determine_laterality(demos_dir / video["file"], [steps[grasp + 1]["stop_frame"]],
                                   (steps[0]["stop_frame"], video["motion_end_frame"]),
                                   detector=default_hand_detector(), motion_samples=7)
    assert value.value == "right", value
    assert value.extra["confidence"] > 0.5
