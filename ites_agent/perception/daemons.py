"""Skill-parameter daemons: everything a task's parameters need, extracted from its segment.

`extract_skill_parameters(ctx)` returns, for the segment's task, every skill parameter of the
task catalogue (`taskmodel.TASKS[label].parameters`) as a `ParamValue`: a value, or null with
a `reason` that says why (no hand in a frame, no depth, no person...). It never raises for
what the video does or does not show; a missing or unreadable video raises `MediaError`.

What runs, and on which frames (one `SegmentPerception` cache per segment, so a frame is
decoded once and MediaPipe runs once per frame whatever the parameters asking):
- start/end position and Labanotation: the segment's first and last frames (or the nearest
  frames inside it where the hand / a plausible pose is found; the ends are stops, so the
  hand is where it was);
- trajectories and directions: every `perception.trajectory_step`-th frame;
- GRASP's object: the last frame and a later frame where the hand has left the object's place.

Positions (and so trajectories, directions, hinge and slide geometry) are in one coordinate
system per segment, named in `coordinate_system`:
- with depth: the palm's back-projected depth in the camera frame, or in the marker's world
  frame (`world`) when `ctx.world` is set;
- without depth, `perception.positions_without_depth`: `hand_model` (default) places
  MediaPipe's metric hand model in the camera frame through the intrinsics (an average-sized
  hand, so distances from the camera are only roughly right), then in the world frame if there
  is one; `body` takes MediaPipe Pose's metric world landmarks (origin between the hips, axes
  along the camera's), which needs the pose, often lost when the head is out of view.
Labanotation is always in the body's own frame (`body`).

Why `hand_model` is the default without depth: on the real demonstrations the demonstrator's
head is out of view and MediaPipe Pose finds no plausible body in most frames, so `body`
positions were mostly null, while the hands are found in nearly every frame (see
`benchmarks/skills.py`).

Directions are unit vectors; distances metres; angles degrees. The hinge axis is signed so the
rotation angle is positive (right-hand rule), i.e. the robot turns by +angle about the axis.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ites_agent.catalogue import GRASP, MOVE, TASKS
from ites_agent.config import PerceptionSettings
from ites_agent.errors import TaskModelError
from ites_agent.media import bgr_to_rgb, read_frames
from ites_agent.perception import geometry as G
from ites_agent.perception.geometry import Intrinsics, WorldFrame, find_world_frame
from ites_agent.perception.grasp import classify_grasp
from ites_agent.perception.hands import (
    NOMINAL_BONES_M,
    PALM,
    Hand,
    HandDetector,
    PooledHands,
    bone_total,
    default_hand_detector,
    detect_zoomed,
)
from ites_agent.perception.laban import (
    CAMERA_UP,
    ELBOW_VISIBILITY,
    body_axes,
    estimated_segments,
    laban_from_pose,
)
from ites_agent.perception.laterality import (
    decide,
    determine_laterality,
    holder_at_grasp,
    laterality_frames,
    travel_by_side,
    vote_side,
)
from ites_agent.perception.objects import (
    contact_region,
    hand_mask,
    locate_object,
    object_position,
    support_normal,
)
from ites_agent.perception.params import ParamValue
from ites_agent.perception.pose import (
    default_pose_estimator,
    estimate_poses,
    misplaced_elbows,
    oriented,
    oriented_to,
    pose_problem,
    wrist_confirmed,
)

__all__ = [
    "EXTRACTIONS", "Extraction", "Findings", "ParamValue", "SegmentContext", "SegmentPerception",
    "extract_skill_parameters",
    "extract_with", "determine_laterality", "find_hands", "find_world_frame",
    "laterality_frames", "prefetch_findings", "task_parameter_names", "wanted_frames",
]


@dataclass
class SegmentContext:
    """What a daemon knows about one segment."""

    video: Path
    task: str
    start_frame: int
    end_frame: int
    fps: float
    frame_size: tuple[int, int]
    """(width, height) of the video's frames."""
    text: str = ""
    object_name: str | None = None
    object_attribute: str | None = None
    laterality: str | None = None
    """The operation's manipulating hand (`determine_laterality`), if already known."""
    depth: np.ndarray | None = None
    """Frames x H x W depth in millimetres aligned with the video, or None."""
    intrinsics: Intrinsics | None = None
    """The colour camera's intrinsics at any resolution (scaled to `frame_size` here)."""
    world: WorldFrame | None = None
    motion: np.ndarray | None = None
    """The video's motion signal, one value per frame (`motion.motion_signal` with
    compensation, percent of brightness; value i: the change from frame i-1 to frame i), or
    None. With it the hand is not looked for in path frames where the picture is still
    (`still_path_frames`)."""


STILL_LEVEL = 0.015
"""Motion (percent of brightness per frame) below which the picture, and so the hand, counts as
still between two path frames. On the demos the still stretches read 0.003-0.010 and a
moving hand 0.05-0.3 (their 10th-90th percentiles: 0.0035-0.16); 0.015 is the 60th
percentile of shelf's frames, below every moving stretch."""
MAX_STILL_GAP_S = 1.0
"""Longest stretch of path frames interpolated over a still picture: a frame is looked at
after this long, so a hand creeping below `STILL_LEVEL` is still followed."""


def still_path_frames(frames: list[int], motion: np.ndarray | None, fps: float,
                      level: float = STILL_LEVEL, max_gap_s: float = MAX_STILL_GAP_S,
                      ) -> set[int]:
    """The frames of `frames` (sorted path frames) whose hand need not be looked for: the
    picture is still (`motion` below `level`) from the path frame before to the path frame
    after, so the hand's position there is the line between the nearest frames looked at.

    Why: a stop-and-go demonstration is still for about half its frames (the pauses where the
    instruction is spoken), and the hand detector on path frames is the largest part of an
    encoding's perception. The first and last frames are always looked at, and no more than
    `max_gap_s` passes between two frames looked at. Depends on the signal alone, so the
    prefetch and stage 2 skip the same frames."""
    if motion is None or len(frames) < 3:
        return set()
    sig = np.asarray(motion, dtype=float)
    gap = max(1, int(round(max_gap_s * fps)))
    skipped: set[int] = set()
    last_looked = frames[0]
    for k in range(1, len(frames) - 1):
        a, f, b = frames[k - 1], frames[k], frames[k + 1]
        window = sig[a + 1:b + 1]
        still = len(window) == b - a and float(window.max(initial=0.0)) < level
        if still and b - last_looked <= gap:
            skipped.add(f)
        else:
            last_looked = f
    return skipped


