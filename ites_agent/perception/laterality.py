"""Which hand manipulates: one answer per grasp-manipulation-release (GMR) operation.

Evidence, in the order it is trusted:
1. The object, at each grasp (the GRASP segment's last frame): among the hands in view, the one
   holding the object. With an `object_hint` (a pixel or a box of the object), the hand whose
   contact region is nearest to it; otherwise the hand near whose fingers the picture changes
   once the object has been carried away (see `objects.locate_object`; the operation's last
   frame shows the place without the object). A lone hand in view is taken as the holder.
   Distances are between box centres computed as ((left + right) / 2, (top + bottom) / 2); the
   reference's `top + 0.5 * bottom` put centres far from the boxes and could pick the wrong hand.
2. The holder's side: MediaPipe's label (flipped for a camera facing the demonstrator, see
   `hands.py`) is noisy from frame to frame when the hand is seen from the back or edge-on, so it
   is voted over the still frames around the grasp (the hand rests there: the grasp ends at a
   stop), linking the holder across them by position.
3. Confirmation by motion: across the operation the manipulating hand travels; the other hand
   mostly rests. The side whose hand travels farther (in frame widths) should be the holder's.
   When the two disagree the object's answer stands and the disagreement is reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ites_agent.media import bgr_to_rgb, probe_video, read_frames
from ites_agent.perception.hands import Hand, HandDetector
from ites_agent.perception.objects import contact_region, locate_object
from ites_agent.perception.params import ParamValue


@dataclass
class LateralityDecision:
    """The answer and the evidence behind it."""

    side: str | None
    confidence: float = 0.0
    object_side: str | None = None
    motion_side: str | None = None
    label_votes: dict[str, float] = field(default_factory=dict)
    travel: dict[str, float] = field(default_factory=dict)
    reason: str | None = None

    def extra(self) -> dict:
        """What rides along with the parameter: confidence and the cues' answers."""
        out: dict = {"confidence": round(self.confidence, 3)}
        cues = {k: v for k, v in (("object", self.object_side), ("motion", self.motion_side))
                if v is not None}
        if cues:
            out["cues"] = cues
        return out


def box_centre(box: Sequence[float]) -> np.ndarray:
    """Centre of (left, top, right, bottom): the midpoint of each pair (not top + 0.5 * bottom)."""
    x0, y0, x1, y1 = box
    return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0])


def _hint_centre(hint) -> np.ndarray | None:
    if hint is None:
        return None
    h = np.asarray(hint, dtype=float).ravel()
    if h.size == 2:
        return h
    if h.size == 4:
        return box_centre(h)
    raise ValueError("object_hint must be a pixel (x, y) or a box (left, top, right, bottom)")


def holder_at_grasp(
    hands: list[Hand], grasp_bgr: np.ndarray, later_bgr: np.ndarray | None,
    later_hands: list[Hand] | None, hint: np.ndarray | None,
) -> tuple[Hand | None, str]:
    """The hand holding the object in the grasp frame, and how it was chosen."""
    if not hands:
        return None, "no hand"
    if hint is not None:
        d = [np.linalg.norm(box_centre(contact_region(h)) - hint) / h.size_px for h in hands]
        return hands[int(np.argmin(d))], "hint"
    if len(hands) == 1:
        return hands[0], "only hand"
    if later_bgr is not None:
        changed = [locate_object(h, grasp_bgr, later_bgr, later_hands).changed_px for h in hands]
        if max(changed) > 0 and max(changed) >= 1.5 * min(changed):
            return hands[int(np.argmax(changed))], "change"
    # no object evidence: the hand whose fingers are closed the most is the likelier holder
    spans = [np.linalg.norm(h.image[4] - h.image[8]) / h.size_px for h in hands]
    return hands[int(np.argmin(spans))], "closed hand"


def vote_side(holder: Hand, neighbours: Sequence[list[Hand]]) -> dict[str, float]:
    """Side votes for the holder: its own label and those of the nearest hand in still frames."""
    votes = {"left": 0.0, "right": 0.0}
    votes[holder.side] += holder.score
    for hands in neighbours:
        if not hands:
            continue
        d = [np.linalg.norm(h.palm - holder.palm) for h in hands]
        k = int(np.argmin(d))
        if d[k] <= 1.5 * holder.size_px:
            votes[hands[k].side] += hands[k].score
    return votes


def travel_by_side(frames: Sequence[list[Hand]], width: int) -> dict[str, float]:
    """How far each side's hand moved across consecutive analysed frames (frame widths)."""
    out = {"left": 0.0, "right": 0.0}
    for a, b in zip(frames, frames[1:]):
        for side in out:
            ha = [h for h in a if h.side == side]
            hb = [h for h in b if h.side == side]
            if ha and hb:
                out[side] += float(np.linalg.norm(ha[0].palm - hb[0].palm)) / width
    return out


