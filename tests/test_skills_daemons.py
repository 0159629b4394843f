"""The skill-parameter daemons end to end: synthetic videos with known truth, the real demos,
and segments without a hand, a person or depth (null values with reasons, never a crash).

The synthetic videos move a real frame of the place demonstration (its hand in view) so that
the palm follows a known 3D path, with a depth map that puts the hand at that path's depth:
MediaPipe then finds a real hand at a known place, and the daemons must recover the path's
geometry through detection, depth, back-projection, cleaning and the fits.
"""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.config import CameraSettings, PerceptionSettings
from ites_agent.perception import daemons as D
from ites_agent.perception import geometry as G
from ites_agent.taskmodel import GRASP_TYPES, LABAN_DIRECTIONS, LABAN_SEGMENTS, TASKS

SIZE = (640, 360)


@pytest.fixture
def perception():
    """The test's own perception settings (defaults), passed down to the daemons."""
    return PerceptionSettings()


def _intr() -> G.Intrinsics:
    return G.Intrinsics.from_camera(CameraSettings(), SIZE)


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(G.unit(a) @ G.unit(b), -1, 1))))


@pytest.fixture(scope="module")
def hand_frame(demos_dir):
    """A frame with one open hand in view, and that hand's palm pixel."""
    from ites_agent.media import read_frames
    from ites_agent.perception.hands import default_hand_detector

    frame = read_frames(demos_dir / "place.webm", [857])[857]
    hands = default_hand_detector().detect(np.ascontiguousarray(frame[:, :, ::-1]))
    assert len(hands) == 1
    return frame, hands[0].palm


def _ease(n_still: int, n_move: int) -> np.ndarray:
    move = (1 - np.cos(np.linspace(0, np.pi, n_move))) / 2
    return np.concatenate([np.zeros(n_still), move, np.ones(n_still)])


def _write_path_video(path, frame, palm, points: np.ndarray):
    """A video whose frames put the palm at the projection of `points`, and its depth (mm)."""
    import cv2

    intr = _intr()
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, SIZE)
    depth = np.zeros((len(points), SIZE[1], SIZE[0]), np.uint16)
    for k, p in enumerate(points):
        s = 0.75 / p[2]  # farther away, smaller
        u, v = intr.project(p[None])[0]
        m = np.array([[s, 0, u - s * palm[0]], [0, s, v - s * palm[1]]])
        writer.write(cv2.warpAffine(frame, m, SIZE, borderMode=cv2.BORDER_REPLICATE))
        depth[k] = int(round(p[2] * 1000))
    writer.release()
    return depth


def _ctx(video, task, n, depth=None, world=None, **kw) -> D.SegmentContext:
    return D.SegmentContext(video=video, task=task, start_frame=0, end_frame=n - 1, fps=30.0,
                            frame_size=SIZE, depth=depth, intrinsics=_intr(), world=world, **kw)


def test_hinge_recovered_from_a_synthetic_video_with_depth(tmp_path, hand_frame, perception):
    perception.fit_step = 2
    axis = G.unit([0.15, -1.0, 0.1])
    e1 = G.unit(np.cross(axis, [0, 0, 1.0]))
    e2 = np.cross(axis, e1)
    centre, radius, sweep = np.array([0.05, 0.05, 1.05]), 0.25, 80.0
    th = np.radians(-40 + sweep * _ease(6, 44))
    points = centre + radius * (np.outer(np.sin(th), e1) - np.outer(np.cos(th), e2))
    video = tmp_path / "hinge.avi"
    depth = _write_path_video(video, *hand_frame, points)
    out = D.extract_skill_parameters(_ctx(video, "PTG51", len(points), depth), settings=perception)
    assert list(out) == list(TASKS["PTG51"].parameters)
    fit_axis = np.array(out["rotation_axis"].value)
    assert min(_angle(fit_axis, axis), _angle(-fit_axis, axis)) < 8
    assert np.linalg.norm(np.array(out["rotation_center_position"].value) - centre) < 0.03
    assert out["rotation_radius"].value == pytest.approx(radius, rel=0.08)
    assert out["rotation_angle"].value == pytest.approx(sweep, abs=8)
    assert out["rotation_axis"].coordinate_system == "camera"
    assert out["rotation_axis"].extra["fit_residual_m"] < 0.01
    assert len(out["hand_trajectory"].value) >= 20


def test_slide_recovered_and_put_in_the_world_frame(tmp_path, hand_frame, perception):
    perception.fit_step = 3
    d = G.unit([1.0, 0.1, -0.4])
    start = np.array([-0.12, 0.02, 1.0])
    points = start + np.outer(0.30 * _ease(6, 30), d)
    video = tmp_path / "slide.avi"
    depth = _write_path_video(video, *hand_frame, points)
    # a world frame turned 90 degrees about the camera's z and shifted
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    world = G.WorldFrame(rotation=rot, translation=np.array([0.1, 0.2, -1.0]), marker_id=0,
                         marker_side_m=0.1)
    out = D.extract_skill_parameters(_ctx(video, "PTG31", len(points), depth, world),
                                     settings=perception)
    assert out["slide_direction"].coordinate_system == "world"
    assert _angle(out["slide_direction"].value, rot @ d) < 5
    assert out["slide_distance"].value == pytest.approx(0.30, abs=0.03)
    np.testing.assert_allclose(out["start_position"].value, world.to_world(start), atol=0.02)