def task_parameter_names(task: str) -> list[str]:
    """The skill parameters of `task`, in the catalogue's order."""
    if task not in TASKS:
        raise TaskModelError(f"unknown task {task!r}")
    return list(TASKS[task].parameters)


def _frames_text(frames: Iterable[int]) -> str:
    f = sorted(set(frames))
    if not f:
        return "no frames"
    return f"frame {f[0]}" if len(f) == 1 else f"frames {f[0]}-{f[-1]}"


def _vec(v: np.ndarray | None) -> list[float] | None:
    return None if v is None else [round(float(x), 4) for x in v]


@dataclass
class Position:
    """The manipulating hand's position in one frame (or why there is none)."""

    frame: int
    xyz: np.ndarray | None
    reason: str | None = None
    hand: Hand | None = None


@dataclass
class Trajectory:
    """The hand's cleaned path: kept frames and points, and what was looked at or dropped."""

    frames: list[int]
    points: np.ndarray
    coordinate_system: str
    looked: list[int] = field(default_factory=list)
    rejected: list[int] = field(default_factory=list)
    first_problem: str | None = None
    interpolated: list[int] = field(default_factory=list)
    """Kept frames whose point lies on the line between its neighbours looked at, the picture
    being still between them (`still_path_frames`)."""


@dataclass
class Findings:
    """What was found in frames of one video, by frame index, shared by its segments.

    Why: consecutive segments meet at a frame (one's end is the next one's start), and the
    boundary frames are where the hands and the pose are looked for, so a cache per segment
    ran the hand and pose models twice on each of them.
    """

    hands: dict[int, list[Hand]] = field(default_factory=dict)
    poses: dict[int, Any] = field(default_factory=dict)
    pose_problems: dict[int, str] = field(default_factory=dict)
    zoomed: dict[int, list[Hand]] = field(default_factory=dict)
    """Hands in the four enlarged quarters of a frame (`detect_zoomed` with no centre), asked
    for at the segments' boundaries, which consecutive segments share."""
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)
    _finding: dict[tuple[str, int], threading.Event] = field(default_factory=dict, repr=False,
                                                             compare=False)

    def hands_at(self, i: int, find: Callable[[], list[Hand]]) -> list[Hand]:
        """The hands of frame i, found by `find()` once: a thread asking for a frame another
        thread is finding waits for its answer instead of running the detector again (the
        answer is the same, a frame's hands depend on that frame alone)."""
        return self._once("hands", self.hands, i, find)

    def zoomed_at(self, i: int, find: Callable[[], list[Hand]]) -> list[Hand]:
        """`zoomed[i]`, found by `find()` once (as `hands_at`)."""
        return self._once("zoomed", self.zoomed, i, find)

    def _once(self, kind: str, table: dict[int, list[Hand]], i: int,
              find: Callable[[], list[Hand]]) -> list[Hand]:
        while True:
            with self._lock:
                if i in table:
                    return table[i]
                pending = self._finding.get((kind, i))
                if pending is None:
                    pending = self._finding[(kind, i)] = threading.Event()
                    break
            pending.wait()
        try:
            found = find()
            with self._lock:
                table[i] = found
            return found
        finally:
            with self._lock:
                self._finding.pop((kind, i), None)
            pending.set()


