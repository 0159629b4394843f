"""The target object at the grasp: where it is in the image, and in 3D when there is depth.

Two cues, because no object detector ships offline and the instruction names an object
the detector might not know anyway:
- the grasping hand's contact region: the object sits where the thumb and fingers close, in
  front of the palm (the box of the finger and thumb landmarks beyond the knuckles);
- what changes where it stood once it is carried away: the frame at the grasp is compared with
  a later frame in which the hand has left that place. The changed pixels near the contact
  region, minus the hand itself and the forearm behind the wrist, are the object's visible
  part. Differences are taken on signed integers (the reference's unsigned difference wrapped a
  small darkening to a huge change).
The object's box is the union of the two. Its 3D position is the back-projected median depth of
its changed pixels (or of its box when nothing changed), in the camera frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ites_agent.perception.geometry import Intrinsics, depth_at, ransac_plane
from ites_agent.perception.hands import Hand

Box = tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class ObjectLocation:
    """The object's place in the image."""

    bbox: Box
    """(left, top, right, bottom) in pixels."""
    source: str
    """"contact" (the hand alone) or "contact+change" (confirmed by the change cue)."""
    mask: np.ndarray | None = None
    """Pixels that changed once the object left (H x W bool), when the change cue worked."""
    changed_px: int = 0

    @property
    def centre(self) -> np.ndarray:
        """Centre of the box."""
        x0, y0, x1, y1 = self.bbox
        return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0])


def contact_region(hand: Hand) -> Box:
    """Where a grasped object sits: the box of the thumb and finger landmarks past the palm."""
    pts = hand.image[[2, 3, 4, 6, 7, 8, 10, 11, 12, 14, 15, 16, 18, 19, 20]]
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)


def _clip_box(box: Box, w: int, h: int) -> tuple[int, int, int, int]:
    x0, y0, x1, y1 = box
    return (int(max(0, np.floor(x0))), int(max(0, np.floor(y0))),
            int(min(w, np.ceil(x1))), int(min(h, np.ceil(y1))))


def _expand(box: Box, by: float) -> Box:
    x0, y0, x1, y1 = box
    return x0 - by, y0 - by, x1 + by, y1 + by


def hand_mask(hand: Hand, shape: tuple[int, int], margin_px: float | None = None) -> np.ndarray:
    """The hand's silhouette, roughly: the landmarks' convex hull, dilated by a finger width."""
    import cv2  # deferred: OpenCV is slow to import and only frame work needs it

    h, w = shape
    mask = np.zeros((h, w), np.uint8)
    hull = cv2.convexHull(hand.image.astype(np.float32)).astype(np.int32)
    cv2.fillConvexPoly(mask, hull, 1)
    r = int(round(margin_px if margin_px is not None else 0.25 * hand.size_px))
    if r > 0:
        mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2))
    return mask.astype(bool)


def behind_wrist(hand: Hand, shape: tuple[int, int]) -> np.ndarray:
    """Pixels on the forearm's side of the wrist (where the arm, not the object, is)."""
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w]
    d = hand.image[9] - hand.image[0]
    d = d / (np.linalg.norm(d) or 1.0)
    return ((xs - hand.image[0][0]) * d[0] + (ys - hand.image[0][1]) * d[1]) < 0


def change_mask(before: np.ndarray, after: np.ndarray, threshold: int = 30) -> np.ndarray:
    """Pixels whose colour changed between two BGR frames (signed difference, largest channel)."""
    import cv2  # deferred: OpenCV is slow to import and only frame work needs it

    a = cv2.GaussianBlur(before, (5, 5), 0).astype(np.int16)
    b = cv2.GaussianBlur(after, (5, 5), 0).astype(np.int16)
    diff = np.abs(a - b).max(axis=2)
    mask = (diff > threshold).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel).astype(bool)


