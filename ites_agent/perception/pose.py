"""The demonstrator's body pose: MediaPipe Pose (legacy `mp.solutions.pose`, complexity 1).

Only complexity 1 ships with the wheel (0 and 2 try to download their models and fail
offline), so that is what runs. A `Pose` holds the 33 landmarks in pixels with their
visibility, and MediaPipe's metric world landmarks (metres, origin between the hips, axes
aligned with the camera: x right, y down, z away from the camera).

Why a region search: MediaPipe's pose detector finds people by their face. The demonstrations
are framed on the hands and table, so the head is usually cut off and the detector fails, or
worse, finds a "face" in the shirt and returns a skeleton upside down inside the torso (seen on
the real demos: hips above the shoulders), though the torso and arms are in full view. The
landmark model itself does not need a face: given the region of the image where a body is, it
finds the 33 landmarks and two auxiliary points from which MediaPipe derives the next region.
So the landmark model is run directly (the wheel's own weights, outside MediaPipe's graph: see
`MediaPipePose`) from a few fixed starting regions of the frame (`REGION_STARTS`), each refined
once from the model's own auxiliary points (as MediaPipe's tracking does from frame to frame,
here on the same frame), and the first pose the caller's plausibility check accepts is taken;
the detector is the fallback when none is (`estimate_poses`). Everything depends on the frame
alone: no seed frames, no state kept between frames (an earlier design tracked from other
frames of the video, and results then depended on what had been asked before).

Why a pose can come out mirrored: without the face the model cannot always tell front from
back, and then it swaps the body's sides. `Pose.mirrored_against(hands)`
checks the pose's wrists against the hands' own side labels and `Pose.unmirrored()` corrects
it; Labanotation relies on this.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ites_agent.perception.graphs import GraphPool
from ites_agent.perception.hands import Hand, quiet_mediapipe

#: Landmark indices (MediaPipe Pose).
NOSE = 0
L_SHOULDER, R_SHOULDER = 11, 12
L_ELBOW, R_ELBOW = 13, 14
L_WRIST, R_WRIST = 15, 16
L_PINKY, R_PINKY = 17, 18
L_INDEX, R_INDEX = 19, 20
L_HIP, R_HIP = 23, 24
#: Left/right landmark pairs, for mirroring.
_PAIRS = [(1, 4), (2, 5), (3, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16), (17, 18),
          (19, 20), (21, 22), (23, 24), (25, 26), (27, 28), (29, 30), (31, 32)]
_SWAP = np.arange(33)
for _a, _b in _PAIRS:
    _SWAP[_a], _SWAP[_b] = _b, _a


@dataclass(frozen=True, eq=False)
class Pose:
    """One person's pose in one frame."""

    image: np.ndarray
    """33 x 2 landmark pixels."""
    visibility: np.ndarray
    """33 visibilities in [0, 1] (MediaPipe's estimate that the landmark is in view)."""
    world: np.ndarray
    """33 x 3 metric landmarks: origin between the hips, x right, y down, z away from camera."""
    found_by: str = "detector"
    """What found it: "detector" (MediaPipe's full graph) or "region search" (the landmark
    model alone on regions of the frame, when the detector found no plausible body)."""

    def wrist_px(self, side: str) -> np.ndarray:
        """Pixel of the wrist of the person's `side` hand."""
        return self.image[R_WRIST if side == "right" else L_WRIST]

    def palm_world(self, side: str) -> np.ndarray:
        """Metric position of a hand's palm (mean of wrist, index and pinky knuckle landmarks)."""
        idx = [R_WRIST, R_INDEX, R_PINKY] if side == "right" else [L_WRIST, L_INDEX, L_PINKY]
        return self.world[idx].mean(axis=0)

    def side_of_pixel(self, px: np.ndarray) -> tuple[str, float]:
        """Which of the pose's wrists is nearer to pixel `px`, and that distance in pixels."""
        dl = float(np.linalg.norm(self.image[L_WRIST] - px))
        dr = float(np.linalg.norm(self.image[R_WRIST] - px))
        return ("left", dl) if dl <= dr else ("right", dr)

    def mirrored_against(self, hands: Sequence[Hand], max_px: float | None = None) -> bool | None:
        """Whether the pose's sides disagree with the hands' side labels (None: no evidence).

        Each hand votes (weighted by its label's score) for the pose wrist nearest its own wrist,
        when that wrist is within `max_px` (default: 3 palm lengths; the pose's wrist is often
        a palm length off when the arm reaches toward the camera).
        """
        votes = 0.0
        for hand in hands:
            side, dist = self.side_of_pixel(hand.image[0])
            limit = max_px if max_px is not None else 3.0 * hand.size_px
            if dist > limit:
                continue
            weight = hand.score - 0.5
            votes += weight if side != hand.side else -weight
        if votes == 0.0:
            return None
        return votes > 0

    def unmirrored(self) -> Pose:
        """The pose with its left and right landmarks swapped.

        Only the labels are wrong in a mirrored pose: its depths follow the image (an arm
        reaching toward the camera is nearer the camera either way), so they are kept. Checked
        on the real demos: swapping alone turns "right-backward" reaches to the table into
        "forward-low", as the frames show.
        """
        return replace(self, image=self.image[_SWAP].copy(),
                       visibility=self.visibility[_SWAP].copy(), world=self.world[_SWAP].copy())