class SegmentPerception:
    """The per-segment cache: frames, hands and poses, each computed at most once.

    Hands and poses depend on the frame alone, so they go into `findings`, which the caller may
    share between the segments of one video.
    """

    def __init__(self, ctx: SegmentContext, detector: HandDetector | None = None,
                 pose_estimator=None, findings: Findings | None = None,
                 settings: PerceptionSettings | None = None) -> None:
        self.ctx = ctx
        # the caller's (the pipeline passes the command's); else the built-in defaults
        self.settings = settings or PerceptionSettings()
        self.detector = detector or default_hand_detector(self.settings)
        self._pose_estimator = pose_estimator
        w, h = int(ctx.frame_size[0]), int(ctx.frame_size[1])
        self.size = (w, h)
        self.intr = (ctx.intrinsics or Intrinsics.from_camera()).scaled_to((w, h))
        self.frames: dict[int, np.ndarray] = {}
        found = findings if findings is not None else Findings()
        self._found = found
        self._zoomed: dict[int, list[Hand]] = {}
        """Hands in enlarged crops; per segment, since the crops centre on this segment's hand."""
        self.pose_problems = found.pose_problems
        """Why poses found in a frame were refused (the first reason), for the reasons given."""
        self._poses = found.poses
        self._missing: set[int] = set()
        self.side: str | None = ctx.laterality if ctx.laterality in ("left", "right") else None

    # frames, hands, poses --------------------------------------------------------------------

    def load(self, indices: Iterable[int]) -> None:
        """Decode the frames not yet held, in one sequential pass."""
        want = sorted({int(i) for i in indices if i >= 0} - set(self.frames) - self._missing)
        if not want:
            return
        got = read_frames(self.ctx.video, want)
        self.frames.update(got)
        self._missing |= set(want) - set(got)

    def rgb(self, i: int) -> np.ndarray | None:
        """Frame i in RGB (MediaPipe's order), or None past the end of the video."""
        self.load([i])
        f = self.frames.get(i)
        return None if f is None else bgr_to_rgb(f)

    def hands(self, i: int) -> list[Hand]:
        """Hands the detector finds in the whole of frame i."""
        def find() -> list[Hand]:
            rgb = self.rgb(i)
            return self.detector.detect(rgb) if rgb is not None else []

        return self._found.hands_at(i, find)

    def poses(self, indices: Iterable[int]) -> dict[int, Any]:
        """Poses of `indices` (None where no person), estimated together (shared seeds)."""
        todo = [i for i in indices if i not in self._poses]
        self.load(todo)
        todo = [i for i in todo if i in self.frames]
        if todo:
            est = self._pose_estimator or default_pose_estimator()

            def load_more(idx: list[int]) -> dict[int, np.ndarray]:
                self.load(idx)
                return {i: self.rgb(i) for i in idx if i in self.frames}

            def plausible(i: int, pose) -> bool:
                # no hand in the whole frame: the quarters' (frame-only, shared) answer
                problem = pose_problem(pose, self.hands(i) or self.zoomed_hands(i))
                if problem:
                    self.pose_problems.setdefault(i, problem)
                return problem is None

            found = estimate_poses({i: self.rgb(i) for i in todo}, self.ctx.video, est,
                                   load_frames=load_more, accept=plausible)
            self._poses.update(found)
        return {i: self._poses.get(i) for i in indices}

    def hand_of(self, i: int, side: str | None, near: np.ndarray | None = None) -> Hand | None:
        """The manipulating hand in frame i.

        The hand with the operation's side label; failing that, a lone hand in view when it is
        near where the hand was (`near`): MediaPipe's side label flips on hands seen from the
        back, so a single hand at the right place is taken whatever its label.
        """
        hand = self._pick(self.hands(i), side, near)
        if hand is None:
            hand = self._pick(self.zoomed_hands(i, near), side, near)
        return hand

    @staticmethod
    def _pick(hands: list[Hand], side: str | None, near: np.ndarray | None) -> Hand | None:
        if not hands:
            return None
        if side is None:
            return max(hands, key=lambda h: h.score)
        same = [h for h in hands if h.side == side]
        if same:
            return same[0]
        if len(hands) == 1 and (near is None
                                or np.linalg.norm(hands[0].palm - near) < 2.0 * hands[0].size_px):
            return hands[0]
        return None

    def zoomed_hands(self, i: int, near: np.ndarray | None = None) -> list[Hand]:
        """Hands found in enlarged crops of frame i (when the full frame showed none usable).

        The crops centre on `near`; with no `near` they are the frame's four quarters, which
        depend on the frame alone, so those answers are shared between segments (`Findings`).
        """
        if i not in self._zoomed:
            def find() -> list[Hand]:
                rgb = self.rgb(i)
                return detect_zoomed(self.detector, rgb, near) if rgb is not None else []

            self._zoomed[i] = find() if near is not None else self._found.zoomed_at(i, find)
        return self._zoomed[i]

    # positions ---------------------------------------------------------------------------------

    @property
    def coordinate_system(self) -> str:
        """The frame positions are given in for this segment (see the module docstring)."""
        if self.ctx.depth is not None or self.settings.positions_without_depth == "hand_model":
            return "world" if self.ctx.world is not None else "camera"
        return "body"

    def _depth_frame(self, i: int) -> np.ndarray | None:
        depth = self.ctx.depth
        if depth is None or i >= len(depth):
            return None
        d = np.asarray(depth[i])
        if d.shape[:2] != (self.size[1], self.size[0]):
            import cv2  # deferred: OpenCV loads only when depth needs resizing

            d = cv2.resize(d, self.size, interpolation=cv2.INTER_NEAREST)
        return d

    def position(self, i: int, near: np.ndarray | None = None) -> Position:
        """The manipulating hand's palm in frame i, in `coordinate_system`."""
        if self.rgb(i) is None:
            return Position(i, None, f"frame {i} is beyond the end of the video")
        hand = self.hand_of(i, self.side, near)
        if hand is None:
            which = f"{self.side} hand" if self.side else "hand"
            return Position(i, None, f"no {which} found in frame {i}")
        if self.ctx.depth is not None:
            d = self._depth_frame(i)
            if d is None:
                return Position(i, None, f"no depth for frame {i}", hand)
            z = G.depth_at(d, hand.image[list(PALM)])
            if z is None:
                return Position(i, None, f"no valid depth at the hand in frame {i}", hand)
            xyz = self.intr.back_project(hand.palm[None], z)[0]
        elif self.settings.positions_without_depth == "hand_model":
            model = hand.world - hand.world.mean(axis=0)
            size = bone_total(model)
            if size < 0.5 * NOMINAL_BONES_M:
                return Position(i, None, f"frame {i}: MediaPipe's 3D hand model is flattened "
                                         f"({size:.2f} m of bones, typically "
                                         f"{NOMINAL_BONES_M:.2f})", hand)
            # every hand at the model's typical size: MediaPipe's own scale varies from frame
            # to frame, and the distance from the camera scales with it
            model = model * (NOMINAL_BONES_M / size)
            t = G.hand_translation_from_model(model, hand.image, self.intr)
            xyz = t + model[list(PALM)].mean(axis=0)
        else:
            return self._body_position(i, hand)
        if self.ctx.world is not None:
            xyz = self.ctx.world.to_world(xyz)
        return Position(i, xyz, None, hand)

    def _body_position(self, i: int, hand: Hand) -> Position:
        pose = self.poses([i])[i]
        if pose is None:
            why = self.pose_problems.get(i, "no person found")
            return Position(i, None, f"frame {i}: {why} (body coordinates need the pose)", hand)
        hands = self.hands(i)
        problem = pose_problem(pose, hands)
        if problem:
            return Position(i, None, f"frame {i}: {problem}", hand)
        pose = oriented(pose, hands)
        if not wrist_confirmed(pose, hand):
            return Position(i, None, f"frame {i}: the pose's {hand.side} wrist is not on the "
                                     "detected hand", hand)
        return Position(i, pose.palm_world(hand.side), None, hand)

    def boundary_frames(self, at: str) -> list[int]:
        """The first (or last) frame and the nearby ones inside the segment, nearest first."""
        n = max(0, self.settings.boundary_search_frames)
        s, e = self.ctx.start_frame, self.ctx.end_frame
        offs = [0] + [k for k in range(2, n + 1, 2)]
        if at == "start":
            return [f for f in (s + k for k in offs) if f <= e]
        return [f for f in (e - k for k in offs) if f >= s]

    def boundary_position(self, at: str) -> Position:
        """The hand's position at the segment's start (or end), or why there is none."""
        first: Position | None = None
        for f in self.boundary_frames(at):
            p = self.position(f)
            if p.xyz is not None:
                return p
            first = first or p
        assert first is not None
        frames = self.boundary_frames(at)
        if len(frames) > 1 and first.reason and first.reason.startswith("no "):
            first.reason = first.reason.replace(f"frame {frames[0]}", _frames_text(frames))
        return first

    def trajectory_frames(self) -> list[int]:
        """Every `trajectory_step`-th frame, or every `fit_step`-th for fitted paths."""
        s, e = self.ctx.start_frame, self.ctx.end_frame
        fitted = _fitted(self.ctx.task)
        step = max(1, self.settings.fit_step if fitted else self.settings.trajectory_step)
        frames = list(range(s, e + 1, step))
        if frames[-1] != e:
            frames.append(e)
        return frames

    def path_frames(self) -> list[int]:
        """The trajectory frames the hand is looked for in: `trajectory_frames` without those
        where the picture is still (`still_path_frames`; all of them without a motion signal
        or in body coordinates, where each point needs its own pose)."""
        frames = self.trajectory_frames()
        still = self._still(frames)
        return [f for f in frames if f not in still]

    def _still(self, frames: list[int]) -> set[int]:
        if self.coordinate_system == "body":
            return set()
        return still_path_frames(frames, self.ctx.motion, self.ctx.fps)

    def trajectory(self) -> Trajectory:
        """The manipulating hand's path over the segment: outliers rejected, then smoothed.

        A frame where the picture is still (`still_path_frames`) gets the point on the line
        between the nearest frames looked at on either side, once their outliers are rejected
        (a line's points would make the rest look noisy); when a neighbour looked at has no
        hand, the frame is looked at after all. Then the whole path is smoothed."""
        frames = self.trajectory_frames()
        still = self._still(frames)
        if self.coordinate_system == "body":
            self.poses(frames)
        found: dict[int, Position] = {}
        near = None
        for k, f in enumerate(frames):
            if f in still:
                before = next(frames[j] for j in range(k - 1, -1, -1) if frames[j] not in still)
                after = next(frames[j] for j in range(k + 1, len(frames))
                             if frames[j] not in still)
                if all(self._has_position(g, found) for g in (before, after)):
                    continue
                still.discard(f)  # a neighbour without the hand: this frame is looked at
            p = found.get(f) or self.position(f, near)
            found[f] = p
            if p.hand is not None:
                near = p.hand.palm
        problem = next((found[f].reason for f in frames if f in found
                        and found[f].xyz is None), None)
        looked = [f for f in frames if f in found and found[f].xyz is not None]
        cs = self.coordinate_system
        if len(looked) < 2:
            return Trajectory(looked, np.zeros((0, 3)), cs, frames, [], problem)
        pts = np.array([found[f].xyz for f in looked])
        keep = G.reject_outliers(pts, window=self.settings.smoothing_window,
                                 threshold=self.settings.outlier_threshold)
        dropped = [f for f, k in zip(looked, keep) if not k]
        kept = {f: pts[j] for j, f in enumerate(looked) if keep[j]}
        path: dict[int, np.ndarray] = dict(kept)
        interpolated: list[int] = []
        order = sorted(kept)
        for f in sorted(still):
            after = next((g for g in order if g > f), None)
            before = next((g for g in reversed(order) if g < f), None)
            if before is None or after is None:
                continue
            t = (f - before) / (after - before)
            path[f] = (1.0 - t) * kept[before] + t * kept[after]
            interpolated.append(f)
        kf = sorted(path)
        sm = G.smooth_path(np.array([path[f] for f in kf]), self.settings.smoothing_window)
        return Trajectory(kf, sm, cs, frames, dropped, problem, interpolated)

    def _has_position(self, f: int, found: dict[int, Position]) -> bool:
        """Whether path frame f, looked at in order before, or now (a frame after the still
        ones), has the hand's position; `found` is filled with what is looked at."""
        if f not in found:
            near = next((found[g].hand.palm for g in sorted(found, reverse=True)
                         if g < f and found[g].hand is not None), None)
            found[f] = self.position(f, near)
        return found[f].xyz is not None

    # laterality within the segment -------------------------------------------------------------

    def decide_side(self) -> ParamValue:
        """The manipulating hand when the operation's laterality was not given."""
        if self.side is not None:
            return ParamValue(self.side)
        frames = self.trajectory_frames()
        self.load(frames)
        seen = [self.hands(f) for f in frames]
        votes = []
        end = self.ctx.end_frame
        if self.ctx.task == GRASP and end in self.frames:
            holder, _ = holder_at_grasp(self.hands(end), self.frames[end], None, None, None)
            if holder is not None:
                still = [self.hands(f) for f in self.boundary_frames("end")[1:]]
                votes.append(vote_side(holder, still))
        # a lone hand in view is the manipulating one (as in `determine_laterality`)
        lone = {"left": 0.0, "right": 0.0}
        for hs in seen:
            if len(hs) == 1:
                lone[hs[0].side] += hs[0].score
        votes.append(lone)
        d = decide(votes, travel_by_side(seen, self.size[0]))
        if d.side is None:
            return ParamValue(None, reason=f"no hand found in {_frames_text(frames)}")
        self.side = d.side
        return ParamValue(d.side, reason=d.reason, extra=d.extra())


