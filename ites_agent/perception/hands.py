"""Hands in a frame: a small detector interface and MediaPipe Hands behind it.

`HandDetector.detect(rgb)` returns `Hand`s: the 21 landmarks in pixels and in metres
(MediaPipe's hand world landmarks: camera-aligned axes, origin at the hand's centre), the
person's side and a score. Other engines plug in behind the same interface.

Why the side is flipped: MediaPipe's handedness classifier assumes a mirrored (selfie) image,
so for an ordinary camera facing the demonstrator its "Left" is the person's right hand. The
label is flipped unless `camera.mirrored` is set. When both hands get the same label, the
less confident one takes the other side (a person has one of each).

Box centres are ((left + right) / 2, (top + bottom) / 2); the reference computed them as
`top + 0.5 * bottom`, which put every box's centre far below and right of the hand.

The MediaPipe graph is loaded once per process (`default_hand_detector`) and guarded by a lock
(the pipeline runs daemons in threads; a graph processes one image at a time). Its models ship
with the `mediapipe` wheel, so nothing is downloaded.
"""

from __future__ import annotations

import functools
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ites_agent.config import PerceptionSettings
from ites_agent.perception.graphs import GraphPool

#: Landmark indices (MediaPipe's hand model).
WRIST = 0
THUMB = (1, 2, 3, 4)
INDEX = (5, 6, 7, 8)
MIDDLE = (9, 10, 11, 12)
RING = (13, 14, 15, 16)
PINKY = (17, 18, 19, 20)
FINGERS = (INDEX, MIDDLE, RING, PINKY)
TIPS = (4, 8, 12, 16, 20)
PALM = (0, 5, 9, 13, 17)
#: The hand's 21 bones (landmark pairs), the palm's edges included.
BONES = ((0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10),
         (10, 11), (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (0, 17), (17, 18),
         (18, 19), (19, 20))
#: Total bone length of MediaPipe's metric hand model: the median over the hands found in the
#: real demonstrations (112 detections; 10th-90th percentile 0.40-0.63 m). A model much smaller
#: than this is one MediaPipe flattened (a palm seen edge-on).
NOMINAL_BONES_M = 0.57


def bone_total(landmarks: np.ndarray) -> float:
    """Sum of the 21 bone lengths of a 21 x 3 (or x 2) landmark set."""
    p = np.asarray(landmarks, dtype=float)
    return float(sum(np.linalg.norm(p[a] - p[b]) for a, b in BONES))


@dataclass(frozen=True, eq=False)
class Hand:
    """One detected hand."""

    side: str
    """The person's hand: "left" or "right"."""
    score: float
    """Confidence of the side label (MediaPipe's handedness score)."""
    image: np.ndarray
    """21 x 2 landmark pixels (x right, y down)."""
    world: np.ndarray
    """21 x 3 landmarks in metres, camera-aligned, origin at the hand's centre."""

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """(left, top, right, bottom) of the landmarks, in pixels."""
        x0, y0 = self.image.min(axis=0)
        x1, y1 = self.image.max(axis=0)
        return float(x0), float(y0), float(x1), float(y1)

    @property
    def centre(self) -> np.ndarray:
        """Centre of the box: ((left + right) / 2, (top + bottom) / 2)."""
        x0, y0, x1, y1 = self.bbox
        return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0])

    @property
    def palm(self) -> np.ndarray:
        """Pixel of the palm's centre (mean of the wrist and the four knuckles)."""
        return self.image[list(PALM)].mean(axis=0)

    @property
    def size_px(self) -> float:
        """Hand scale in pixels: wrist to middle knuckle (stable under finger motion)."""
        return float(np.linalg.norm(self.image[9] - self.image[0])) or 1.0

    def to_dict(self) -> dict:
        """JSON-friendly summary (for logs and benchmarks)."""
        return {"side": self.side, "score": round(self.score, 3),
                "bbox": [round(v, 1) for v in self.bbox]}


class HandDetector(Protocol):
    """Anything that finds hands in an RGB image."""

    name: str

    def detect(self, rgb: np.ndarray) -> list[Hand]:
        """Hands in `rgb` (H x W x 3, uint8, RGB order), best first."""
        ...


def quiet_mediapipe() -> None:
    """Keep MediaPipe's C++ log (glog / TFLite) to errors; call before importing mediapipe.

    Also names matplotlib's non-interactive backend unless the user chose one: `import
    mediapipe` imports its drawing utilities and so `matplotlib.pyplot`, which otherwise looks
    for an interactive backend (a third of a second of CPU at every start; nothing here draws
    on screen, `ites segment --plot` writes a PNG with Agg either way)."""
    os.environ.setdefault("GLOG_minloglevel", "2")
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    os.environ.setdefault("MPLBACKEND", "agg")


def resolve_sides(hands: list[Hand]) -> list[Hand]:
    """Give two hands with the same side label different sides (the weaker one switches)."""
    if len(hands) == 2 and hands[0].side == hands[1].side:
        a, b = sorted(hands, key=lambda h: -h.score)
        other = "left" if a.side == "right" else "right"
        b = Hand(side=other, score=1.0 - b.score, image=b.image, world=b.world)
        hands = [a, b]
    return hands