def _pose_from(landmarks, world_landmarks, w: int, h: int, found_by: str) -> Pose | None:
    if not landmarks or not world_landmarks:
        return None
    lm = landmarks.landmark
    image = np.array([[p.x * w, p.y * h] for p in lm], dtype=float)
    vis = np.array([p.visibility for p in lm], dtype=float)
    world = np.array([[p.x, p.y, p.z] for p in world_landmarks.landmark], dtype=float)
    return Pose(image=image, visibility=vis, world=world, found_by=found_by)


@dataclass(frozen=True)
class Region:
    """Where the landmark model looks: a square of `size` pixels centred on (`cx`, `cy`),
    turned by `rotation` radians (MediaPipe's `NormalizedRect`, in pixels)."""

    cx: float
    cy: float
    size: float
    rotation: float = 0.0

    @staticmethod
    def from_auxiliary(aux: np.ndarray) -> Region:
        """The region MediaPipe derives from a pose's two auxiliary points (hips' centre, and
        a point whose distance sets the body's scale and whose direction sets its rotation):
        a square 2.5 times that distance wide, as in its `pose_landmarks_to_roi` graph."""
        (x0, y0), (x1, y1) = aux[0], aux[1]
        size = 2.0 * float(np.hypot(x1 - x0, y1 - y0)) * 1.25
        rotation = np.pi / 2 - np.arctan2(-(y1 - y0), x1 - x0)
        rotation = (rotation + np.pi) % (2 * np.pi) - np.pi
        return Region(float(x0), float(y0), size, float(rotation))

    def settled(self, other: Region, tolerance: float = 0.05) -> bool:
        """Whether `other` is this region within `tolerance` of its size."""
        return (np.hypot(self.cx - other.cx, self.cy - other.cy) < tolerance * self.size
                and abs(self.size - other.size) < tolerance * self.size)


REGION_STARTS = ((0.5, 0.65, 2.5), (0.25, 0.6, 2.5))
"""Starting regions of the search, (centre x / width, centre y / height, size / height),
most likely first: a person standing behind the table in the middle of the frame, hips below
the image's middle and the head above the frame (in an experiment on the demos' 24 segment-end
frames it gave the most plausible poses of the starts tried), then left of the middle (shelf's
demonstrator stands at the frame's left edge). Each is then refined by the model.
Dropped: a start right of the middle (session 6: on the 72 frames at and next to the demos'
segment ends never the first accepted one), and a smaller centred one (0.5, 0.5, 2.0) in
session 7: it was the first accepted on 5 of the 66 frames the Labanotation asks for, and the
left start is accepted on all 5; without it the Labanotation on place and throw is as present
and as often the annotated direction, and the search makes a fifth fewer landmark runs (each
frame where every start fails paid its two runs)."""

REGION_STEPS = 2
"""Landmark runs per starting region: the first, then one refinement from its auxiliary points
(fewer when the region has settled: `Region.settled`). Each run costs about 20 ms of CPU."""

LANDMARK_MODEL = "modules/pose_landmark/pose_landmark_full.tflite"
"""MediaPipe Pose's landmark model (complexity 1), inside the mediapipe wheel."""

