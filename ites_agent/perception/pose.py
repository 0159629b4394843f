"""The demonstrator's body pose: MediaPipe Pose (legacy `mp.solutions.pose`, complexity 1).

Only complexity 1 ships with the wheel (0 and 2 try to download their models and fail
offline), so that is what runs. A `Pose` holds the 33 landmarks in pixels with their
visibility, and MediaPipe's metric world landmarks (metres, origin between the hips, axes
aligned with the camera: x right, y down, z away from the camera).

Why seeded tracking: MediaPipe's pose detector finds people by their face. The demonstrations
are framed on the hands and table, so the head is usually cut off and the detector fails on
most frames even though the torso and arms are in full view (on the real demos it finds a
person in about 1 frame in 5). The landmark model itself does not need a face: in tracking
mode it starts from the region of the previous frame's pose. So when detection fails on a frame,
a frame of the same video where it succeeded (a seed; the demonstrator stands in one place) is
fed to a tracking graph first, then the wanted frame; the landmark model then refines the
pose on the wanted frame from the seed's region, and reports whether a person is there. Seeds
are frames of a fixed grid near the wanted frame (so a frame's pose does not depend on which
frames were asked for before), and the detector's answers on them are remembered per video.

Why a pose can come out mirrored: without the face the model cannot always tell front from
back, and then it swaps the body's sides. `Pose.mirrored_against(hands)`
checks the pose's wrists against the hands' own side labels and `Pose.unmirrored()` corrects
it; Labanotation relies on this.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ites_agent.config import get_settings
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
    tracked: bool = False
    """True when found by tracking from a seed frame rather than by the detector."""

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

        Each hand votes (weighted by its label's score) for the pose wrist nearest its palm,
        when that wrist is within `max_px` (default: 2 hand sizes).
        """
        votes = 0.0
        for hand in hands:
            side, dist = self.side_of_pixel(hand.palm)
            limit = max_px if max_px is not None else 2.0 * hand.size_px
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


def _to_pose(result, w: int, h: int, tracked: bool) -> Pose | None:
    if not result.pose_landmarks or not result.pose_world_landmarks:
        return None
    lm = result.pose_landmarks.landmark
    image = np.array([[p.x * w, p.y * h] for p in lm], dtype=float)
    vis = np.array([p.visibility for p in lm], dtype=float)
    world = np.array([[p.x, p.y, p.z] for p in result.pose_world_landmarks.landmark], dtype=float)
    return Pose(image=image, visibility=vis, world=world, tracked=tracked)


class MediaPipePose:
    """MediaPipe Pose: a static graph (detector on every image) and a tracking graph."""

    name = "mediapipe-pose"

    def __init__(self, model_complexity: int = 1, min_confidence: float = 0.5) -> None:
        quiet_mediapipe()
        import mediapipe as mp  # deferred: MediaPipe is heavy to import; only the detectors need it

        self._static = mp.solutions.pose.Pose(
            static_image_mode=True, model_complexity=model_complexity,
            min_detection_confidence=min_confidence,
        )
        # smoothing off: a tracked frame must not be blended with the seed it started from
        self._tracking = mp.solutions.pose.Pose(
            static_image_mode=False, model_complexity=model_complexity, smooth_landmarks=False,
            min_detection_confidence=min_confidence, min_tracking_confidence=min_confidence,
        )
        self._lock = threading.Lock()

    def detect(self, rgb: np.ndarray) -> Pose | None:
        """The pose found by the detector, or None."""
        h, w = rgb.shape[:2]
        with self._lock:
            result = self._static.process(np.ascontiguousarray(rgb))
        return _to_pose(result, w, h, tracked=False)

    def track(self, seed_rgb: np.ndarray, rgb: np.ndarray) -> Pose | None:
        """The pose in `rgb`, tracked from the region of the pose found in `seed_rgb`.

        The tracking graph is reset first: otherwise it starts from whatever its previous call
        tracked (another segment, another recording, another thread's), and a recording's
        poses would depend on what the process did before (a batch worker's earlier jobs).
        """
        h, w = rgb.shape[:2]
        with self._lock:
            self._tracking.reset()
            seeded = self._tracking.process(np.ascontiguousarray(seed_rgb))
            if not seeded.pose_landmarks:
                return None
            result = self._tracking.process(np.ascontiguousarray(rgb))
        return _to_pose(result, w, h, tracked=True)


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

    def track(self, seed_rgb: np.ndarray, rgb: np.ndarray) -> Pose | None:
        """See `MediaPipePose.track`."""
        with self.pool.lend() as graph:
            return graph.track(seed_rgb, rgb)


