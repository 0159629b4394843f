"""Labanotation: the direction of each arm segment, digitized into one of 26 directions.

Value format (the task model's `labanotation` type): an object mapping the four arm segments to
a direction name or null,
    {"left_upper": "place-low", "left_lower": "forward-low",
     "right_upper": "right-forward-low", "right_lower": "forward-middle"}
where upper = shoulder to elbow, lower = elbow to wrist, and a name is `<azimuth>-<level>` with
azimuth one of forward, right-forward, right, right-backward, backward, left-backward, left,
left-forward and level high / middle / low (45 / 90 / 135 degrees from straight up, each
+-22.5 degrees), or `place-high` / `place-low` (within 22.5 degrees of straight up / down).

The frame is Labanotation's standard cross of axes, from MediaPipe Pose's metric world
landmarks: up is against gravity (`up`, given by the caller: the camera's up for a level camera,
or the table's normal from the marker), right from the left shoulder to the right one (made
perpendicular to up), forward = up x right. So "forward" is where the chest faces whatever the
camera's position, "right" is the demonstrator's right, and an arm hanging straight down is
place-low however the torso leans. Without `up` the torso's own axis (hips' midpoint to
shoulders' midpoint) is taken: with the head and hips out of view MediaPipe tilts it by about
20 degrees toward the camera on the demos, which turned hanging arms into forward-low.

A segment is given when its far end (the elbow for the upper arm, the wrist for the lower) is
in view (MediaPipe's visibility at least `min_visibility`), else null. Its near end may be out
of view: on tabletop recordings the shoulders are usually at or above the frame's top edge,
and the pose model places them from the torso it sees. Such a segment's direction is an
estimate, and `estimated_segments` names it (the task model carries the list: daemons).

Without the face MediaPipe's 3D forearm is poor, so the stage-2 daemon takes the lower arms
from the image instead (`forearms="image"`: `forearm_from_image`, to the detected hand's wrist),
the upper arms too (`upper_arms="image"`: `upper_arm_from_image`, from shoulders set a typical
span apart), and gives no direction for an arm whose elbow the model misplaced
(`pose.misplaced_elbows`).
Checked against a hand annotation of the demos' segment ends (benchmarks/skills.py).
"""

from __future__ import annotations

import numpy as np

from ites_agent.perception import pose as P
from ites_agent.taskmodel import LABAN_AZIMUTHS, LABAN_DIRECTIONS, LABAN_SEGMENTS

SEGMENT_LANDMARKS = {
    "left_upper": (P.L_SHOULDER, P.L_ELBOW),
    "left_lower": (P.L_ELBOW, P.L_WRIST),
    "right_upper": (P.R_SHOULDER, P.R_ELBOW),
    "right_lower": (P.R_ELBOW, P.R_WRIST),
}


CAMERA_UP = np.array([0.0, -1.0, 0.0])
"""Up for a level camera, in MediaPipe's world axes (those of the camera: y points down)."""


def body_axes(world: np.ndarray, up: np.ndarray | None = None) -> np.ndarray | None:
    """Rows forward, right, up of the body frame (3 x 3), from 33 metric pose landmarks.

    `up`: the vertical (against gravity) in the landmarks' axes; None takes the torso's axis.
    """
    if up is None:
        shoulders = (world[P.L_SHOULDER] + world[P.R_SHOULDER]) / 2
        hips = (world[P.L_HIP] + world[P.R_HIP]) / 2
        up = shoulders - hips
    up = np.asarray(up, dtype=float)
    right = world[P.R_SHOULDER] - world[P.L_SHOULDER]
    if np.linalg.norm(up) < 1e-6 or np.linalg.norm(right) < 1e-6:
        return None
    up = up / np.linalg.norm(up)
    right = right - (right @ up) * up
    if np.linalg.norm(right) < 1e-6:
        return None
    right = right / np.linalg.norm(right)
    forward = np.cross(up, right)
    return np.stack([forward, right, up])


