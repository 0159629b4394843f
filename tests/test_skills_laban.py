"""Labanotation in the body's own frame, and the pose checks it relies on (synthetic bodies)."""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.perception import pose as P
from ites_agent.perception.grasp import HandAngles, synthesize_hand
from ites_agent.perception.hands import Hand
from ites_agent.perception.laban import (
    CAMERA_UP,
    body_axes,
    direction_angle,
    direction_name,
    direction_vector,
    estimated_segments,
    laban_from_pose,
    near_direction,
)
from ites_agent.taskmodel import LABAN_DIRECTIONS


def _body(right_elbow, right_wrist, left_elbow, left_wrist, yaw_deg: float = 0.0,
          scale_px: float = 300.0) -> P.Pose:
    """A person facing the camera (turned by `yaw_deg`), arms given in the body's own frame.

    Body frame: (forward, right, up); camera axes: x right, y down, z away. Facing the camera,
    forward is -z and the person's right is -x.
    """
    yaw = np.radians(yaw_deg)
    fwd = np.array([np.sin(yaw), 0.0, -np.cos(yaw)])
    right = np.array([-np.cos(yaw), 0.0, -np.sin(yaw)])
    up = np.array([0.0, -1.0, 0.0])

    def cam(v):
        return v[0] * fwd + v[1] * right + v[2] * up

    world = np.zeros((33, 3))
    world[P.L_HIP], world[P.R_HIP] = cam([0, -0.1, 0]), cam([0, 0.1, 0])
    world[P.L_SHOULDER], world[P.R_SHOULDER] = cam([0, -0.18, 0.5]), cam([0, 0.18, 0.5])
    world[P.R_ELBOW] = world[P.R_SHOULDER] + cam(np.array(right_elbow) * 0.3)
    world[P.R_WRIST] = world[P.R_ELBOW] + cam(np.array(right_wrist) * 0.25)
    world[P.L_ELBOW] = world[P.L_SHOULDER] + cam(np.array(left_elbow) * 0.3)
    world[P.L_WRIST] = world[P.L_ELBOW] + cam(np.array(left_wrist) * 0.25)
    for w, i, p in ((P.R_WRIST, P.R_INDEX, P.R_PINKY), (P.L_WRIST, P.L_INDEX, P.L_PINKY)):
        world[i] = world[p] = world[w]
    image = np.column_stack([320 + scale_px * world[:, 0], 300 + scale_px * world[:, 1]])
    return P.Pose(image=image, visibility=np.ones(33), world=world)


FORWARD, RIGHT, UP = (1, 0, 0), (0, 1, 0), (0, 0, 1)
DOWN, LEFT = (0, 0, -1), (0, -1, 0)


def test_every_direction_name_round_trips():
    axes = np.eye(3)
    for name in LABAN_DIRECTIONS:
        assert direction_name(direction_vector(name), axes) == name
    assert len(LABAN_DIRECTIONS) == 26


def test_levels_and_places():
    axes = np.eye(3)
    assert direction_name([0, 0, 1], axes) == "place-high"
    assert direction_name([0.05, 0, -1], axes) == "place-low"
    assert direction_name([1, 1, 1.4], axes) == "right-forward-high"
    assert direction_name([-1, 0, -1], axes) == "backward-low"
    with pytest.raises(ValueError):
        direction_name([0, 0, 0], axes)


@pytest.mark.parametrize("yaw", [0.0, 40.0, -70.0])
def test_directions_are_in_the_body_frame_whatever_the_camera(yaw):
    pose = _body(FORWARD, FORWARD, DOWN, FORWARD, yaw_deg=yaw)
    assert laban_from_pose(pose) == {
        "left_upper": "place-low", "left_lower": "forward-middle",
        "right_upper": "forward-middle", "right_lower": "forward-middle",
    }
    pose = _body(RIGHT, UP, LEFT, DOWN, yaw_deg=yaw)
    out = laban_from_pose(pose)
    assert out["right_upper"] == "right-middle" and out["right_lower"] == "place-high"
    assert out["left_upper"] == "left-middle" and out["left_lower"] == "place-low"