_default: PooledPose | None = None
_default_lock = threading.Lock()


POSE_GRAPHS = 1
"""Graph pairs of the process's MediaPipe Pose. One: a pair (detector and tracker) holds about
240 MB resident, and the pose is asked for at two frames per segment end only, so a second
pair bought little time for a large part of the 2 GB an encoding may use (the hands, asked
for along every path, keep one graph per core)."""


def default_pose_estimator() -> PooledPose:
    """The process's MediaPipe Pose (graphs loaded on first use; `POSE_GRAPHS` of them)."""
    global _default
    with _default_lock:
        if _default is None:
            _default = PooledPose(get_settings().perception.pose_model_complexity,
                                  size=POSE_GRAPHS)
        return _default


class SeedBank:
    """What the pose detector found on frames of each video (the most recent videos only).

    A cache, never an input: the detector's answer on a frame depends on that frame alone, so
    remembering it changes no result, only the time. Per video it holds the detector's pose (or
    None) on each frame tried, and the RGB of the most recent frames where a person was found
    (`max_seeds`; a seed that fell out is read again from the video).
    """

    def __init__(self, max_videos: int = 4, max_seeds: int = 32) -> None:
        self._found: OrderedDict[str, dict[int, Pose | None]] = OrderedDict()
        self._rgb: dict[str, OrderedDict[int, np.ndarray]] = {}
        self.max_videos, self.max_seeds = max_videos, max_seeds
        self._lock = threading.Lock()

    @staticmethod
    def key(video: str | Path) -> str:
        """A video's identity: its path, size and modification time (a re-recording differs)."""
        p = Path(video)
        try:
            st = p.stat()
            return f"{p.resolve()}:{st.st_size}:{st.st_mtime_ns}"
        except OSError:
            return str(p)

    def lookup(self, key: str, index: int) -> tuple[bool, Pose | None, np.ndarray | None]:
        """Frame `index` of the video `key` (`SeedBank.key`): whether the detector has been
        run on it, its pose (None: no person, or not tried) and its RGB if still held."""
        with self._lock:
            found = self._found.get(key, {})
            return (int(index) in found, found.get(int(index)),
                    self._rgb.get(key, {}).get(int(index)))

    def record(self, k: str, index: int, rgb: np.ndarray | None, pose: Pose | None) -> None:
        """Remember the detector's answer on frame `index` of the video `k` (`SeedBank.key`;
        its RGB is kept when `pose` is)."""
        with self._lock:
            self._found.setdefault(k, {})[int(index)] = pose
            self._found.move_to_end(k)
            if pose is not None and rgb is not None:
                held = self._rgb.setdefault(k, OrderedDict())
                held[int(index)] = rgb
                held.move_to_end(int(index))
                while len(held) > self.max_seeds:
                    held.popitem(last=False)
            while len(self._found) > self.max_videos:
                gone, _ = self._found.popitem(last=False)
                self._rgb.pop(gone, None)


SEEDS = SeedBank()


def seed_grid(index: int, window: int, step: int, n_frames: int | None = None) -> list[int]:
    """The frames tried as seeds for frame `index`, nearest first: every `step`-th frame of the
    video within `window` frames, the frame itself left out.

    Why a fixed grid: the seeds of a frame must not depend on which frames were asked for
    before or alongside it (segments are analysed on several threads and ahead of time), or one
    recording gives different poses from run to run; on a grid shared by all frames the
    detector's answers are also reused between neighbouring frames.
    """
    lo = max(0, index - window)
    hi = index + window if n_frames is None else min(index + window, n_frames - 1)
    grid = [g for g in range(lo + (-lo) % step, hi + 1, step) if g != index]
    return sorted(grid, key=lambda g: (abs(g - index), g))