def direction_name(vector: np.ndarray, axes: np.ndarray) -> str:
    """The Labanotation direction of `vector` in the body frame `axes` (rows forward, right, up)."""
    f, r, u = axes @ np.asarray(vector, dtype=float)
    norm = float(np.sqrt(f * f + r * r + u * u))
    if norm == 0:
        raise ValueError("a zero-length segment has no direction")
    from_up = float(np.degrees(np.arccos(np.clip(u / norm, -1.0, 1.0))))
    if from_up < 22.5:
        return "place-high"
    if from_up > 157.5:
        return "place-low"
    level = "high" if from_up < 67.5 else ("middle" if from_up < 112.5 else "low")
    azimuth = float(np.degrees(np.arctan2(r, f))) % 360.0  # 0 forward, 90 right
    name = LABAN_AZIMUTHS[int(((azimuth + 22.5) % 360.0) // 45.0)]
    return f"{name}-{level}"


def direction_vector(name: str) -> np.ndarray:
    """The unit vector (forward, right, up) a direction name stands for (its bin's centre)."""
    if name not in LABAN_DIRECTIONS:
        raise ValueError(f"unknown Labanotation direction {name!r}")
    if name == "place-high":
        return np.array([0.0, 0.0, 1.0])
    if name == "place-low":
        return np.array([0.0, 0.0, -1.0])
    azimuth, level = name.rsplit("-", 1)
    theta = np.radians({"high": 45.0, "middle": 90.0, "low": 135.0}[level])
    phi = np.radians(45.0 * LABAN_AZIMUTHS.index(azimuth))
    return np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])


def in_front(flat: np.ndarray, depth: float, axes: np.ndarray) -> np.ndarray:
    """The 3D segment with image vector `flat` (metres) and depth `depth` toward or away from
    the camera, whichever of the two points more in front of the body (`axes`' forward): an
    image gives a segment's depth only up to its sign."""
    ahead = np.array([flat[0], flat[1], depth])
    behind = np.array([flat[0], flat[1], -depth])
    return ahead if (axes @ ahead)[0] >= (axes @ behind)[0] else behind


FOREARM_M = 0.26
"""Elbow to wrist, metres, at the scale of MediaPipe's world skeleton (its torso, shoulders to
hips, is about 0.475 m on the demos; a forearm is about 0.55 of that by body proportions)."""


def forearm_from_image(pose: P.Pose, side: str, axes: np.ndarray,
                       wrist_px: np.ndarray | None = None,
                       length: float = FOREARM_M) -> np.ndarray | None:
    """The lower arm of `side` in the landmarks' axes, from the image (None without a scale).

    Why: with the head out of view MediaPipe's 3D forearm is poor (on the demos it drooped a
    forearm held out toward the camera into "-low", and put a hand reaching to the table
    straight under the elbow), while the image shows where elbow and wrist are. So the
    forearm's image vector (to `wrist_px`, a detected hand's wrist, when given) is turned into
    metres by the pose's own scale (`pose.image_scale`), and its depth is what a forearm of
    `length` needs to look that short (foreshortening); of the two depths that fit, the one
    pointing in front of the body (`axes`' forward) is taken: manipulating forearms point
    forward. An estimate, as the task model says of every direction without depth.
    """
    scale, _ = P.image_scale(pose)
    if scale <= 0:
        return None
    elbow = P.R_ELBOW if side == "right" else P.L_ELBOW
    wrist = pose.image[P.R_WRIST if side == "right" else P.L_WRIST] if wrist_px is None \
        else np.asarray(wrist_px, dtype=float)
    flat = (wrist - pose.image[elbow]) / scale
    depth = float(np.sqrt(max(length * length - float(flat @ flat), 0.0)))
    return in_front(flat, depth, axes)


