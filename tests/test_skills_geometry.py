"""Geometry behind the skill parameters: camera model, marker world frame, fits, cleaning."""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.config import CameraSettings
from ites_agent.perception import geometry as G


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(G.unit(a) @ G.unit(b), -1, 1))))


# --- camera ---------------------------------------------------------------------------------


def test_intrinsics_scale_with_frame_size():
    intr = G.Intrinsics.from_camera(CameraSettings(), (640, 360))
    assert intr.width == 640 and intr.height == 360
    assert intr.fx == pytest.approx(599.849 / 2)
    assert intr.cy == pytest.approx((367.574 + 0.5) / 2 - 0.5)  # pixel centres move
    assert intr.scaled_to((640, 360)) is intr


def test_back_projection_inverts_projection():
    intr = G.Intrinsics(width=640, height=360, fx=300.0, fy=300.0, cx=320.0, cy=180.0)
    pts = np.array([[0.1, -0.2, 1.0], [-0.3, 0.05, 2.5]])
    uv = intr.project(pts)
    back = intr.back_project(uv, pts[:, 2])
    np.testing.assert_allclose(back, pts, atol=1e-9)


def test_depth_at_ignores_holes_and_background():
    depth = np.full((50, 50), 800, np.uint16)
    depth[23:27, 23:27] = 0  # no return
    depth[22, 22:25] = 3000  # background between the fingers
    z = G.depth_at(depth, np.array([[25, 25]]), radius=4)
    assert z == pytest.approx(0.8)
    assert G.depth_at(np.zeros((10, 10)), np.array([[5, 5]])) is None


def test_hand_model_translation_recovers_the_offset():
    intr = G.Intrinsics(width=640, height=360, fx=300.0, fy=300.0, cx=320.0, cy=180.0)
    rng = np.random.default_rng(0)
    model = rng.normal(0, 0.04, (21, 3))
    t = np.array([0.12, -0.05, 0.9])
    uv = intr.project(model + t)
    np.testing.assert_allclose(G.hand_translation_from_model(model, uv, intr), t, atol=1e-6)


# --- world frame ----------------------------------------------------------------------------


def _marker_video(path, R, t, intr, n=4):
    """A video of an ArUco marker (DICT_4X4_50 id 0, 0.10 m) seen at pose (R, t)."""
    import cv2

    side = 0.10
    img = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), 0, 240, borderBits=1)
    img = cv2.copyMakeBorder(img, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    # the black square spans pixels 40..280 of the 320-pixel sheet
    h = side / 2
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    cam = obj @ R.T + t
    dst = intr.project(cam).astype(np.float32)
    src = np.array([[40, 40], [280, 40], [280, 280], [40, 280]], np.float32)
    H = cv2.getPerspectiveTransform(src, dst)
    sheet = cv2.warpPerspective(img, H, (intr.width, intr.height), borderValue=128)
    frame = cv2.cvtColor(sheet, cv2.COLOR_GRAY2BGR)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30,
                             (intr.width, intr.height))
    for _ in range(n):
        writer.write(frame)
    writer.release()


def test_marker_sets_the_world_frame(tmp_path):
    import cv2

    intr = G.Intrinsics.from_camera(CameraSettings(), (640, 360))
    # the marker lies on a table 0.8 m in front of a camera tilted 35 degrees down
    R, _ = cv2.Rodrigues(np.array([np.radians(-145), 0.0, np.radians(10)]))
    t = np.array([0.05, 0.10, 0.80])
    video = tmp_path / "marker.avi"
    _marker_video(video, R, t, intr)
    world = G.find_world_frame(video, [0, 2], CameraSettings(), extra_frames=0)
    assert world is not None and len(world.frames) == 2
    # the marker's centre is the world origin; its axes map back to R's columns
    np.testing.assert_allclose(world.to_world(t), [0, 0, 0], atol=0.01)
    assert _angle(world.rotation.T @ [0, 0, 1], R[:, 2]) < 3.0
    assert _angle(world.rotation.T @ [1, 0, 0], R[:, 0]) < 3.0
    assert world.reprojection_px < 1.0
    json_ready = world.to_dict()
    assert json_ready["marker_id"] == 0 and len(json_ready["matrix_world_from_camera"]) == 4


def test_no_marker_gives_no_world_frame(tmp_path):
    import cv2

    video = tmp_path / "blank.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 180))
    for _ in range(3):
        w.write(np.full((180, 320, 3), 90, np.uint8))
    w.release()
    assert G.find_world_frame(video, [0, 1], CameraSettings(), extra_frames=0) is None