# ---------------------------------------------------------------------------------------------
# parameter extraction


def _laban(sp: SegmentPerception, at: str) -> ParamValue:
    # two frames at most: a pose lost at a stop stays lost a few frames on, and each failed
    # frame costs a detection and a region search (`pose.search_regions`)
    frames = sp.boundary_frames(at)[:2]
    first_problem = None
    for f in frames:
        pose = sp.poses([f])[f]
        if pose is None:
            why = sp.pose_problems.get(f)
            first_problem = first_problem or (
                f"frame {f}: {why}" if why else
                f"no person found in frame {f} (MediaPipe Pose finds people by their face; "
                "the head is out of view or hidden)")
            continue
        hands = sp.hands(f) or sp.zoomed_hands(f)  # as the poses were checked against
        problem = pose_problem(pose, hands)
        if problem:
            first_problem = first_problem or f"frame {f}: {problem}"
            continue
        pose = _laban_oriented(sp, pose, hands)
        value = laban_from_pose(pose, up=_up(sp), forearms="image", upper_arms="image",
                                wrists=_hand_wrists(pose, hands),
                                elbow_visibility=ELBOW_VISIBILITY, frame_size=sp.size)
        misplaced = {seg: why for side, why in misplaced_elbows(pose).items()
                     for seg in (f"{side}_upper", f"{side}_lower") if value[seg]}
        for k in misplaced:  # an elbow that cannot be trusted: both its segments are unknown
            value[k] = None
        if all(v is None for v in value.values()):
            first_problem = first_problem or (
                f"frame {f}: " + (next(iter(misplaced.values())) if misplaced
                                  else "the arms are not visible"))
            continue
        missing = [k for k, v in value.items() if v is None and k not in misplaced]
        notes = [f"not visible in frame {f}: {', '.join(missing)}"] if missing else []
        notes += [f"{k}: {why}" for k, why in misplaced.items()]
        reason = "; ".join(notes) or None
        extra: dict[str, Any] = {"frame": f, "pose": pose.found_by}
        estimated = {k: why for k, why in estimated_segments(
            pose, frame_size=sp.size, elbow_visibility=ELBOW_VISIBILITY).items() if value[k]}
        if estimated:  # the task model says which directions are estimates, and why
            extra["estimated"] = estimated
        return ParamValue(value, reason=reason, coordinate_system="body", extra=extra)
    return ParamValue(None, reason=first_problem, coordinate_system="body")