SHOULDER_SPAN = 0.70
"""The distance between the shoulder joints as a fraction of the torso (shoulders' to hips'
midpoint), from body proportions (about 0.35 m against 0.50 m for an adult). Without the face
MediaPipe draws the shoulders closer together: 0.23-0.33 m on a 0.45-0.50 m torso on the demos
(0.50-0.65), the shoulder of the moving arm up to 30 px in from where the sleeve leaves the frame,
which tipped hanging upper arms 20-30 degrees outward ("right-low" for "place-low")."""


def upper_arm_from_image(pose: P.Pose, side: str, axes: np.ndarray,
                         span: float = SHOULDER_SPAN) -> np.ndarray | None:
    """The upper arm of `side` in the landmarks' axes, from the image (None without a scale).

    Why: on tabletop recordings the shoulders are at or above the frame's top edge, and the
    pose model, without the face, puts them too close together (`SHOULDER_SPAN`), so the
    elbows seem to lean out from them; and its 3D skeleton often has the elbow behind the
    shoulder where the arm hangs or reaches to the table in front. So the shoulder is moved
    along the image's shoulder line to a typical span about the shoulders' midpoint, the image
    vector from it to the elbow is turned into metres by the pose's own scale
    (`pose.image_scale`), and its depth is the 3D skeleton's depth between shoulder and elbow
    (its size; the model is unsure of its sign), pointing in front of the body (`axes`'
    forward): in manipulation the elbow is in front of or under the shoulder.
    """
    scale, _ = P.image_scale(pose)
    w, im = pose.world, pose.image
    line = im[P.R_SHOULDER] - im[P.L_SHOULDER]
    if scale <= 0 or float(np.linalg.norm(line)) == 0:
        return None
    torso = float(np.linalg.norm((w[P.L_SHOULDER] + w[P.R_SHOULDER]) / 2
                                 - (w[P.L_HIP] + w[P.R_HIP]) / 2))
    outward = line / np.linalg.norm(line) * (1.0 if side == "right" else -1.0)
    shoulder_px = (im[P.L_SHOULDER] + im[P.R_SHOULDER]) / 2 + outward * span * torso * scale / 2
    shoulder, elbow = ((P.R_SHOULDER, P.R_ELBOW) if side == "right"
                       else (P.L_SHOULDER, P.L_ELBOW))
    flat = (im[elbow] - shoulder_px) / scale
    depth = abs(float(w[elbow][2] - w[shoulder][2]))
    return in_front(flat, depth, axes)


ELBOW_VISIBILITY = 0.3
"""The least visibility of an elbow inside the frame for its upper arm's direction (the stage-2
daemon's choice; `min_visibility` holds elsewhere). Without the face MediaPipe is unsure of
elbows it places right: the left arm hanging beside the body, in full view on place's and
throw's frames, had 0.04-0.4 (most 0.2-0.4) at elbows on the sleeve's crease. Chosen on place
and throw, shelf held out (0.3: 10 more upper arms compared with the annotation, 9 the same
direction, 1 a neighbour; 0.1-0.2 added one to three more, none the same); such a direction is
marked as an estimate (`estimated_segments`)."""


def _far_end_seen(pose: P.Pose, seg: str, min_visibility: float, elbow_visibility: float | None,
                  frame_size: tuple[int, int] | None) -> bool:
    """Whether `seg`'s far end counts as in view: its visibility at least `min_visibility`, or
    for an elbow inside the frame (`frame_size`, when given) at least `elbow_visibility`."""
    b = SEGMENT_LANDMARKS[seg][1]
    vis = pose.visibility[b]
    if vis >= min_visibility:
        return True
    if elbow_visibility is None or not seg.endswith("_upper") or vis < elbow_visibility:
        return False
    if frame_size is None:
        return True
    x, y = pose.image[b]
    return 0.0 <= x < frame_size[0] and 0.0 <= y < frame_size[1]