def test_body_axes_follow_the_person():
    axes = body_axes(_body(FORWARD, FORWARD, DOWN, DOWN).world)
    np.testing.assert_allclose(axes[0], [0, 0, -1], atol=1e-9)  # facing the camera
    np.testing.assert_allclose(axes[1], [-1, 0, 0], atol=1e-9)  # their right: image left


def test_unseen_segments_are_null():
    pose = _body(FORWARD, FORWARD, DOWN, DOWN)
    pose.visibility[P.L_WRIST] = 0.1
    out = laban_from_pose(pose)
    assert out["left_lower"] is None and out["left_upper"] == "place-low"


def _hand_at(px: np.ndarray, side: str, size_px: float = 40.0) -> Hand:
    lm = synthesize_hand(HandAngles(((20, 20, 10),) * 4))
    image = px + lm[:, :2] / np.linalg.norm(lm[9] - lm[0]) * size_px
    image = image - image[0] + px
    return Hand(side=side, score=0.95, image=image, world=lm)


def test_a_mirrored_pose_is_turned_back_by_the_hands():
    true = _body(RIGHT, FORWARD, DOWN, DOWN)
    # what MediaPipe returns when it takes the person for seen from behind: sides swapped
    mirrored = P.Pose(image=true.image[P._SWAP], visibility=true.visibility,
                      world=true.world[P._SWAP])
    hand = _hand_at(true.image[P.R_WRIST], "right", size_px=25)
    assert mirrored.mirrored_against([hand]) is True
    assert true.mirrored_against([hand]) is False
    fixed = P.oriented(mirrored, [hand])
    assert laban_from_pose(fixed) == laban_from_pose(true)


def test_a_pose_too_small_for_the_hands_is_refused():
    pose = _body(FORWARD, FORWARD, DOWN, DOWN, scale_px=300)  # shoulders 108 px apart
    assert P.pose_problem(pose, [_hand_at(pose.image[P.R_WRIST], "right", 25)]) is None
    problem = P.pose_problem(pose, [_hand_at(pose.image[P.R_WRIST], "right", 60)])
    assert problem and "too small" in problem
    assert "no hand" in P.pose_problem(pose, [])


def test_wrist_confirmation_needs_the_forearm_to_point_into_the_hand():
    pose = _body(DOWN, RIGHT, DOWN, DOWN)  # forearm across the image, not toward the camera
    wrist, elbow = pose.image[P.R_WRIST], pose.image[P.R_ELBOW]
    along = _hand_at(wrist, "right", 25)
    # rotate the hand so its wrist->knuckle direction follows the forearm
    fore = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    d = along.image[9] - along.image[0]
    ang = np.arctan2(fore[1], fore[0]) - np.arctan2(d[1], d[0])
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    aligned = Hand("right", 0.9, (along.image - wrist) @ rot.T + wrist, along.world)
    assert P.wrist_confirmed(pose, aligned)
    far = Hand("right", 0.9, aligned.image + 200, aligned.world)
    assert not P.wrist_confirmed(pose, far)


def _tilted(deg: float) -> P.Pose:
    """A person whose torso MediaPipe tilts `deg` toward the camera, arms hanging straight
    down (gravity) and the right forearm pointing forward (toward the camera)."""
    pose = _body(DOWN, FORWARD, DOWN, DOWN)
    t = np.radians(deg)
    world = pose.world.copy()
    # turn the shoulders about the hips' line: up (camera -y) tips toward the camera (-z)
    for i in (P.L_SHOULDER, P.R_SHOULDER):
        y, z = world[i, 1], world[i, 2]
        world[i, 1], world[i, 2] = y * np.cos(t) - z * np.sin(t), y * np.sin(t) + z * np.cos(t)
    for elbow, shoulder in ((P.R_ELBOW, P.R_SHOULDER), (P.L_ELBOW, P.L_SHOULDER)):
        world[elbow] = world[shoulder] + [0.0, 0.3, 0.0]  # straight down in the camera
    world[P.L_WRIST] = world[P.L_ELBOW] + [0.0, 0.25, 0.0]
    world[P.R_WRIST] = world[P.R_ELBOW] + [0.0, 0.0, -0.25]  # toward the camera
    return P.Pose(image=pose.image, visibility=pose.visibility, world=world)