def test_grasp_with_depth_gives_the_object_and_its_upright_axis(tmp_path, hand_frame, perception):
    perception.trajectory_step = 4
    points = np.array([0.0, 0.05, 1.1]) + np.outer(_ease(4, 16), [0.1, 0.05, 0.0])
    video = tmp_path / "grasp.avi"
    depth = _write_path_video(video, *hand_frame, points)
    out = D.extract_skill_parameters(_ctx(video, "GRASP", len(points), depth, object_name="cup"),
                                     settings=perception)
    assert list(out) == list(TASKS["GRASP"].parameters)
    pos = out["target_object_position"]
    assert pos.value is not None and pos.coordinate_system == "camera"
    assert pos.value[2] == pytest.approx(points[-1][2], abs=0.02)
    # the depth map is a wall facing the camera: the "surface" normal points at the camera
    assert _angle(out["object_upright_direction"].value, [0, 0, -1]) < 5
    assert _angle(out["approach_direction"].value, [0.1, 0.05, 0.0]) < 15
    assert out["grasp_type"].value in GRASP_TYPES
    assert out["grasp_type"].extra["object_prior"] == "cup"


def test_depth_with_holes_or_too_few_frames_gives_reasons(tmp_path, hand_frame, perception):
    points = np.tile([0.0, 0.0, 1.0], (8, 1))
    video = tmp_path / "still.avi"
    depth = _write_path_video(video, *hand_frame, points)
    depth[:] = 0  # no return anywhere
    out = D.extract_skill_parameters(_ctx(video, "PTG13", 8, depth), settings=perception)
    assert out["start_position"].value is None
    assert "no valid depth at the hand" in out["start_position"].reason
    out = D.extract_skill_parameters(_ctx(video, "PTG13", 8, depth[:2]), settings=perception)
    assert "no depth for frame" in out["end_position"].reason
    assert out["attach_direction"].value is None and out["attach_direction"].reason


@pytest.fixture(scope="module")
def blank_video(tmp_path_factory):
    """A grey room with nobody in it."""
    import cv2

    path = tmp_path_factory.mktemp("blank") / "blank.avi"
    rng = np.random.default_rng(0)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, SIZE)
    base = np.full((SIZE[1], SIZE[0], 3), 150, np.uint8)
    for _ in range(6):
        w.write(np.clip(base + rng.normal(0, 3, base.shape), 0, 255).astype(np.uint8))
    w.release()
    return path


@pytest.mark.parametrize("task", sorted(TASKS))
def test_no_hand_no_person_gives_nulls_with_reasons(blank_video, task, perception):
    perception.trajectory_step = 3
    perception.fit_step = 3
    out = D.extract_skill_parameters(_ctx(blank_video, task, 6, object_name="cup"),
                                     settings=perception)
    assert list(out) == list(TASKS[task].parameters)
    assert out["target_object_name"].value == "cup"
    for name, value in out.items():
        if name == "target_object_name":
            continue
        assert value.value is None, (name, value)
        assert value.reason, name
    assert "no hand found" in out["start_position"].reason
    assert "person" in out["start_laban"].reason or "hand" in out["start_laban"].reason


def test_body_coordinates_say_when_there_is_no_body(blank_video, perception):
    perception.positions_without_depth = "body"
    out = D.extract_skill_parameters(_ctx(blank_video, "PTG12", 6), settings=perception)
    assert out["start_position"].coordinate_system == "body"
    assert out["hand_trajectory"].value is None and out["hand_trajectory"].reason


def test_a_segment_past_the_end_of_the_video(blank_video):
    ctx = D.SegmentContext(video=blank_video, task="STG6", start_frame=50, end_frame=60, fps=30,
                           frame_size=SIZE)
    out = D.extract_skill_parameters(ctx)
    assert "beyond the end" in out["start_position"].reason