_INPUT = 256
"""The landmark model's input: a 256 x 256 RGB crop in [0, 1]."""


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class MediaPipePose:
    """MediaPipe Pose: the full graph in static mode (detector on every image), and its
    landmark model alone on a region the caller gives (`in_region`).

    Why the landmark model runs outside MediaPipe's graph: the graph (`PoseLandmarkByRoiCpu`)
    drops every pose whose presence flag is below 0.5, and with the head out of view the flag
    is low on most frames even where the landmarks are right (checked on the demos' segment
    ends: flags 0.00-0.3 on poses that lie on the arms). The model's own file from the wheel is
    run by LiteRT (`ai-edge-litert`), and the pose is judged by the caller's plausibility check
    instead (`pose_problem`).
    """

    name = "mediapipe-pose"

    def __init__(self, model_complexity: int = 1, min_confidence: float = 0.5) -> None:
        quiet_mediapipe()
        # deferred: MediaPipe, LiteRT and OpenCV are heavy to import; only the detectors need them
        import cv2
        import mediapipe as mp
        from ai_edge_litert.interpreter import Interpreter

        if model_complexity != 1:
            raise ValueError("only MediaPipe Pose's complexity 1 ships with the wheel")
        self._static = mp.solutions.pose.Pose(
            static_image_mode=True, model_complexity=model_complexity,
            min_detection_confidence=min_confidence,
        )
        model = Path(mp.__file__).parent / LANDMARK_MODEL
        self._landmarks = Interpreter(model_path=str(model), num_threads=1)
        self._landmarks.allocate_tensors()
        self._input = self._landmarks.get_input_details()[0]["index"]
        outputs = {d["name"]: d["index"] for d in self._landmarks.get_output_details()}
        # the model's outputs: 39 x (x, y, z, visibility, presence) in crop pixels, the pose
        # flag, a segmentation mask, heatmaps, and 39 x 3 world landmarks in metres
        self._points, self._world = outputs["Identity"], outputs["Identity_4"]
        self._cv2 = cv2
        self._lock = threading.Lock()

    def detect(self, rgb: np.ndarray) -> Pose | None:
        """The pose found by the detector, or None."""
        h, w = rgb.shape[:2]
        with self._lock:
            result = self._static.process(np.ascontiguousarray(rgb))
        return _pose_from(result.pose_landmarks, result.pose_world_landmarks, w, h, "detector")

    def in_region(self, rgb: np.ndarray, region: Region) -> tuple[Pose | None, Region | None]:
        """The pose the landmark model finds in `region` of `rgb`, and the region its two
        auxiliary points give for the next run (as MediaPipe's tracking derives it).

        The region is cut out turned by its rotation and scaled to the model's input (parts
        outside the image are black, as in MediaPipe); the landmarks are mapped back to the
        image, the world landmarks turned back by the rotation. No state is kept between calls.
        """
        cos, sin = np.cos(region.rotation), np.sin(region.rotation)
        k = region.size / _INPUT
        # crop pixel -> image pixel: centre + R(rotation) (crop - 128) * size / 256
        to_image = np.array([[k * cos, -k * sin, 0.0], [k * sin, k * cos, 0.0]])
        to_image[:, 2] = [region.cx, region.cy] - to_image[:, :2] @ [_INPUT / 2, _INPUT / 2]
        crop = self._cv2.warpAffine(
            np.ascontiguousarray(rgb), self._cv2.invertAffineTransform(to_image),
            (_INPUT, _INPUT), flags=self._cv2.INTER_LINEAR,
            borderMode=self._cv2.BORDER_CONSTANT, borderValue=0,
        )
        with self._lock:
            self._landmarks.set_tensor(self._input,
                                       (crop.astype(np.float32) / 255.0)[None])
            self._landmarks.invoke()
            raw = self._landmarks.get_tensor(self._points).reshape(39, 5).astype(float)
            world = self._landmarks.get_tensor(self._world).reshape(39, 3).astype(float)
        image = raw[:, :2] @ to_image[:, :2].T + to_image[:, 2]
        turn = np.array([[cos, -sin], [sin, cos]])
        world[:, :2] = world[:, :2] @ turn.T
        if not (np.isfinite(image).all() and np.isfinite(world).all()):
            return None, None
        pose = Pose(image=image[:33], visibility=_sigmoid(raw[:33, 3]), world=world[:33],
                    found_by="region search")
        return pose, Region.from_auxiliary(image[33:35])