def test_combining_marker_poses_drops_a_flipped_one():
    R = np.eye(3)
    flipped = np.diag([1.0, -1.0, -1.0])
    poses = [(0, R, np.array([0, 0, 1.0]), 0.2), (1, R, np.array([0.001, 0, 1.0]), 0.2),
             (2, flipped, np.array([0, 0, 1.0]), 0.3)]
    world = G.combine_marker_poses(poses, 0, 0.1)
    assert world.frames == (0, 1)


# --- fits -----------------------------------------------------------------------------------


def _arc(axis, centre, radius, degrees, n, rng=None, noise=0.0):
    axis = G.unit(axis)
    e1 = G.unit(np.cross(axis, [0.3, 0.5, 0.8]))
    e2 = np.cross(axis, e1)
    th = np.radians(np.linspace(0, degrees, n))
    pts = centre + radius * (np.outer(np.cos(th), e1) + np.outer(np.sin(th), e2))
    if rng is not None:
        pts = pts + rng.normal(0, noise, pts.shape)
    return pts


def test_circle_fit_recovers_a_tilted_hinge():
    rng = np.random.default_rng(3)
    axis = np.array([0.2, -1.0, 0.1])
    centre = np.array([0.3, 0.1, 1.2])
    pts = _arc(axis, centre, 0.4, 80, 70, rng, 0.003)
    _, clean, _ = G.clean_trajectory(range(len(pts)), pts)
    fit = G.fit_circle_3d(clean)
    assert _angle(fit.axis, axis) < 5 or _angle(-fit.axis, axis) < 5
    assert np.linalg.norm(fit.center - centre) < 0.02
    assert fit.radius_m == pytest.approx(0.4, rel=0.05)
    assert fit.angle_deg == pytest.approx(80, abs=5)
    assert fit.residual_m < 0.01


def test_hinge_axis_sign_makes_the_angle_positive():
    axis = np.array([0.0, 0.0, 1.0])
    forward = G.fit_circle_3d(_arc(axis, np.zeros(3), 0.3, 90, 20))
    backward = G.fit_circle_3d(_arc(axis, np.zeros(3), 0.3, 90, 20)[::-1])
    assert forward.angle_deg > 0 and backward.angle_deg > 0
    assert forward.axis @ axis > 0.99 and backward.axis @ axis < -0.99


def test_line_fit_gives_direction_and_distance():
    rng = np.random.default_rng(1)
    d = G.unit([1.0, 0.2, -0.3])
    s = (1 - np.cos(np.linspace(0, np.pi, 40))) / 2
    pts = np.array([0.1, 0.0, 1.0]) + np.outer(0.35 * s, d) + rng.normal(0, 0.003, (40, 3))
    fit = G.fit_line(pts)
    assert _angle(fit.direction, d) < 5
    assert fit.distance_m == pytest.approx(0.35, abs=0.02)


def test_outliers_are_rejected_and_the_path_smoothed():
    rng = np.random.default_rng(2)
    t = np.linspace(0, 1, 30)
    pts = np.column_stack([t * 0.3, np.zeros(30), np.ones(30)]) + rng.normal(0, 0.002, (30, 3))
    pts[12] += [0.0, 0.08, 0.0]  # the other hand for one frame
    keep = G.reject_outliers(pts)
    assert not keep[12] and keep.sum() == 29
    frames, smooth, dropped = G.clean_trajectory(range(30), pts)
    assert dropped == [12] and len(frames) == 29
    assert np.abs(smooth[:, 1]).max() < 0.01


def test_direction_near_the_ends_skips_the_still_frames():
    # rest, move right 20 cm, then down 10 cm, rest
    still_a = np.zeros((5, 3))
    right = np.column_stack([np.linspace(0, 0.2, 10), np.zeros(10), np.zeros(10)])
    down = np.column_stack([np.full(10, 0.2), np.linspace(0, 0.1, 10), np.zeros(10)])
    still_b = np.tile([0.2, 0.1, 0.0], (5, 1))
    path = np.vstack([still_a, right, down, still_b])
    end = G.direction_near_end(path, "end", span_m=0.08)
    start = G.direction_near_end(path, "start", span_m=0.08)
    assert _angle(end, [0, 1, 0]) < 10  # arriving downward
    assert _angle(start, [1, 0, 0]) < 10  # leaving to the right
    assert G.direction_near_end(np.zeros((5, 3)), "end") is None
    pre = G.point_at_distance_before_end(path, 0.10)
    assert np.linalg.norm(pre - path[-1]) >= 0.10