def locate_object(
    hand: Hand,
    grasp_bgr: np.ndarray,
    later_bgr: np.ndarray | None = None,
    later_hands: list[Hand] | None = None,
    min_changed_fraction: float = 0.05,
) -> ObjectLocation:
    """The grasped object's image location at the grasp, from the hand and (if given) a later frame.

    `later_bgr` should show the place after the object was carried away, with `later_hands` the
    hands in it (masked out too). The change cue counts when at least `min_changed_fraction` of
    the search window changed outside the hands and the forearm.
    """
    import cv2  # deferred: OpenCV is slow to import and only frame work needs it

    h, w = grasp_bgr.shape[:2]
    contact = contact_region(hand)
    if later_bgr is None:
        return ObjectLocation(bbox=contact, source="contact")
    window = _clip_box(_expand(contact, 1.0 * hand.size_px), w, h)
    x0, y0, x1, y1 = window
    changed = change_mask(grasp_bgr, later_bgr)
    keep = np.zeros((h, w), bool)
    keep[y0:y1, x0:x1] = True
    keep &= ~behind_wrist(hand, (h, w))
    # the hand itself is masked thinly: fingers wrap the object, so a wide margin would eat it
    keep &= ~hand_mask(hand, (h, w), margin_px=0.1 * hand.size_px)
    for other in later_hands or []:
        keep &= ~hand_mask(other, (h, w))
    changed &= keep
    area = max(1, int(keep.sum()))
    if changed.sum() < min_changed_fraction * area:
        return ObjectLocation(bbox=contact, source="contact", changed_px=int(changed.sum()))
    # the connected parts of the change that touch the contact region
    n, labels, stats, _ = cv2.connectedComponentsWithStats(changed.astype(np.uint8), 8)
    cx0, cy0, cx1, cy1 = _clip_box(_expand(contact, 0.2 * hand.size_px), w, h)
    touching = set(np.unique(labels[cy0:cy1, cx0:cx1])) - {0}
    if not touching:
        return ObjectLocation(bbox=contact, source="contact", changed_px=int(changed.sum()))
    obj = np.isin(labels, list(touching))
    ys, xs = np.nonzero(obj)
    bx0, by0, bx1, by1 = xs.min(), ys.min(), xs.max() + 1, ys.max() + 1
    box = (float(min(bx0, contact[0])), float(min(by0, contact[1])),
           float(max(bx1, contact[2])), float(max(by1, contact[3])))
    return ObjectLocation(bbox=box, source="contact+change", mask=obj, changed_px=int(obj.sum()))


def object_position(
    location: ObjectLocation, depth_mm: np.ndarray, intr: Intrinsics, max_samples: int = 400
) -> np.ndarray | None:
    """Camera-frame position (m) of the object: its visible pixels' median depth, back-projected.

    The object's surface is nearer than its centre by about its radius; the median of its
    visible pixels is what the depth camera measures, so that is what is reported.
    """
    h, w = depth_mm.shape[:2]
    if location.mask is not None and location.mask.any():
        ys, xs = np.nonzero(location.mask)
    else:
        x0, y0, x1, y1 = _clip_box(location.bbox, w, h)
        if x0 >= x1 or y0 >= y1:
            return None
        ys, xs = np.mgrid[y0:y1, x0:x1].reshape(2, -1)
    if len(xs) > max_samples:
        pick = np.linspace(0, len(xs) - 1, max_samples).astype(int)
        xs, ys = xs[pick], ys[pick]
    z = depth_at(depth_mm, np.column_stack([xs, ys]), radius=0, max_spread_mm=150.0)
    if z is None:
        return None
    u, v = float(np.median(xs)), float(np.median(ys))
    return intr.back_project(np.array([[u, v]]), z)[0]


def support_normal(
    location: ObjectLocation, depth_mm: np.ndarray, intr: Intrinsics, ring_px: float | None = None
) -> np.ndarray | None:
    """Unit normal (camera frame, toward the camera) of the surface the object stands on.

    Depth pixels in a band around and below the object's box, minus the object, are fitted with
    a plane by RANSAC. An object standing on a surface is upright along that normal.
    """
    h, w = depth_mm.shape[:2]
    x0, y0, x1, y1 = location.bbox
    size = max(x1 - x0, y1 - y0)
    r = ring_px if ring_px is not None else 0.6 * size
    bx0, by0, bx1, by1 = _clip_box((x0 - r, y0 + 0.5 * (y1 - y0), x1 + r, y1 + r), w, h)
    ys, xs = np.mgrid[by0:by1, bx0:bx1].reshape(2, -1)
    inside = (xs >= x0) & (xs < x1) & (ys >= y0) & (ys < y1)
    xs, ys = xs[~inside], ys[~inside]
    if len(xs) < 20:
        return None
    step = max(1, len(xs) // 1500)
    xs, ys = xs[::step], ys[::step]
    d = np.asarray(depth_mm[ys, xs], dtype=float)
    ok = np.isfinite(d) & (d > 0)
    if ok.sum() < 20:
        return None
    pts = intr.back_project(np.column_stack([xs[ok], ys[ok]]), d[ok] / 1000.0)
    plane = ransac_plane(pts, threshold_m=0.01)
    if plane is None:
        return None
    n = plane.normal
    return -n if n @ plane.point > 0 else n  # toward the camera (which looks along +z)
