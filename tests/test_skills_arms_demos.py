"""Labanotation at the real demos' segment ends against the hand annotation (issue 17).

benchmarks/annotations/laban.json holds directions judged by eye on the segment-end frames
(how: in the file). The demonstrator's head is out of view in every frame, so these are the
frames MediaPipe's detector fails on. Checked: presence, the vocabulary, the estimates' marks,
and the directions themselves, exactly for a few verified segments and within one neighbouring
direction for most; the floors sit below today's figures (benchmarks/skills.py prints them).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ites_agent.perception import daemons as D
from ites_agent.perception.laban import near_direction
from ites_agent.taskmodel import LABAN_DIRECTIONS, LABAN_SEGMENTS

ANNOTATIONS = Path(__file__).resolve().parent.parent / "benchmarks" / "annotations" / "laban.json"
SIZE = (640, 360)


def _annotated(demo: str) -> dict[int, dict[str, str]]:
    frames = json.loads(ANNOTATIONS.read_text())["frames"]
    return {f["frame"]: f["arms"] for f in frames if f["demo"] == demo}


@pytest.fixture(scope="module")
def found(demos_dir) -> dict[tuple[str, int], D.ParamValue]:
    """`_laban` at each annotated frame of place and throw, as a segment start."""
    out = {}
    for demo in ("place", "throw"):
        findings = D.Findings()
        for frame in _annotated(demo):
            ctx = D.SegmentContext(video=demos_dir / f"{demo}.webm", task="PTG12",
                                   start_frame=frame, end_frame=frame + 30, fps=30.0,
                                   frame_size=SIZE, laterality="right")
            out[(demo, frame)] = D._laban(D.SegmentPerception(ctx, findings=findings), "start")
    return out


def test_labanotation_is_present_at_nearly_every_segment_end(found):
    given = [k for k, v in found.items() if v.value is not None]
    assert len(given) >= 0.8 * len(found), sorted(set(found) - set(given))
    for key, v in found.items():
        assert v.coordinate_system == "body"
        if v.value is None:
            assert v.reason, key
            continue
        assert set(v.value) == set(LABAN_SEGMENTS), key
        assert all(d is None or d in LABAN_DIRECTIONS for d in v.value.values()), key
        assert v.extra["pose"] in ("region search", "detector")
        for seg, why in v.extra.get("estimated", {}).items():
            assert v.value[seg] is not None, (key, seg)
            assert "out of view" in why or "unsure the elbow" in why, (key, seg, why)


def test_directions_agree_with_the_hand_annotation(found):
    # session 6 (forearms from the image, misplaced elbows refused): 28 compared, 26 within
    # one neighbouring direction, 12 the same; session 7 (upper arms from the image, elbows the
    # model is unsure of inside the frame, 4 annotations revised from the frames): 33, 33, 21
    compared = near = same = 0
    for (demo, frame), v in found.items():
        for seg, want in _annotated(demo)[frame].items():
            got = (v.value or {}).get(seg)
            if got is not None:
                compared += 1
                near += near_direction(got, want)
                same += got == want
    assert compared >= 30
    assert near >= 0.9 * compared, f"{near} of {compared} within one neighbouring direction"
    assert same >= 0.55 * compared, f"{same} of {compared} the same direction"


@pytest.mark.parametrize(("demo", "frame", "segment", "direction"), [
    ("throw", 53, "right_upper", "right-low"),  # the arm held out to the side
    ("throw", 253, "right_upper", "place-low"),  # reaching straight down to the can
    ("throw", 253, "left_upper", "place-low"),  # the other arm hanging
    ("throw", 53, "left_upper", "place-low"),  # the hand in the pocket, the arm hanging
    ("place", 320, "right_upper", "place-low"),  # hanging, the hand on the can (re-checked)
    ("place", 694, "right_upper", "place-low"),  # hanging, its full length (re-checked)
    ("place", 182, "left_upper", "place-low"),  # the hand in the pocket (elbow unsure)
])
def test_verified_directions(found, demo, frame, segment, direction):
    value = found[(demo, frame)].value
    assert value is not None and value[segment] == direction, value


def test_a_misplaced_elbow_gives_no_direction_and_says_why(found):
    # place 857: the left hand in the pocket; the model put the left elbow up beside the
    # shoulder (an upper arm 0.16 of the torso), so that arm's directions are unknown
    v = found[("place", 857)]
    assert v.value is not None and v.value["left_upper"] is None
    assert "left_upper" in v.reason and "misplaced" in v.reason