def estimate_poses(
    frames: Mapping[int, np.ndarray],
    video: str | Path | None = None,
    estimator: MediaPipePose | None = None,
    load_frames: Callable[[list[int]], dict[int, np.ndarray]] | None = None,
    n_frames: int | None = None,
    seed_attempts: int | None = None,
    accept: Callable[[int, Pose], bool] | None = None,
    seed_step: int = 10,
    seed_window: int = 300,
    tries_per_frame: int = 4,
) -> dict[int, Pose | None]:
    """The pose in each of `frames` (index -> RGB): detected, else tracked from a seed frame.

    Each frame's answer depends on that frame and its video alone, never on the other frames
    asked for or on what the process did before. `accept(index, pose)` (optional) is the
    caller's plausibility check: a pose it refuses counts as not found. A frame whose detection
    fails is tracked from seeds: frames of the video's seed grid (`seed_grid`: every
    `seed_step`-th frame within `seed_window`, spaced so that about `seed_attempts` frames
    span the window) where the detector finds a person, read through `load_frames`; the
    nearest `tries_per_frame` of them are tried, those whose pose `accept` passes first.
    """
    est = estimator or default_pose_estimator()
    ok = accept or (lambda _i, _p: True)
    if seed_attempts is None:
        seed_attempts = get_settings().perception.pose_seed_attempts
    out: dict[int, Pose | None] = {}
    key = SEEDS.key(video) if video is not None else None  # once: it stats the file
    for i, rgb in sorted(frames.items()):
        pose = est.detect(rgb)
        out[i] = pose if pose is not None and ok(i, pose) else None
        if key is not None:
            SEEDS.record(key, i, rgb, pose)
    failed = [i for i, p in out.items() if p is None]
    if not failed or key is None or load_frames is None or seed_attempts <= 0:
        return out
    # spaced so that the window holds about `seed_attempts` grid frames
    step = seed_step * max(1, -(-2 * seed_window // (seed_step * seed_attempts)))
    for i in failed:
        seeds: list[tuple[int, np.ndarray, Pose]] = []
        for g in seed_grid(i, seed_window, step, n_frames):
            if len(seeds) >= tries_per_frame:
                break
            tried, seed_pose, rgb = SEEDS.lookup(key, g)
            if tried and seed_pose is None:
                continue
            if rgb is None:
                rgb = load_frames([g]).get(g)
                if rgb is None:
                    SEEDS.record(key, g, None, None)
                    continue
                if seed_pose is None:
                    seed_pose = est.detect(rgb)
                SEEDS.record(key, g, rgb, seed_pose)
            if seed_pose is not None:
                seeds.append((g, rgb, seed_pose))
        seeds.sort(key=lambda s: (not ok(s[0], s[2]), abs(s[0] - i), s[0]))
        for _g, seed_rgb, _p in seeds:
            pose = est.track(seed_rgb, frames[i])
            if pose is not None and ok(i, pose):
                out[i] = pose
                break
    return out


def pose_problem(pose: Pose, hands: Sequence[Hand]) -> str | None:
    """Why `pose` cannot be trusted, or None when it is plausible.

    The check is the body's scale against the hands': a person's shoulders are about four
    palm lengths (wrist to middle knuckle) apart and the torso about five long. When the head is
    out of view, MediaPipe's model often returns a small skeleton drawn inside the torso, with
    shoulders two palm lengths apart; such poses give wrong arm directions, so they are refused.
    Without a detected hand there is nothing to measure the pose against, and it is refused too.
    """
    if not hands:
        return "no hand in view to check the pose against"
    palm = max(h.size_px for h in hands)
    shoulders = float(np.linalg.norm(pose.image[L_SHOULDER] - pose.image[R_SHOULDER]))
    torso = float(np.linalg.norm(
        (pose.image[L_SHOULDER] + pose.image[R_SHOULDER]) / 2
        - (pose.image[L_HIP] + pose.image[R_HIP]) / 2
    ))
    if shoulders < 2.8 * palm or torso < 3.8 * palm:
        return (
            f"the pose found is too small for the hands (shoulders {shoulders / palm:.1f} and "
            f"torso {torso / palm:.1f} palm lengths; a person's are about 4 and 5): the pose "
            "model lost the body, which happens when the head is out of view"
        )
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
