"""A frame's pose depends on that frame only (real demonstrations).

Why: segments are analysed on several threads and ahead of time, and a batch worker encodes
many recordings; when seeds remembered from other frames decided a frame's pose, one
recording gave different Labanotation from run to run (seen in CI: `right-middle` against
`right-backward-middle` for the same recording encoded twice in one process). The region
search (`pose.search_regions`) keeps no state between frames; these tests hold it to that.
"""

from __future__ import annotations

import numpy as np

from ites_agent.media import read_frames
from ites_agent.perception import pose as P
from ites_agent.perception.hands import default_hand_detector


def _rgb(video, idx):
    return {i: np.ascontiguousarray(f[:, :, ::-1]) for i, f in read_frames(video, idx).items()}


def _estimate(video, idx, estimator):
    frames = _rgb(video, idx)
    hands = {i: default_hand_detector().detect(rgb) for i, rgb in frames.items()}
    return P.estimate_poses(frames, video, estimator,
                            accept=lambda i, p: P.pose_problem(p, hands[i]) is None)


def test_region_from_auxiliary_points_is_mediapipe_s_square():
    # hips' centre at (100, 200), the scale point 80 px straight above: upright, 2.5 x 80 wide
    region = P.Region.from_auxiliary(np.array([[100.0, 200.0], [100.0, 120.0]]))
    assert (region.cx, region.cy) == (100.0, 200.0)
    assert abs(region.size - 200.0) < 1e-9 and abs(region.rotation) < 1e-9
    leaning = P.Region.from_auxiliary(np.array([[100.0, 200.0], [180.0, 200.0]]))
    assert abs(leaning.rotation - np.pi / 2) < 1e-9  # the body lies along +x: turned 90 degrees
    assert region.settled(P.Region(102.0, 201.0, 205.0))
    assert not region.settled(P.Region(130.0, 200.0, 200.0))


def test_a_frame_s_pose_does_not_depend_on_what_was_asked_before(demos_dir):
    video = demos_dir / "place.webm"
    frames = [320, 501, 857]
    fresh = P.MediaPipePose()
    alone = {f: _estimate(video, [f], fresh)[f] for f in frames}
    assert all(p is not None and p.found_by == "region search" for p in alone.values()), (
        "the region search found no plausible pose on a frame it finds one on")
    # another history: other frames first, then all asked together, on another graph
    other = P.MediaPipePose()
    _estimate(video, [30, 420, 694], other)
    together = _estimate(video, frames, other)
    for f in frames:
        a, b = alone[f], together[f]
        assert b is not None and a.found_by == b.found_by, f
        np.testing.assert_array_equal(a.world, b.world, err_msg=f"frame {f}")
        np.testing.assert_array_equal(a.image, b.image, err_msg=f"frame {f}")