def laban_from_pose(pose: P.Pose, min_visibility: float = 0.5,
                    up: np.ndarray | None = None, forearms: str = "world",
                    wrists: dict[str, np.ndarray] | None = None,
                    upper_arms: str = "world", elbow_visibility: float | None = None,
                    frame_size: tuple[int, int] | None = None) -> dict[str, str | None]:
    """The four arm segments' directions (see the module docstring); null where not seen.

    `forearms`: "world" takes the lower arms from MediaPipe's 3D skeleton, "image" from the
    image (`forearm_from_image`, with `wrists[side]`, a detected hand's wrist pixel, where
    given). `upper_arms`: likewise, "image" is `upper_arm_from_image`. `elbow_visibility`
    (e.g. `ELBOW_VISIBILITY`): an upper arm is also given when its elbow is inside the frame
    (`frame_size` = (width, height)) with at least this visibility.
    """
    axes = body_axes(pose.world, up)
    out: dict[str, str | None] = {}
    for seg in LABAN_SEGMENTS:
        a, b = SEGMENT_LANDMARKS[seg]
        vec = pose.world[b] - pose.world[a]
        side, part = seg.split("_")
        found = None
        if forearms == "image" and part == "lower" and axes is not None:
            found = forearm_from_image(pose, side, axes, (wrists or {}).get(side))
        elif upper_arms == "image" and part == "upper" and axes is not None:
            found = upper_arm_from_image(pose, side, axes)
        vec = found if found is not None else vec
        seen = _far_end_seen(pose, seg, min_visibility, elbow_visibility, frame_size)
        out[seg] = (direction_name(vec, axes)
                    if axes is not None and seen and np.linalg.norm(vec) > 0 else None)
    return out


ESTIMATED_BECAUSE = {
    "upper": "the shoulder is out of view: the pose model placed it from the torso",
    "lower": "the elbow is out of view: the pose model placed it from the arm",
}

UNSURE_ELBOW = ("the pose model is unsure the elbow is in view (visibility below {:.1f}): "
                "its place in the frame is the model's estimate")


def estimated_segments(pose: P.Pose, min_visibility: float = 0.5,
                       frame_size: tuple[int, int] | None = None,
                       elbow_visibility: float | None = None) -> dict[str, str]:
    """The segments `laban_from_pose` gives whose near end is out of view, with why, and the
    upper arms it gives from an elbow of low visibility (`elbow_visibility`: `UNSURE_ELBOW`).

    Out of view: MediaPipe's visibility below `min_visibility`, or the landmark outside the
    frame (`frame_size` = (width, height); without it, only above or left of the frame). The
    model often gives a shoulder just above the frame's top edge a high visibility.
    """
    w, h = frame_size if frame_size is not None else (np.inf, np.inf)
    out: dict[str, str] = {}
    for seg in LABAN_SEGMENTS:
        if not _far_end_seen(pose, seg, min_visibility, elbow_visibility, frame_size):
            continue
        a, b = SEGMENT_LANDMARKS[seg]
        x, y = pose.image[a]
        outside = not (0.0 <= x < w and 0.0 <= y < h)
        if pose.visibility[a] < min_visibility or outside:
            out[seg] = ESTIMATED_BECAUSE[seg.split("_")[1]]
        elif pose.visibility[b] < min_visibility:
            out[seg] = UNSURE_ELBOW.format(min_visibility)
    return out


def direction_angle(a: str, b: str) -> float:
    """Degrees between the centres of two direction names' bins (0: the same direction; 45:
    neighbours, e.g. forward-low and place-low). Used to compare directions against hand
    annotations, where a neighbouring bin is a near miss rather than a wrong answer."""
    cos = float(np.clip(direction_vector(a) @ direction_vector(b), -1.0, 1.0))
    return float(np.degrees(np.arccos(cos)))


def near_direction(a: str, b: str) -> bool:
    """Whether two direction names are the same or neighbouring bins (at most 45 degrees
    apart, the size of a hand annotation's usual doubt)."""
    return direction_angle(a, b) <= 45.0 + 1e-6