class PooledPose:
    """MediaPipe Pose for concurrent callers: each call borrows a graph pair from a pool."""

    def __init__(self, model_complexity: int = 1, size: int | None = None) -> None:
        self.pool: GraphPool[MediaPipePose] = GraphPool(
            lambda: MediaPipePose(model_complexity), size
        )

    def detect(self, rgb: np.ndarray) -> Pose | None:
        """See `MediaPipePose.detect`."""
        with self.pool.lend() as graph:
            return graph.detect(rgb)

    def in_region(self, rgb: np.ndarray, region: Region) -> tuple[Pose | None, Region | None]:
        """See `MediaPipePose.in_region`."""
        with self.pool.lend() as graph:
            return graph.in_region(rgb, region)


_default: PooledPose | None = None
_default_lock = threading.Lock()


POSE_GRAPHS = 1
"""Graph pairs of the process's MediaPipe Pose. One: the pose is asked for at a frame or two
per segment end only, so a second pair bought little time for a large part of the 2 GB an
encoding may use (the hands, asked for along every path, keep one graph per core)."""


def default_pose_estimator(model_complexity: int = 1) -> PooledPose:
    """The process's MediaPipe Pose (graphs loaded on first use; `POSE_GRAPHS` of them).

    `model_complexity`: 1, the only model the wheel ships (`PerceptionSettings`)."""
    global _default
    with _default_lock:
        if _default is None:
            _default = PooledPose(model_complexity, size=POSE_GRAPHS)
        return _default


def search_regions(est, rgb: np.ndarray, accept: Callable[[Pose], bool],
                   starts: Sequence[tuple[float, float, float]] = REGION_STARTS,
                   steps: int = REGION_STEPS) -> Pose | None:
    """The first pose the landmark model finds from `starts` (see the module docstring) that
    `accept` passes, or None. Each start is refined from the model's auxiliary points until the
    region settles (`steps` runs at most); the pose of the last run is the one judged."""
    h, w = rgb.shape[:2]
    for fx, fy, fs in starts:
        region: Region | None = Region(fx * w, fy * h, fs * h)
        pose = None
        for _ in range(max(1, steps)):
            assert region is not None
            pose, nxt = est.in_region(rgb, region)
            if pose is None or nxt is None:
                break
            done = region.settled(nxt)
            region = nxt
            if done:
                break
        if pose is not None and accept(pose):
            return pose
    return None


def estimate_poses(
    frames: Mapping[int, np.ndarray],
    video: str | Path | None = None,
    estimator=None,
    load_frames: Callable[[list[int]], dict[int, np.ndarray]] | None = None,
    accept: Callable[[int, Pose], bool] | None = None,
) -> dict[int, Pose | None]:
    """The pose in each of `frames` (index -> RGB): a region search's, else the detector's.

    The region search comes first: on tabletop recordings the head is out of view and the
    detector's answer is missing or refused on nearly every frame (the demos: 0 of 24 segment
    ends), so running it first cost a detection per frame for nothing; where a face is in view
    the search's centred start finds the same body.

    Each frame's answer depends on that frame alone, never on the other frames asked for or
    on what the process did before. `accept(index, pose)` (optional) is the caller's
    plausibility check: a pose it refuses counts as not found. `video` and `load_frames` are
    no longer needed (poses were once tracked from other frames of the video) and are ignored;
    they stay for the callers that pass them.
    """
    del video, load_frames
    est = estimator or default_pose_estimator()
    ok = accept or (lambda _i, _p: True)
    out: dict[int, Pose | None] = {}
    for i, rgb in sorted(frames.items()):
        pose = search_regions(est, rgb, lambda p, i=i: ok(i, p))
        if pose is None:
            pose = est.detect(rgb)
            pose = pose if pose is not None and ok(i, pose) else None
        out[i] = pose
    return out


PALM_M = 0.10
"""A person's palm length (wrist to the middle finger's knuckle), metres: the hand detector's
`size_px` measures the same length in pixels."""

MIN_SHOULDERS_M = 0.20
"""The least distance between the shoulders of a plausible pose's metric skeleton, metres.
MediaPipe's world skeletons put them 0.23-0.33 m apart on the demos' good poses (a person seen
from the side too: the world skeleton is 3D); a lost model squeezes the body into a narrow
column with shoulders 0.05-0.15 m apart, whose arms then point anywhere (throw frames 350, 501,
593 came out 90-135 degrees from the hand annotation)."""