def test_the_vertical_is_gravity_not_the_torso_s_tilt():
    pose = _tilted(25.0)
    by_gravity = laban_from_pose(pose, up=CAMERA_UP)
    assert by_gravity == {"left_upper": "place-low", "left_lower": "place-low",
                          "right_upper": "place-low", "right_lower": "forward-middle"}
    by_torso = laban_from_pose(pose)  # the tilted torso makes hanging arms point forward
    assert by_torso["left_upper"] == "forward-low"


def test_a_segment_whose_near_end_is_out_of_view_is_given_as_an_estimate():
    pose = _body(RIGHT, FORWARD, DOWN, DOWN)
    pose.visibility[P.R_SHOULDER] = 0.2  # above the frame's top edge
    out = laban_from_pose(pose)
    assert out["right_upper"] == "right-middle" and out["right_lower"] == "forward-middle"
    est = estimated_segments(pose)
    assert list(est) == ["right_upper"] and "shoulder" in est["right_upper"]
    pose.visibility[P.R_ELBOW] = 0.2  # the elbow hidden too: no upper arm, lower estimated
    out = laban_from_pose(pose)
    assert out["right_upper"] is None and out["right_lower"] == "forward-middle"
    assert list(estimated_segments(pose)) == ["right_lower"]


def test_a_shoulder_above_the_frame_makes_its_upper_arm_an_estimate():
    pose = _body(RIGHT, FORWARD, DOWN, DOWN)  # visibilities all 1
    assert estimated_segments(pose, frame_size=(640, 480)) == {}
    pose.image[P.L_SHOULDER] = [400.0, -12.0]  # just above the top edge
    est = estimated_segments(pose, frame_size=(640, 480))
    assert list(est) == ["left_upper"] and "shoulder" in est["left_upper"]
    pose.image[P.R_SHOULDER] = [700.0, 10.0]  # right of a 640-wide frame
    assert list(estimated_segments(pose, frame_size=(640, 480))) == ["left_upper", "right_upper"]
    assert list(estimated_segments(pose)) == ["left_upper"]  # no size: only above or left


def test_direction_angle_between_bins():
    assert direction_angle("forward-low", "forward-low") == 0.0
    assert abs(direction_angle("forward-low", "place-low") - 45.0) < 1e-9
    assert abs(direction_angle("right-middle", "forward-middle") - 90.0) < 1e-9
    assert abs(direction_angle("place-high", "place-low") - 180.0) < 1e-9
    assert near_direction("forward-low", "place-low")
    assert not near_direction("right-middle", "forward-middle")


@pytest.mark.parametrize("yaw", [0.0, 40.0])
def test_a_forearm_from_the_image_points_in_front_of_the_body(yaw):
    # the right forearm toward the camera and down; its 3D in the skeleton drooped straight down
    fwd_low = (np.sqrt(0.5), 0.0, -np.sqrt(0.5))
    pose = _body(DOWN, fwd_low, DOWN, DOWN, yaw_deg=yaw)
    assert laban_from_pose(pose, forearms="image")["right_lower"] == "forward-low"
    drooped = pose.world.copy()
    drooped[P.R_WRIST] = drooped[P.R_ELBOW] + [0.0, 0.25, 0.0]
    world_only = P.Pose(image=pose.image, visibility=pose.visibility, world=drooped)
    assert laban_from_pose(world_only)["right_lower"] == "place-low"
    assert laban_from_pose(world_only, forearms="image")["right_lower"] == "forward-low"