def _laban_oriented(sp: SegmentPerception, pose, hands: list[Hand]):
    """The pose with its sides named: the arm that ends at the operation's manipulating hand is
    that hand's side (`pose.oriented_to`), when the side is known and that hand is in view;
    else the hands' own side labels decide (`pose.oriented`)."""
    if sp.side is not None:
        hand = sp._pick(hands, sp.side, None)
        if hand is not None:
            named = oriented_to(pose, hand, sp.side)
            if named is not None:
                return named
    return oriented(pose, hands)


def _hand_wrists(pose, hands: list[Hand]) -> dict[str, np.ndarray]:
    """The detected hands' wrist pixels by the pose's side whose wrist is nearer them (within
    two palms, as `pose_problem` asks): the hand model places a wrist more exactly than the pose
    model does without the face."""
    out: dict[str, np.ndarray] = {}
    for hand in hands:
        side, dist = pose.side_of_pixel(hand.image[0])
        if dist <= 2.0 * hand.size_px:
            out[side] = hand.image[0]
    return out


def _up(sp: SegmentPerception) -> np.ndarray:
    """The vertical for Labanotation, in the camera's axes: the table's normal when the
    marker's world frame is known and its z is within 45 degrees of the camera's up (a marker
    lying on the table), else the camera's up (a level camera)."""
    if sp.ctx.world is not None:
        normal = sp.ctx.world.rotation.T @ np.array([0.0, 0.0, 1.0])
        if normal @ CAMERA_UP > np.cos(np.radians(45.0)):
            return normal
    return CAMERA_UP


def _position_param(p: Position, cs: str) -> ParamValue:
    if p.xyz is None:
        return ParamValue(None, reason=p.reason, coordinate_system=cs)
    return ParamValue(_vec(p.xyz), coordinate_system=cs, extra={"frame": p.frame})


def _no_trajectory(traj: Trajectory, cs: str, what: str = "the hand's path") -> ParamValue:
    n = len(traj.looked)
    why = traj.first_problem or "the hand was not found"
    return ParamValue(None, coordinate_system=cs, reason=(
        f"{what} needs the hand in at least 2 of {n} frames ({_frames_text(traj.looked)}); "
        f"found it in {len(traj.frames)}; first problem: {why}"))


def _trajectory_param(traj: Trajectory) -> ParamValue:
    cs = traj.coordinate_system
    if len(traj.points) < 2:
        return _no_trajectory(traj, cs)
    extra: dict[str, Any] = {"frames": traj.frames}
    if traj.rejected:
        extra["rejected_frames"] = traj.rejected
    if traj.interpolated:
        extra["interpolated_frames"] = traj.interpolated
    missing = sorted(set(traj.looked) - set(traj.frames) - set(traj.rejected))
    if missing:
        extra["missing_frames"] = missing
    return ParamValue([_vec(p) for p in traj.points], coordinate_system=cs, extra=extra)


def _direction_param(sp: SegmentPerception, traj: Trajectory, at: str) -> ParamValue:
    cs = traj.coordinate_system
    if len(traj.points) < 2:
        return _no_trajectory(traj, cs, "a direction")
    d = G.direction_near_end(traj.points, at, sp.settings.direction_span_m,
                             sp.settings.min_motion_m)
    if d is None:
        moved = float(np.max(np.linalg.norm(traj.points - traj.points[-1 if at == "end" else 0],
                                            axis=1)))
        return ParamValue(None, coordinate_system=cs, reason=(
            f"the hand barely moved ({moved * 100:.1f} cm) near the segment's {at}"))
    return ParamValue(_vec(d), coordinate_system=cs)


def _down(cs: str) -> np.ndarray:
    return np.array([0.0, 0.0, -1.0]) if cs == "world" else np.array([0.0, 1.0, 0.0])


def _grasp_params(sp: SegmentPerception, traj: Trajectory, out: dict[str, ParamValue]) -> None:
    cs = traj.coordinate_system
    out["approach_direction"] = _direction_param(sp, traj, "end")
    if len(traj.points) >= 2:
        pre = G.point_at_distance_before_end(traj.points, sp.settings.prepre_grasp_distance_m)
        out["prepre_grasp_position"] = ParamValue(_vec(pre), coordinate_system=cs)
    else:
        out["prepre_grasp_position"] = _no_trajectory(traj, cs, "the pre-pre-grasp position")

    # the grasping hand at the end
    hand, frame = None, None
    for f in sp.boundary_frames("end"):
        hand = sp.hand_of(f, sp.side)
        if hand is not None:
            frame = f
            break
    ends = sp.boundary_frames("end")
    if hand is None:
        reason = f"no {sp.side or ''} hand found in {_frames_text(ends)}".replace("  ", " ")
        out["grasp_type"] = ParamValue(None, reason=reason)
        out["target_object_position"] = ParamValue(None, reason=reason, coordinate_system=cs)
        out["object_upright_direction"] = ParamValue(None, reason=reason, coordinate_system=cs)
        return
    est = classify_grasp(hand, sp.ctx.object_name)
    out["grasp_type"] = ParamValue(est.type, extra={**est.extra(), "frame": frame})

    # the object: a later frame where the hand has left its place
    later, later_hands = _frame_after_object_left(sp, hand, frame)
    loc = locate_object(hand, sp.frames[frame],
                        sp.frames.get(later) if later is not None else None, later_hands)
    bbox = [round(v, 1) for v in loc.bbox]
    extra = {"image_bbox": bbox, "image_cue": loc.source, "frame": frame}
    depth = sp._depth_frame(frame)
    if depth is None:
        cx, cy = loc.centre
        out["target_object_position"] = ParamValue(
            None, coordinate_system=cs, extra=extra,
            reason=f"no depth: 3D object position needs depth (object seen at pixel "
                   f"({cx:.0f}, {cy:.0f}))")
    else:
        pos = object_position(loc, depth, sp.intr)
        if pos is None:
            out["target_object_position"] = ParamValue(
                None, coordinate_system=cs, extra=extra,
                reason=f"no valid depth on the object in frame {frame}")
        else:
            if sp.ctx.world is not None:
                pos = sp.ctx.world.to_world(pos)
            out["target_object_position"] = ParamValue(_vec(pos), coordinate_system=cs,
                                                       extra=extra)
    out["object_upright_direction"] = _upright(sp, loc, depth, frame, cs)