def decide(
    holder_votes: Sequence[dict[str, float]], travel: dict[str, float], min_travel: float = 0.05
) -> LateralityDecision:
    """Combine per-grasp side votes with the motion cue (see the module docstring)."""
    votes = {"left": 0.0, "right": 0.0}
    for v in holder_votes:
        for k in votes:
            votes[k] += v.get(k, 0.0)
    object_side = None
    if votes["left"] != votes["right"]:
        object_side = max(votes, key=votes.get)
    motion_side = None
    if max(travel.values()) >= min_travel and travel["left"] != travel["right"]:
        motion_side = max(travel, key=travel.get)
    total = votes["left"] + votes["right"]
    if object_side is not None:
        conf = votes[object_side] / total
        if motion_side is not None:
            conf = min(1.0, conf + 0.1) if motion_side == object_side else conf * 0.6
        reason = None
        if motion_side is not None and motion_side != object_side:
            reason = (f"the {object_side} hand holds the object but the {motion_side} hand "
                      "moved farther; kept the holder")
        return LateralityDecision(object_side, conf, object_side, motion_side, votes, travel,
                                  reason)
    if motion_side is not None:
        t = travel[motion_side] / (travel["left"] + travel["right"])
        return LateralityDecision(motion_side, 0.5 * t, None, motion_side, votes, travel,
                                  "no hand at the grasp; chosen by motion alone")
    return LateralityDecision(None, 0.0, None, None, votes, travel)


def _rgb(bgr: np.ndarray) -> np.ndarray:
    return bgr_to_rgb(bgr)


def _vote_frames(
    n_frames: int, grasp_end_frames: list[int], operation_frames: tuple[int, int],
    motion_samples: int, still_offsets: Sequence[int],
) -> tuple[list[int], dict[int, list[int]]]:
    """The frames `determine_laterality` votes on: evenly spread motion frames across the
    operation, and per grasp end the still frames around it."""
    start = max(0, int(operation_frames[0]))
    end = min(n_frames - 1, int(operation_frames[1]))
    grasps = [int(g) for g in grasp_end_frames if 0 <= int(g) < n_frames]
    motion = sorted({int(round(f)) for f in np.linspace(start, end, motion_samples)})
    still = {g: [g + o for o in still_offsets if 0 <= g + o < n_frames] for g in grasps}
    return motion, still


def laterality_frames(video: str | Path, grasp_end_frames: list[int],
                      operation_frames: tuple[int, int], motion_samples: int = 15,
                      still_offsets: Sequence[int] = (-8, -4, 4, 8)) -> list[int]:
    """Every frame `determine_laterality` looks at with the same arguments (for a caller that
    finds their hands ahead, on all cores, and passes them as `known_hands`)."""
    motion, still = _vote_frames(probe_video(video).n_frames, grasp_end_frames,
                                 operation_frames, motion_samples, still_offsets)
    return sorted(set(motion) | set(still) | {f for fs in still.values() for f in fs})


def determine_laterality(
    video: str | Path,
    grasp_end_frames: list[int],
    operation_frames: tuple[int, int],
    object_hint=None,
    *,
    detector: HandDetector,
    motion_samples: int = 15,
    still_offsets: Sequence[int] = (-8, -4, 4, 8),
    known_hands: dict[int, list] | None = None,
) -> ParamValue:
    """The manipulating hand of one GMR operation, as a `ParamValue` ("left" / "right" / null).

    `grasp_end_frames`: the last frame of each GRASP segment in the operation; `operation_frames`:
    its first and last frame; `object_hint`: the object's pixel or box at the grasp, if known.
    `known_hands`: hands already found per frame of this video; it is used and added to.
    `detector`: the caller's (the command's settings configure it: `pipeline.inputs`).
    """
    det = detector
    info = probe_video(video)
    end = min(info.n_frames - 1, int(operation_frames[1]))
    hint = _hint_centre(object_hint)
    motion, still = _vote_frames(info.n_frames, grasp_end_frames, operation_frames,
                                 motion_samples, still_offsets)
    grasps = list(still)
    wanted = set(motion) | set(grasps) | {f for fs in still.values() for f in fs}
    frames = read_frames(video, sorted(wanted))
    known = known_hands if known_hands is not None else {}
    for i, f in frames.items():
        if i not in known:
            known[i] = det.detect(_rgb(f))
    hands = {i: known[i] for i in frames}
    holder_votes = []
    for g in grasps:
        if g not in frames:
            continue
        later = end if end > g + 5 and end in frames else None
        holder, _how = holder_at_grasp(
            hands[g], frames[g], frames[later] if later is not None else None,
            hands.get(later) if later is not None else None, hint,
        )
        if holder is not None:
            holder_votes.append(vote_side(holder, [hands.get(f, []) for f in still[g]]))
    # a lone hand in view across the operation is the manipulating one (the other rests out of
    # view, in a pocket or behind the body): its labels vote too, which outweighs a label that
    # flipped at the grasp
    lone = {"left": 0.0, "right": 0.0}
    for f in motion:
        if len(hands.get(f, [])) == 1:
            h = hands[f][0]
            lone[h.side] += h.score
    holder_votes.append(lone)
    travel = travel_by_side([hands.get(f, []) for f in motion], info.width)
    d = decide(holder_votes, travel)
    if d.side is None:
        looked = sorted(wanted)
        return ParamValue(None, reason=(
            f"no hand found in frames {looked[0]}-{looked[-1]} "
            f"({len(looked)} frames looked at)" if looked else "no frames to look at"
        ))
    return ParamValue(d.side, reason=d.reason, extra=d.extra())
