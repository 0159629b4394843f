"""A frame's pose depends on that frame and its video only (real demonstrations).

Why: segments are analysed on several threads and ahead of time, and a batch worker encodes
many recordings; when seeds remembered from other frames decided a frame's tracked pose, one
recording gave different Labanotation from run to run (seen in CI: `right-middle` against
`right-backward-middle` for the same recording encoded twice in one process).
"""

from __future__ import annotations

import numpy as np

from ites_agent.media import read_frames
from ites_agent.perception import pose as P


def _rgb(video, idx):
    return {i: np.ascontiguousarray(f[:, :, ::-1]) for i, f in read_frames(video, idx).items()}


def _estimate(video, idx):
    return P.estimate_poses(_rgb(video, idx), video, load_frames=lambda g: _rgb(video, g))


def test_seed_grid_is_nearest_first_and_leaves_the_frame_out():
    grid = P.seed_grid(95, 40, 30)
    assert grid == [90, 120, 60]
    assert 95 not in P.seed_grid(95, 300, 5)
    assert P.seed_grid(10, 300, 30, n_frames=100) == [0, 30, 60, 90]


def test_a_frame_s_pose_does_not_depend_on_what_was_asked_before(demos_dir, monkeypatch):
    video = demos_dir / "place.webm"
    frames = [180, 240, 300]
    monkeypatch.setattr(P, "SEEDS", P.SeedBank())
    alone = {f: _estimate(video, [f])[f] for f in frames}
    assert any(p is not None and p.tracked for p in alone.values()), "no tracked pose to check"
    # another process history: other frames first, all asked together, in a new bank
    monkeypatch.setattr(P, "SEEDS", P.SeedBank(max_seeds=2))
    _estimate(video, [30, 420, 600])
    together = _estimate(video, frames)
    for f in frames:
        a, b = alone[f], together[f]
        assert (a is None) == (b is None), f
        if a is not None:
            assert a.tracked == b.tracked, f
            np.testing.assert_array_equal(a.world, b.world, err_msg=f"frame {f}")