MIN_UPPER_ARM = 0.33
"""The shortest plausible upper arm of MediaPipe's 3D skeleton, as a fraction of its torso
(shoulders' to hips' midpoint). A person's upper arm is about 0.6 of the torso; the model's is
0.35-0.50 on the demos' segment ends. Shorter ones (0.16-0.30 there) were elbows the model put
up beside the shoulder, the real one hidden behind the forearm (throw 350: 90 degrees off)."""

MIN_ELBOW_OUT_M = 0.05
"""How far at least an elbow lies to its own side of the body's midline (the shoulders'
midpoint, along the shoulder line), metres. Elbows hang outside the torso or in front of their
own half of it; the model, lost, lays both arms over one (throw 593: the left elbow 0.02 m from
the midline on the right arm, 90 degrees off the hanging left arm)."""


def misplaced_elbows(pose: Pose, min_upper_arm: float = MIN_UPPER_ARM,
                     min_out: float = MIN_ELBOW_OUT_M) -> dict[str, str]:
    """The sides ("left", "right") whose elbow cannot be trusted, with why: an upper arm too
    short for the torso (`MIN_UPPER_ARM`) or an elbow on the other side of the body's midline
    (`MIN_ELBOW_OUT_M`). Both of that arm's segments start or end at the elbow."""
    w = pose.world
    mid = (w[L_SHOULDER] + w[R_SHOULDER]) / 2
    torso = float(np.linalg.norm(mid - (w[L_HIP] + w[R_HIP]) / 2))
    line = w[R_SHOULDER] - w[L_SHOULDER]
    span = float(np.linalg.norm(line))
    out: dict[str, str] = {}
    for side, shoulder, elbow in (("left", L_SHOULDER, L_ELBOW), ("right", R_SHOULDER, R_ELBOW)):
        upper = float(np.linalg.norm(w[elbow] - w[shoulder]))
        if torso > 0 and upper < min_upper_arm * torso:
            out[side] = (f"the pose's {side} upper arm is {upper / torso:.2f} of its torso (at "
                         f"least {min_upper_arm} when the elbow is placed right): the elbow is "
                         "misplaced")
            continue
        outward = float((w[elbow] - mid) @ line) / span if span > 0 else 0.0
        outward *= 1.0 if side == "right" else -1.0
        if outward < min_out:
            out[side] = (f"the pose's {side} elbow lies {outward:.2f} m to its side of the "
                         f"body's midline (at least {min_out}): the elbow is misplaced")
    return out


_BODY = [L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST, L_HIP, R_HIP]


def image_scale(pose: Pose) -> tuple[float, float]:
    """Pixels per metre of the pose, and how far its image skeleton is from its 3D one.

    MediaPipe's world landmarks have the camera's axes (x right, y down), so a body seen by a
    camera a metre or more away is, to a good approximation, its world landmarks' x, y scaled
    and shifted. The scale and shift are fitted by least squares over the torso and arms; the
    misfit is the RMS pixel distance left, relative to the torso's length in pixels. A pose
    whose 2D landmarks were squeezed into the torso (the model lost the body) keeps a
    person-shaped 3D skeleton, and the two disagree.
    """
    world, image = pose.world[_BODY, :2], pose.image[_BODY]
    w0, i0 = world - world.mean(axis=0), image - image.mean(axis=0)
    denom = float((w0 * w0).sum())
    if denom <= 0:
        return 0.0, float("inf")
    scale = float((w0 * i0).sum()) / denom
    misfit = float(np.sqrt(((scale * w0 - i0) ** 2).sum(axis=1).mean()))
    torso = np.linalg.norm((pose.world[L_SHOULDER] + pose.world[R_SHOULDER]) / 2
                           - (pose.world[L_HIP] + pose.world[R_HIP]) / 2)
    torso_px = max(abs(scale) * float(torso), 1e-6)
    return scale, misfit / torso_px