def _after_grasp_frames(sp: SegmentPerception, frame: int, step: int = 15,
                        horizon_s: float = 8.0) -> list[int]:
    """Frames after the grasp to look for the object's place left empty."""
    return list(range(frame + step, frame + int(horizon_s * sp.ctx.fps) + 1, step))


def _frame_after_object_left(sp: SegmentPerception, hand: Hand, frame: int,
                             step: int = 15, horizon_s: float = 8.0):
    """The first frame after the grasp in which no hand is near the object's place."""
    x0, y0, x1, y1 = contact_region(hand)
    m = 1.0 * hand.size_px
    box = (x0 - m, y0 - m, x1 + m, y1 + m)
    candidates = _after_grasp_frames(sp, frame, step, horizon_s)
    sp.load(candidates)
    for f in candidates:
        if f not in sp.frames:
            break
        hands = sp.hands(f)
        clear = all(not (h.bbox[2] > box[0] and h.bbox[0] < box[2] and h.bbox[3] > box[1]
                         and h.bbox[1] < box[3]) for h in hands)
        if clear:
            return f, hands
    return None, None


def _upright(sp: SegmentPerception, loc, depth: np.ndarray | None, frame: int,
             cs: str) -> ParamValue:
    if depth is not None:
        n = support_normal(loc, depth, sp.intr)
        if n is None:
            return ParamValue(None, coordinate_system=cs,
                              reason=f"no surface found in the depth around the object (frame "
                                     f"{frame})")
        if sp.ctx.world is not None:
            n = sp.ctx.world.direction_to_world(n)
        return ParamValue(_vec(G.unit(n)), coordinate_system=cs,
                          extra={"from": "supporting surface in the depth"})
    if cs == "world":
        return ParamValue([0.0, 0.0, 1.0], coordinate_system="world",
                          extra={"assumed": "the object stands upright on the marker's plane"})
    if cs == "body":
        pose = sp.poses([frame])[frame]
        if pose is not None and pose_problem(pose, sp.hands(frame)) is None:
            axes = body_axes(pose.world)
            if axes is not None:
                return ParamValue(_vec(axes[2]), coordinate_system="body",
                                  extra={"assumed": "the object stands upright like the person"})
    return ParamValue(None, coordinate_system=cs, reason=(
        "no depth and no marker: the surface the object stands on is unknown"))


def _slide_params(traj: Trajectory, out: dict[str, ParamValue]) -> None:
    cs = traj.coordinate_system
    if len(traj.points) < 3:
        bad = _no_trajectory(traj, cs, "a slide")
        out["slide_direction"], out["slide_distance"] = bad, ParamValue(None, reason=bad.reason)
        return
    fit = G.fit_line(traj.points)
    extra = {"fit_residual_m": round(fit.residual_m, 4), "points": len(traj.points)}
    out["slide_direction"] = ParamValue(_vec(fit.direction), coordinate_system=cs, extra=extra)
    out["slide_distance"] = ParamValue(round(fit.distance_m, 4), extra=extra)


def _hinge_params(traj: Trajectory, out: dict[str, ParamValue]) -> None:
    cs = traj.coordinate_system
    names = ("rotation_axis", "rotation_center_position", "rotation_radius", "rotation_angle")
    if len(traj.points) < 5:
        bad = _no_trajectory(traj, cs, "a hinge fit (5 points)")
        for n in names:
            out[n] = ParamValue(None, reason=bad.reason,
                                coordinate_system=cs if n != "rotation_radius" else None)
        return
    fit = G.fit_circle_3d(traj.points)
    extra = {"fit_residual_m": round(fit.residual_m, 4),
             "plane_rms_m": round(fit.plane_rms_m, 4), "points": len(traj.points)}
    out["rotation_axis"] = ParamValue(_vec(fit.axis), coordinate_system=cs, extra=extra)
    out["rotation_center_position"] = ParamValue(_vec(fit.center), coordinate_system=cs,
                                                 extra=extra)
    out["rotation_radius"] = ParamValue(round(fit.radius_m, 4), extra=extra)
    out["rotation_angle"] = ParamValue(round(fit.angle_deg, 2), extra=extra)


def _surface_normal(sp: SegmentPerception, traj: Trajectory) -> ParamValue:
    """Wiping: the plane the strokes lie in, or the depth surface under them if they are a line."""
    cs = traj.coordinate_system
    if len(traj.points) < 3:
        return _no_trajectory(traj, cs, "the wiped surface")
    plane = G.fit_plane(traj.points)
    s = plane.singular_values
    n, source = None, None
    if s[1] > 0.01 and s[1] > 3.0 * s[2]:
        n, source = plane.normal, "plane of the strokes"
    elif sp.ctx.depth is not None:
        n, source = _depth_surface(sp, traj), "depth under the strokes"
    if n is None:
        return ParamValue(None, coordinate_system=cs, reason=(
            "the strokes follow a line, so their plane is undetermined, and there is no depth "
            "to see the surface"))
    up = -_down(cs)
    if abs(n @ up) > 0.3:
        n = n if n @ up > 0 else -n
    elif cs != "world":
        n = n if n[2] < 0 else -n  # a wall: toward the camera (or the body's front, z<0)
    return ParamValue(_vec(G.unit(n)), coordinate_system=cs,
                      extra={"from": source, "plane_rms_m": round(plane.rms_m, 4)})


def _depth_surface(sp: SegmentPerception, traj: Trajectory) -> np.ndarray | None:
    pts = []
    for f in (sp.ctx.start_frame, sp.ctx.end_frame):
        d = sp._depth_frame(f)
        if d is None:
            continue
        palms = [sp.hand_of(g, sp.side) for g in traj.frames]
        px = np.array([h.palm for h in palms if h is not None])
        if len(px) == 0:
            continue
        h_, w_ = d.shape[:2]
        x0, y0 = np.maximum(px.min(axis=0) - 40, 0).astype(int)
        x1, y1 = np.minimum(px.max(axis=0) + 40, [w_, h_]).astype(int)
        ys, xs = np.mgrid[y0:y1:3, x0:x1:3].reshape(2, -1)
        keep = np.ones(len(xs), bool)
        for hand in sp.hands(f):
            m = hand_mask(hand, (h_, w_))
            keep &= ~m[ys, xs]
        z = d[ys[keep], xs[keep]].astype(float)
        ok = z > 0
        pts.append(sp.intr.back_project(np.column_stack([xs[keep][ok], ys[keep][ok]]),
                                        z[ok] / 1000.0))
    if not pts:
        return None
    plane = G.ransac_plane(np.concatenate(pts), threshold_m=0.01)
    if plane is None:
        return None
    n = plane.normal
    if sp.ctx.world is not None:
        n = sp.ctx.world.direction_to_world(n)
    return n