def test_a_detected_hand_s_wrist_moves_the_forearm():
    pose = _body(DOWN, FORWARD, DOWN, DOWN)  # right forearm straight at the camera
    assert laban_from_pose(pose, forearms="image")["right_lower"] == "forward-middle"
    # the hand found a forearm's length to the person's right (image left, facing the camera)
    wrist = pose.image[P.R_ELBOW] + [-300.0 * 0.26, 0.0]
    out = laban_from_pose(pose, forearms="image", wrists={"right": wrist})
    assert out["right_lower"] == "right-middle" and out["left_lower"] == "place-low"


def _shoulders_in(pose: P.Pose, metres: float) -> P.Pose:
    """`pose` with both shoulders moved `metres` toward the midline, in 3D and in the image (as
    MediaPipe draws them without the face); elbows and wrists stay."""
    world, image = pose.world.copy(), pose.image.copy()
    mid = (world[P.L_SHOULDER] + world[P.R_SHOULDER]) / 2
    scale = (image[P.R_SHOULDER, 0] - image[P.L_SHOULDER, 0]) / (
        world[P.R_SHOULDER, 0] - world[P.L_SHOULDER, 0])
    for i in (P.L_SHOULDER, P.R_SHOULDER):
        step = metres * (mid - world[i]) / np.linalg.norm(mid - world[i])
        world[i] += step
        image[i] += scale * step[:2]
    return P.Pose(image=image, visibility=pose.visibility, world=world)


def test_an_upper_arm_from_the_image_takes_the_shoulders_a_typical_span_apart():
    # the right upper arm hangs 10 degrees out; the model drew the shoulders 8 cm too far in
    out10 = (0.0, np.sin(np.radians(10)), -np.cos(np.radians(10)))
    pose = _shoulders_in(_body(out10, FORWARD, DOWN, FORWARD), 0.08)
    assert laban_from_pose(pose)["right_upper"] == "right-low"
    got = laban_from_pose(pose, upper_arms="image")
    assert got["right_upper"] == "place-low" and got["left_upper"] == "place-low"
    # the forearms are not touched by it
    assert got["right_lower"] == laban_from_pose(pose)["right_lower"] == "forward-middle"


def test_an_upper_arm_from_the_image_points_in_front_of_the_body():
    # the model put the right elbow 35 degrees behind the shoulder of a person facing the
    # camera; its depth is kept, its sign is the one in front of the body
    back = (-np.sin(np.radians(35)), 0.0, -np.cos(np.radians(35)))
    pose = _body(back, FORWARD, DOWN, FORWARD)
    assert laban_from_pose(pose)["right_upper"] == "backward-low"
    assert laban_from_pose(pose, upper_arms="image")["right_upper"] == "forward-low"


@pytest.mark.parametrize("yaw", [0.0, 50.0])
def test_an_upper_arm_in_front_stays_in_front(yaw):
    up_front = (np.sin(np.radians(60)), 0.0, np.cos(np.radians(60)))  # raised forward
    pose = _body(up_front, FORWARD, DOWN, FORWARD, yaw_deg=yaw)
    assert laban_from_pose(pose, upper_arms="image")["right_upper"] == "forward-high"
    side_low = (0.0, np.sin(np.radians(45)), -np.cos(np.radians(45)))  # out to the side
    pose = _body(side_low, FORWARD, DOWN, FORWARD, yaw_deg=yaw)
    assert laban_from_pose(pose, upper_arms="image")["right_upper"] == "right-low"