def pose_problem(pose: Pose, hands: Sequence[Hand], max_misfit: float = 0.2) -> str | None:
    """Why `pose` cannot be trusted, or None when it is plausible.

    Checks, each against a failure seen on the real demos (head out of view):
    - upright: the shoulders above the hips in the image (the detector, taking a shirt for a
      face, returns skeletons upside down);
    - its image skeleton agrees with its 3D one (`image_scale`; within `max_misfit` of the
      torso's length): the landmark model, lost, draws a small skeleton inside the torso;
    - its size against the hands': pixels per metre times a palm's length must not be much
      less than the largest hand's palm in pixels (a hand seen end-on looks smaller, never
      larger), so a body too small for its hands is refused. This holds for a body seen
      from the side too, whose shoulders are close together in the image;
    - a wrist on a hand: one of its wrists within two palm lengths of a detected hand's wrist,
      so the arms are where the hands are.
    - shoulders apart (`MIN_SHOULDERS_M`) in its metric skeleton: a lost model squeezes it;
    - the arm (or arms) whose wrist is on a hand has its elbow where an elbow can be
      (`misplaced_elbows`).
    Without a detected hand there is nothing to measure the pose against, and it is refused.
    """
    if not hands:
        return "no hand in view to check the pose against"
    palm = max(h.size_px for h in hands)
    up = ((pose.image[L_SHOULDER] + pose.image[R_SHOULDER]) / 2
          - (pose.image[L_HIP] + pose.image[R_HIP]) / 2)
    torso = float(np.linalg.norm(up))
    if torso == 0 or -up[1] / torso < 0.5:  # image y points down: up[1] < 0 when upright
        return "the pose found is not upright (its hips are not below its shoulders)"
    scale, misfit = image_scale(pose)
    if misfit > max_misfit:
        return (f"the pose found does not hold together (its image and 3D skeletons differ by "
                f"{misfit:.2f} torso lengths): the pose model lost the body, which happens "
                "when the head is out of view")
    shoulders = float(np.linalg.norm(pose.world[L_SHOULDER] - pose.world[R_SHOULDER]))
    if shoulders < MIN_SHOULDERS_M:
        return (f"the pose found is squeezed (its shoulders {shoulders:.2f} m apart): the pose "
                "model lost the body, which happens when the head is out of view")
    if scale * PALM_M < 0.7 * palm:
        return (
            f"the pose found is too small for the hands (a palm would be "
            f"{scale * PALM_M:.0f} px, the largest hand's is {palm:.0f} px): the pose "
            "model lost the body, which happens when the head is out of view"
        )
    on_hand = {side: min(float(np.linalg.norm(pose.image[w] - h.image[0])) / h.size_px
                         for h in hands) <= 2.0
               for side, w in (("left", L_WRIST), ("right", R_WRIST))}
    if not any(on_hand.values()):
        return "neither wrist of the pose found is on a detected hand"
    misplaced = misplaced_elbows(pose)
    if all(side in misplaced for side, on in on_hand.items() if on):
        return next(why for side, why in misplaced.items() if on_hand[side])
    return None


def wrist_confirmed(pose: Pose, hand: Hand, max_palms: float = 1.0,
                    max_angle_deg: float = 45.0) -> bool:
    """Whether the pose's wrist on `hand.side` lies on the hand and its forearm points into it."""
    elbow = pose.image[R_ELBOW if hand.side == "right" else L_ELBOW]
    wrist = pose.wrist_px(hand.side)
    if np.linalg.norm(wrist - hand.image[0]) > max_palms * hand.size_px:
        return False
    fore, palm_dir = wrist - elbow, hand.image[9] - hand.image[0]
    denom = np.linalg.norm(fore) * np.linalg.norm(palm_dir)
    if denom == 0:
        return False
    return float(np.degrees(np.arccos(np.clip(fore @ palm_dir / denom, -1, 1)))) <= max_angle_deg


def oriented(pose: Pose, hands: Sequence[Hand]) -> Pose:
    """`pose` with its sides agreeing with the hands' labels (unmirrored when they disagree)."""
    return pose.unmirrored() if pose.mirrored_against(hands) else pose


def oriented_to(pose: Pose, hand: Hand, side: str, max_palms: float = 3.0) -> Pose | None:
    """`pose` with its `side` wrist on `hand` (the operation's manipulating hand), or None when
    neither wrist is within `max_palms` palm lengths of it.

    Why not the hands' labels (`oriented`): MediaPipe Hands labels a hand seen from the back or
    at an angle the wrong side at times (place frame 58: the right hand labelled left, so the
    arm in the pocket was reported as the moving one). The operation's side is decided over the
    whole operation from several cues (`laterality`), and the pose's arm that ends at that
    hand is that side's arm.
    """
    nearer, dist = pose.side_of_pixel(hand.image[0])
    if dist > max_palms * hand.size_px:
        return None
    return pose if nearer == side else pose.unmirrored()