def hand_rotation(hand: Hand) -> np.ndarray:
    """The hand's orientation (3x3; rows: wrist to middle knuckle, across the knuckles, normal)."""
    w = hand.world
    a = G.unit(w[9] - w[0])
    b = w[5] - w[17]
    b = G.unit(b - (b @ a) * a)
    return np.stack([a, b, np.cross(a, b)])


def _pour_tilt(sp: SegmentPerception, traj: Trajectory) -> ParamValue:
    """Pouring: the largest rotation of the hand away from its orientation at the start."""
    frames = sp.trajectory_frames()
    rots = []
    near = None
    for f in frames:
        h = sp.hand_of(f, sp.side, near)
        if h is not None:
            near = h.palm
            rots.append((f, hand_rotation(h)))
    if len(rots) < 2:
        return ParamValue(None, reason=(
            f"the tilt needs the hand in 2 of {len(frames)} frames; found it in {len(rots)}"))
    ref = rots[0][1]
    angles = [G.rotation_between(ref, r) for _, r in rots]
    # a median of three neighbours keeps one bad landmark frame from setting the maximum
    sm = [float(np.median(angles[max(0, k - 1):k + 2])) for k in range(len(angles))]
    k = int(np.argmax(sm))
    return ParamValue(round(sm[k], 1), extra={"frame": rots[k][0]})


def _cut_direction(traj: Trajectory) -> ParamValue:
    cs = traj.coordinate_system
    if len(traj.points) < 3:
        return _no_trajectory(traj, cs, "the cut direction")
    fit = G.fit_line(traj.points)
    net = traj.points[-1] - traj.points[0]
    extent = float(np.ptp((traj.points - fit.point) @ fit.direction))
    if np.linalg.norm(net) >= 0.3 * max(extent, 1e-9):
        d = G.unit(net)
    else:  # sawing back and forth: the stroke's axis, pointing down
        d = fit.direction if fit.direction @ _down(cs) >= 0 else -fit.direction
    return ParamValue(_vec(d), coordinate_system=cs)


def _grasp(sp: SegmentPerception, traj: Trajectory) -> dict[str, ParamValue]:
    out: dict[str, ParamValue] = {}
    _grasp_params(sp, traj, out)
    return out


def _slide(sp: SegmentPerception, traj: Trajectory) -> dict[str, ParamValue]:
    out: dict[str, ParamValue] = {}
    _slide_params(traj, out)
    return out


def _hinge(sp: SegmentPerception, traj: Trajectory) -> dict[str, ParamValue]:
    out: dict[str, ParamValue] = {}
    _hinge_params(traj, out)
    return out


@dataclass(frozen=True)
class Extraction:
    """How a catalogue parameter's `extraction` is found in a segment.

    `run(sp, trajectory)` returns the value, or for an extraction that finds several parameters
    at once (a grasp, a line or circle fit) a dict of them by parameter name. `fitted`: the
    path is sampled at every `fit_step`-th frame (a fit needs the points); `frames(sp)`: more
    frames to decode with the segment's (a grasp looks past the segment's end).
    """

    run: Callable[[SegmentPerception, Trajectory], ParamValue | dict[str, ParamValue]]
    fitted: bool = False
    frames: Callable[[SegmentPerception], Iterable[int]] | None = None


EXTRACTIONS: dict[str, Extraction] = {
    "trajectory": Extraction(lambda sp, traj: _trajectory_param(traj)),
    "direction_at_start": Extraction(lambda sp, traj: _direction_param(sp, traj, "start")),
    "direction_at_end": Extraction(lambda sp, traj: _direction_param(sp, traj, "end")),
    "grasp": Extraction(_grasp, frames=lambda sp: _after_grasp_frames(sp, sp.ctx.end_frame)),
    "slide": Extraction(_slide, fitted=True),
    "hinge": Extraction(_hinge, fitted=True),
    "surface_normal": Extraction(_surface_normal, fitted=True),
    "pour_tilt": Extraction(_pour_tilt),
    "cut_direction": Extraction(lambda sp, traj: _cut_direction(traj)),
}
"""The extractions the catalogue's parameters may name (`extraction = "..."`)."""


def _fitted(task: str) -> bool:
    """Whether a task's path feeds a fit (line, circle, plane): sampled more densely."""
    return task in TASKS and any(EXTRACTIONS[e].fitted for e in TASKS[task].extractions
                                 if e in EXTRACTIONS)


def extract_skill_parameters(ctx: SegmentContext, detector: HandDetector | None = None,
                             pose_estimator=None, findings: Findings | None = None,
                             settings: PerceptionSettings | None = None,
                             ) -> dict[str, ParamValue]:
    """Every skill parameter of `ctx.task` for the segment (see the module docstring).

    `findings`: hands and poses already found in this video's frames (shared between the
    segments of one demonstration; see `Findings`). `settings`: the command's perception
    settings (the pipeline passes them; None: the built-in ones).
    """
    return extract_with(SegmentPerception(ctx, detector, pose_estimator, findings, settings))


def warm_up(detector: PooledHands) -> threading.Thread:
    """Load MediaPipe and one hands and one pose graph on a background thread, now.

    Why: importing MediaPipe and building its graphs takes seconds of a fresh process; the
    pipeline calls this as stage 1 begins, so they load while the video is segmented (mostly
    native decoding, which leaves the interpreter free) instead of when the prefetch starts.
    A graph answers the same whenever it was built, so this changes no result.
    """

    def run() -> None:
        try:
            with detector.pool.lend():
                pass
            with default_pose_estimator().pool.lend():
                pass
        except Exception:  # noqa: BLE001 - the detectors' first real use reports the error
            return

    thread = threading.Thread(target=run, name="ites-warm-up", daemon=True)
    thread.start()
    return thread