def test_real_grasp_in_place(demos_dir, perception):
    perception.trajectory_step = 20
    ctx = D.SegmentContext(
        video=demos_dir / "place.webm", task="GRASP", start_frame=182, end_frame=320, fps=30.0,
        frame_size=SIZE, text="Grasp the spam.", object_name="spam", laterality="right",
        intrinsics=G.Intrinsics.from_camera(CameraSettings()),
    )
    out = D.extract_skill_parameters(ctx, settings=perception)
    assert out["hand_laterality"].value == "right"
    for key in ("start_position", "end_position", "approach_direction", "prepre_grasp_position"):
        assert out[key].coordinate_system == "camera"
        assert len(out[key].value) == 3, key
    # the hand comes down onto the can: the approach points down the image (camera +y)
    assert out["approach_direction"].value[1] > 0.3
    assert out["grasp_type"].extra["family"] == "Power"
    no_depth = out["target_object_position"]
    assert no_depth.value is None and no_depth.reason.startswith("no depth")
    x0, y0, x1, y1 = no_depth.extra["image_bbox"]
    assert 140 < (x0 + x1) / 2 < 260 and 230 < (y0 + y1) / 2 < 330  # the can, left of the tray
    assert out["object_upright_direction"].value is None
    for key in ("start_laban", "end_laban"):
        v = out[key]
        assert v.coordinate_system == "body"
        if v.value is None:  # the demonstrator's head is out of view: no plausible pose
            assert "person" in v.reason or "pose" in v.reason, v.reason
        else:
            assert set(v.value) == set(LABAN_SEGMENTS)
            assert all(d is None or d in LABAN_DIRECTIONS for d in v.value.values()), v.value


def test_real_carry_on_the_shelf_is_in_the_marker_world(demos_dir, perception):
    perception.trajectory_step = 15
    video = demos_dir / "shelf.webm"
    # the subtitle hides the marker in these two frames: the extra frames spread over the
    # video find it
    world = D.find_world_frame(video, [253, 347], CameraSettings(), extra_frames=4)
    assert world is not None, "the shelf demonstration shows the ArUco marker"
    # the marker lies on the table: its z axis points up, against the camera's y (down)
    assert (world.rotation.T @ [0, 0, 1])[1] < -0.8
    ctx = D.SegmentContext(video=video, task="PTG12", start_frame=253, end_frame=347, fps=30.0,
                           frame_size=SIZE, object_name="juice", laterality="right",
                           intrinsics=G.Intrinsics.from_camera(CameraSettings()), world=world)
    out = D.extract_skill_parameters(ctx, settings=perception)
    traj = out["hand_trajectory"]
    assert traj.coordinate_system == "world" and len(traj.value) >= 4
    # the juice goes from the top shelf down toward the lower one: it ends lower than it starts
    assert traj.value[-1][2] < traj.value[0][2]


def test_still_path_frames_skip_only_inside_a_still_picture():
    motion = np.zeros(121)
    motion[41:81] = 0.2  # the picture changes from frame 41 to frame 80
    frames = list(range(0, 121, 5))
    skipped = D.still_path_frames(frames, motion, fps=30.0, max_gap_s=1.0)
    assert frames[0] not in skipped and frames[-1] not in skipped
    # a frame next to the movement is looked at: its neighbours' interval is not still
    assert not skipped & {40, 45, 80}
    assert {10, 15, 20, 100, 105} <= skipped
    looked = [f for f in frames if f not in skipped]
    assert max(b - a for a, b in zip(looked, looked[1:])) <= 30  # at most a second between
    assert D.still_path_frames(frames, None, fps=30.0) == set()
    assert D.still_path_frames(frames, motion[:50], fps=30.0) <= set(range(0, 45))


class _Counted:
    """The real detector, counting the frames it is run on."""

    def __init__(self, detector) -> None:
        self.detector, self.name, self.calls = detector, detector.name, 0

    def detect(self, rgb):
        self.calls += 1
        return self.detector.detect(rgb)


def test_still_path_frames_are_interpolated_not_detected(tmp_path, hand_frame, perception):
    from ites_agent.perception.hands import default_hand_detector
    from ites_agent.perception.motion import motion_signal

    start = np.array([-0.10, 0.02, 0.9])
    points = start + np.outer(0.25 * _ease(30, 30), G.unit([1.0, 0.2, 0.3]))
    video = tmp_path / "still.avi"
    depth = _write_path_video(video, *hand_frame, points)
    motion = motion_signal(video).signal
    runs = {}
    for name, signal in (("every", None), ("still skipped", motion)):
        det = _Counted(default_hand_detector(perception))
        ctx = _ctx(video, "PTG12", len(points), depth, laterality="right", motion=signal)
        out = D.extract_skill_parameters(ctx, det, settings=perception)
        runs[name] = (det.calls, out["hand_trajectory"])
    (every, full), (fewer, skipped) = runs["every"], runs["still skipped"]
    assert fewer < every
    assert skipped.extra.get("interpolated_frames") and "interpolated_frames" not in full.extra
    assert len(skipped.value) >= 0.8 * len(full.value)

    def errors(traj) -> np.ndarray:  # metres from the path the video was made from
        return np.linalg.norm(np.subtract(traj.value, points[traj.extra["frames"]]), axis=1)

    assert np.median(errors(skipped)) <= np.median(errors(full)) + 0.005
    assert errors(skipped).max() <= errors(full).max() + 0.01