def test_an_elbow_the_model_is_unsure_of_gives_its_upper_arm_as_an_estimate():
    pose = _body(DOWN, FORWARD, DOWN, DOWN)
    vis = pose.visibility.copy()
    vis[P.L_ELBOW] = 0.35  # in the frame, the model unsure of it
    unsure = P.Pose(image=pose.image, visibility=vis, world=pose.world)
    assert laban_from_pose(unsure)["left_upper"] is None  # the default threshold: not seen
    size = (640, 480)
    got = laban_from_pose(unsure, elbow_visibility=0.3, frame_size=size)
    assert got["left_upper"] == "place-low"
    assert got["left_lower"] == "place-low"  # the forearm's far end, the wrist, is seen
    marks = estimated_segments(unsure, frame_size=size, elbow_visibility=0.3)
    assert "unsure the elbow" in marks["left_upper"]
    assert "elbow is out of view" in marks["left_lower"]
    assert "right_upper" not in marks
    # too unsure, or outside the frame: not given
    vis[P.L_ELBOW] = 0.2
    assert laban_from_pose(P.Pose(image=pose.image, visibility=vis, world=pose.world),
                           elbow_visibility=0.3, frame_size=size)["left_upper"] is None
    vis[P.L_ELBOW] = 0.35
    assert laban_from_pose(unsure, elbow_visibility=0.3,
                           frame_size=(int(pose.image[P.L_ELBOW, 0]), 480))["left_upper"] is None


def test_a_squeezed_pose_is_refused():
    pose = _body(FORWARD, FORWARD, DOWN, DOWN)
    hand = _hand_at(pose.image[P.R_WRIST], "right", 25)
    assert P.pose_problem(pose, [hand]) is None
    world = pose.world.copy()
    world[P.L_SHOULDER] = world[P.R_SHOULDER] + [0.1, 0.0, 0.0]  # 0.10 m apart
    squeezed = P.Pose(image=pose.image, visibility=pose.visibility, world=world)
    assert "squeezed" in P.pose_problem(squeezed, [hand])


def test_the_arm_ending_at_the_manipulating_hand_names_the_side():
    true = _body(RIGHT, FORWARD, DOWN, DOWN)
    mirrored = P.Pose(image=true.image[P._SWAP], visibility=true.visibility,
                      world=true.world[P._SWAP])
    wrong_label = _hand_at(true.image[P.R_WRIST], "left", size_px=25)  # Hands mislabels it
    assert laban_from_pose(P.oriented(mirrored, [wrong_label])) != laban_from_pose(true)
    named = P.oriented_to(mirrored, wrong_label, "right")
    assert named is not None and laban_from_pose(named) == laban_from_pose(true)
    assert P.oriented_to(true, wrong_label, "right") is true
    far = _hand_at(true.image[P.R_WRIST] + 500.0, "right", size_px=25)
    assert P.oriented_to(true, far, "right") is None


def test_an_elbow_beside_the_shoulder_is_misplaced():
    pose = _body(DOWN, FORWARD, DOWN, DOWN)  # upper arms 0.30 m, torso 0.5 m: 0.6
    assert P.misplaced_elbows(pose) == {}
    world = pose.world.copy()
    world[P.R_ELBOW] = world[P.R_SHOULDER] + [0.0, 0.1, 0.0]  # 0.2 of the torso
    bent = P.Pose(image=pose.image, visibility=pose.visibility, world=world)
    why = P.misplaced_elbows(bent)
    assert set(why) == {"right"} and "misplaced" in why["right"]
    assert 0.2 < P.MIN_UPPER_ARM < 0.6
    # the arm on the hand has a misplaced elbow: the pose is refused
    hand = _hand_at(pose.image[P.R_WRIST], "right", 25)
    assert P.pose_problem(pose, [hand]) is None
    assert "misplaced" in P.pose_problem(bent, [hand])


def test_an_elbow_across_the_midline_is_misplaced():
    pose = _body(DOWN, FORWARD, DOWN, DOWN)
    world = pose.world.copy()
    # the left elbow laid over the right arm (seen when the model loses the body)
    world[P.L_ELBOW] = world[P.R_ELBOW] + [0.0, 0.0, -0.05]
    why = P.misplaced_elbows(P.Pose(image=pose.image, visibility=pose.visibility, world=world))
    assert set(why) == {"left"} and "midline" in why["left"]