def find_hands(
    video: Path,
    frames: Iterable[int],
    findings: Findings,
    *,
    detector: HandDetector,
    workers: int = 1,
    stop: Callable[[], bool] = lambda: False,
    first: Iterable[Callable[[], object]] = (),
) -> Findings:
    """The hands in `frames` of `video`, into `findings`, found on `workers` threads.

    Why frame by frame on every core: the hand detector is most of an encoding's perception,
    and per segment the work is uneven (a long segment finished alone at the end kept one core
    idle). A frame's hands depend on that frame alone, so the threads' order changes nothing.
    `first`: other work (the poses, on their one graph) the first thread does before it joins
    the frames. `stop()` is checked between frames; an error in a thread is raised here.
    `detector`: the caller's (the command's settings configure it: `pipeline.inputs`).
    """
    det = detector
    todo = iter(sorted({int(f) for f in frames if int(f) >= 0} - set(findings.hands)))
    lock = threading.Lock()
    errors: list[BaseException] = []

    def next_frame() -> int | None:
        with lock:
            return next(todo, None)

    def find(i: int) -> None:
        def detect() -> list[Hand]:
            frame = read_frames(video, [i]).get(i)
            return det.detect(bgr_to_rgb(frame)) if frame is not None else []

        findings.hands_at(i, detect)

    def run(jobs: Iterable[Callable[[], object]]) -> None:
        try:
            for job in jobs:
                if stop():
                    return
                job()
            while not stop() and (i := next_frame()) is not None:
                find(i)
        except BaseException as exc:  # noqa: BLE001 - raised in the caller's thread
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(list(first) if k == 0 else [],),
                                name=f"ites-hands-{k}", daemon=True)
               for k in range(max(1, int(workers)))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]
    return findings


def prefetch_findings(
    video: Path,
    spans: Iterable[tuple[int, int]],
    fps: float,
    frame_size: tuple[int, int],
    intrinsics: Intrinsics | None = None,
    findings: Findings | None = None,
    stop: Callable[[], bool] = lambda: False,
    settings: PerceptionSettings | None = None,
    *,
    detector: HandDetector,
    motion: np.ndarray | None = None,
) -> Findings:
    """Hands and poses at the frames every task of these segments looks at, found ahead.

    Why: what a daemon needs of a segment's frames does not depend on its task: the hand at
    its boundaries and along its path, and the pose at its boundaries (Labanotation). The
    pipeline runs this while the speech is still being transcribed, so the models' time overlaps
    whisper's; stage 2 then finds the answers in `findings`. Poses are asked for exactly as
    `_laban` asks, so the answers are the ones stage 2 would have computed; they run on one
    thread (one pose graph) while the others find the hands (`find_hands`). `stop()` is checked
    between frames. `detector`: the command's (`pipeline.inputs.hand_detector`), the one stage 2
    uses, so the hands found here are its answers; `motion`: the video's motion signal (see
    `SegmentContext.motion`), which stage 2 is given too.
    """
    settings = settings or PerceptionSettings()
    found = findings if findings is not None else Findings()
    frames: list[int] = []
    ends: list[Callable[[], object]] = []
    for start, end in spans:
        ctx = SegmentContext(video=Path(video), task=MOVE, start_frame=int(start),
                             end_frame=int(end), fps=fps, frame_size=frame_size,
                             intrinsics=intrinsics, motion=motion)
        sp = SegmentPerception(ctx, detector, findings=found, settings=settings)
        frames += wanted_frames(sp, searched=False)  # the poses' frames: `_laban` asks itself
        ends.append(functools.partial(_poses_ahead, ctx, found, settings, detector))
    return find_hands(Path(video), frames, found, detector=detector, workers=settings.workers,
                      stop=stop, first=ends)


def _poses_ahead(ctx: SegmentContext, findings: Findings, settings: PerceptionSettings,
                 detector: HandDetector) -> None:
    """The poses `_laban` asks for at both ends of the segment, into `findings`; the frames it
    decoded are dropped on return (a long recording's segments would hold them all)."""
    sp = SegmentPerception(ctx, detector, findings=findings, settings=settings)
    for at in ("start", "end"):
        _laban(sp, at)


def wanted_frames(sp: SegmentPerception, searched: bool = True) -> set[int]:
    """The frames `extract_with` looks at for the segment's task (decoded in one pass).

    `searched=False` leaves out the frames searched only until what is wanted is found (the
    frames next to a segment's first and last, looked at when the hand or the pose is not
    found there; a grasp's frames after the object was taken; the still path frames, looked
    at only when a neighbour has no hand), for a caller finding the hands ahead: most of them
    are never looked at."""
    extractions = [EXTRACTIONS.get(e) for e in TASKS[sp.ctx.task].extractions]
    if searched:
        wanted = set(sp.boundary_frames("start")) | set(sp.boundary_frames("end"))
    else:
        wanted = {sp.ctx.start_frame, sp.ctx.end_frame}
    if extractions or sp.side is None:
        # an unknown side is voted on every trajectory frame (`decide_side`); ahead of that
        # vote (searched=False) the frames the path looks at are what is most likely needed
        wanted |= set(sp.trajectory_frames() if searched and sp.side is None
                      else sp.path_frames())
    for how in extractions:
        if searched and how is not None and how.frames is not None:
            wanted |= set(how.frames(sp))
    return wanted


def extract_with(sp: SegmentPerception) -> dict[str, ParamValue]:
    """`extract_skill_parameters` on a given cache (benchmarks read what it looked at)."""
    ctx = sp.ctx
    names = task_parameter_names(ctx.task)
    out: dict[str, ParamValue] = {}
    task = ctx.task

    # what the catalogue says this task's own parameters need (none: STG6's holding)
    extractions = [(e, EXTRACTIONS.get(e)) for e in TASKS[task].extractions]
    needs_path = bool(extractions)

    sp.load(wanted_frames(sp))  # one decoding pass for everything this task will look at

    out["hand_laterality"] = sp.decide_side()
    cs = sp.coordinate_system
    out["start_position"] = _position_param(sp.boundary_position("start"), cs)
    out["end_position"] = _position_param(sp.boundary_position("end"), cs)
    out["start_laban"] = _laban(sp, "start")
    out["end_laban"] = _laban(sp, "end")
    out["target_object_name"] = ParamValue(
        ctx.object_name, reason=None if ctx.object_name else "the instruction names no object")
    out["target_object_attribute"] = ParamValue(
        ctx.object_attribute,
        reason=None if ctx.object_attribute else "the instruction gives no attribute")

    traj = sp.trajectory() if needs_path else None
    specific = TASKS[task].specific
    for name_of_extraction, how in extractions:
        if how is None:
            continue  # no daemon knows it: answered below with the reason
        found = how.run(sp, traj)
        for n, template in specific.items():
            if template.extraction == name_of_extraction:
                value = found.get(n) if isinstance(found, dict) else found
                if value is not None:
                    out[n] = value
    for n in names:  # every catalogue parameter is answered, in the catalogue's order
        out.setdefault(n, ParamValue(None, reason="no daemon extracts this parameter"))
    return {n: out[n] for n in names}