class MediaPipeHands:
    """MediaPipe Hands (legacy `mp.solutions.hands`), static-image mode, up to two hands.

    Static mode runs the palm detector on every image: the frames a daemon asks for are far
    apart (segment ends, every n-th frame), so there is nothing to track between them.
    """

    name = "mediapipe-hands"

    def __init__(
        self,
        model_complexity: int | None = None,
        mirrored: bool = False,
        min_confidence: float | None = None,
        max_hands: int = 2,
    ) -> None:
        # None: the built-in perception settings (the caller passes the command's)
        built_in = PerceptionSettings()
        self.model_complexity = (
            built_in.hand_model_complexity if model_complexity is None else model_complexity
        )
        self.mirrored = mirrored
        self.min_confidence = (
            built_in.min_hand_confidence if min_confidence is None else min_confidence
        )
        quiet_mediapipe()
        import mediapipe as mp  # deferred: MediaPipe is heavy to import; only the detectors need it

        self._graph = mp.solutions.hands.Hands(
            static_image_mode=True,
            max_num_hands=max_hands,
            model_complexity=self.model_complexity,
            min_detection_confidence=self.min_confidence,
        )
        self._lock = threading.Lock()

    def detect(self, rgb: np.ndarray) -> list[Hand]:
        """Hands in an RGB frame, with the person's side (see the module's note on mirroring)."""
        h, w = rgb.shape[:2]
        with self._lock:
            result = self._graph.process(np.ascontiguousarray(rgb))
        if not result.multi_hand_landmarks:
            return []
        hands: list[Hand] = []
        worlds = result.multi_hand_world_landmarks or [None] * len(result.multi_hand_landmarks)
        for lms, world, handed in zip(result.multi_hand_landmarks, worlds,
                                      result.multi_handedness):
            cls = handed.classification[0]
            label = cls.label.lower()
            if not self.mirrored:
                label = "left" if label == "right" else "right"
            image = np.array([[p.x * w, p.y * h] for p in lms.landmark], dtype=float)
            wl = (np.array([[p.x, p.y, p.z] for p in world.landmark], dtype=float)
                  if world is not None else np.zeros((21, 3)))
            hands.append(Hand(side=label, score=float(cls.score), image=image, world=wl))
        return resolve_sides(hands)

    def close(self) -> None:
        """Release the graph."""
        with self._lock:
            self._graph.close()


def detect_zoomed(
    detector: HandDetector, rgb: np.ndarray, centre: np.ndarray | None = None, zoom: float = 2.0
) -> list[Hand]:
    """Hands found in enlarged crops of `rgb`, in the full frame's pixels.

    Why: the palm detector sees the whole frame at 192x192, so a hand of 30 pixels in a 640x360
    frame, partly hidden by a shelf's post, is often missed; the same hand enlarged twice is
    found. The crop is centred on `centre` (where the hand was in a neighbouring frame), or
    four overlapping crops cover the frame. Metric landmarks do not depend on the crop.
    """
    import cv2  # deferred: OpenCV is slow to import and only frame work needs it

    h, w = rgb.shape[:2]
    cw, ch = min(w, int(w / zoom * 1.2)), min(h, int(h / zoom * 1.2))
    if centre is not None:
        x0 = int(np.clip(centre[0] - cw / 2, 0, w - cw))
        y0 = int(np.clip(centre[1] - ch / 2, 0, h - ch))
        corners = [(x0, y0)]
    else:
        corners = [(x, y) for y in (0, h - ch) for x in (0, w - cw)]
    found: list[Hand] = []
    for x0, y0 in corners:
        crop = np.ascontiguousarray(rgb[y0:y0 + ch, x0:x0 + cw])
        big = cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_CUBIC)
        for hand in detector.detect(big):
            image = hand.image / zoom + np.array([x0, y0], dtype=float)
            found.append(Hand(side=hand.side, score=hand.score, image=image, world=hand.world))
    # the same hand seen in overlapping crops: keep the surest
    kept: list[Hand] = []
    for hand in sorted(found, key=lambda x: -x.score):
        if all(np.linalg.norm(hand.palm - k.palm) > 0.5 * k.size_px for k in kept):
            kept.append(hand)
    return resolve_sides(kept[:2])


class PooledHands:
    """MediaPipe Hands for concurrent callers: each detection borrows a graph from a pool."""

    name = "mediapipe"

    def __init__(self, size: int | None = None,
                 make: Callable[[], MediaPipeHands] = MediaPipeHands) -> None:
        self.pool: GraphPool[MediaPipeHands] = GraphPool(make, size)

    def detect(self, rgb: np.ndarray) -> list[Hand]:
        """Hands in an RGB frame (see `MediaPipeHands.detect`)."""
        with self.pool.lend() as graph:
            return graph.detect(rgb)


_defaults: dict[tuple[int, float, bool], PooledHands] = {}
_default_lock = threading.Lock()


def default_hand_detector(perception: PerceptionSettings | None = None,
                          mirrored: bool = False) -> PooledHands:
    """The process's MediaPipe Hands for one configuration (graphs loaded on first use, one
    per concurrent caller).

    `perception`: the command's perception settings (model complexity, minimum confidence;
    None: the built-in ones); `mirrored`: the camera's `mirrored` setting. Why a pool per
    configuration and no global settings: the graphs take seconds to build, so they are kept
    for the process, but which graphs is the caller's to say (a test's, a command's).
    """
    p = perception or PerceptionSettings()
    key = (int(p.hand_model_complexity), float(p.min_hand_confidence), bool(mirrored))
    with _default_lock:
        found = _defaults.get(key)
        if found is None:
            found = _defaults[key] = PooledHands(make=functools.partial(
                MediaPipeHands, model_complexity=key[0], min_confidence=key[1],
                mirrored=key[2]))
        return found
