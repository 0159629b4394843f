"""Geometry of skill parameters: camera model, marker world frame, and fits to hand paths.

Units are metres and radians inside, degrees only where a parameter is reported in degrees.
Camera coordinates follow OpenCV: x right, y down, z forward (away from the camera).

- `Intrinsics` (from `ites_agent.intrinsics`, shared with capture): the pinhole model of the
  colour camera, given at one resolution (the Azure Kinect's 1280x720 by default) and scaled to
  the video's frame size, because the demos are re-encoded at 640x360. Back-projection needs
  depth; without it a pixel is only a ray.
- `WorldFrame` / `find_world_frame`: an ArUco marker (DICT_4X4_50, id 0, 0.10 m) lying on the
  table defines the world frame: origin at the marker's centre, x and y in its plane, z out of
  it (up from the table). Poses from several frames are combined (robust mean) because a single
  frame's planar pose is noisy and can flip (the square's pose ambiguity).
- Fits: a plane (SVD), a circle in 3D (plane, then a geometric circle fit refined in 3D) for
  hinges, a line for slides. The hinge axis is the fitted plane's normal, not a fixed vertical
  as in the reference; its sign is chosen so the swept angle is positive (right-hand rule).
- Trajectory cleaning: Hampel-style outlier rejection against the neighbours' median, then a
  Savitzky-Golay filter, which keeps the curvature a circle fit needs (a moving average would
  shrink the radius).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ites_agent.errors import ConfigError
from ites_agent.intrinsics import Intrinsics
from ites_agent.media import probe_video, read_frames

if TYPE_CHECKING:
    from ites_agent.config import CameraSettings


# ---------------------------------------------------------------------------------------------
# camera


def depth_at(
    depth_mm: np.ndarray, uv: np.ndarray, radius: int = 2, max_spread_mm: float = 60.0
) -> float | None:
    """Robust depth in metres around pixels `uv` (N x 2): the median of valid samples.

    Samples are the (2r+1)^2 windows around each pixel; zeros (no return) are invalid, and
    samples farther than `max_spread_mm` from the median (background seen between fingers,
    flying pixels at edges) are dropped before the final median. None when nothing is valid.
    """
    h, w = depth_mm.shape[:2]
    values: list[np.ndarray] = []
    for u, v in np.atleast_2d(np.asarray(uv, dtype=float)):
        x, y = int(round(u)), int(round(v))
        x0, x1, y0, y1 = max(x - radius, 0), min(x + radius + 1, w), max(y - radius, 0), min(
            y + radius + 1, h
        )
        if x0 >= x1 or y0 >= y1:
            continue
        values.append(np.asarray(depth_mm[y0:y1, x0:x1], dtype=float).ravel())
    if not values:
        return None
    d = np.concatenate(values)
    d = d[np.isfinite(d) & (d > 0)]
    if d.size == 0:
        return None
    med = np.median(d)
    d = d[np.abs(d - med) <= max_spread_mm]
    return float(np.median(d)) / 1000.0 if d.size else None


def hand_translation_from_model(
    model_m: np.ndarray, image_px: np.ndarray, intr: Intrinsics
) -> np.ndarray:
    """Camera-frame offset t such that `model_m + t` projects onto `image_px` (least squares).

    `model_m` are MediaPipe's metric hand landmarks (camera-aligned axes, origin at the hand's
    centre, an average-sized hand) and `image_px` the same landmarks in the image. Each landmark
    gives two equations linear in t: fx (X + tx) = (u - cx)(Z + tz), likewise for y. The depth
    is only as right as the hand-size assumption (a hand 10 % larger is 10 % farther).
    """
    X = np.asarray(model_m, dtype=float)
    uv = np.asarray(image_px, dtype=float)
    du, dv = uv[:, 0] - intr.cx, uv[:, 1] - intr.cy
    n = len(X)
    A = np.zeros((2 * n, 3))
    b = np.zeros(2 * n)
    A[:n, 0], A[:n, 2], b[:n] = intr.fx, -du, du * X[:, 2] - intr.fx * X[:, 0]
    A[n:, 1], A[n:, 2], b[n:] = intr.fy, -dv, dv * X[:, 2] - intr.fy * X[:, 1]
    t, *_ = np.linalg.lstsq(A, b, rcond=None)
    return t


# ---------------------------------------------------------------------------------------------
# world frame from an ArUco marker


@dataclass(frozen=True, eq=False)
class WorldFrame:
    """The marker's frame: `to_world(p) = rotation @ p + translation` for camera points p."""

    rotation: np.ndarray
    translation: np.ndarray
    marker_id: int
    marker_side_m: float
    frames: tuple[int, ...] = ()
    reprojection_px: float = 0.0
    spread_m: float = 0.0
    """Scatter of the per-frame marker positions about the combined one (a quality figure)."""

    @property
    def matrix(self) -> np.ndarray:
        """4x4 world-from-camera transform (the reference's `rot_mat_4x4_marker_to_camera`)."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.translation
        return m

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Camera-frame points (N x 3 or 3) in the world frame."""
        p = np.asarray(points, dtype=float)
        return p @ self.rotation.T + self.translation

    def direction_to_world(self, vectors: np.ndarray) -> np.ndarray:
        """Camera-frame directions in the world frame (rotation only)."""
        return np.asarray(vectors, dtype=float) @ self.rotation.T

    def to_dict(self) -> dict:
        """JSON-friendly form (for the session and the task model's metadata)."""
        return {
            "matrix_world_from_camera": np.round(self.matrix, 6).tolist(),
            "marker_id": self.marker_id,
            "marker_side_m": self.marker_side_m,
            "frames": list(self.frames),
            "reprojection_px": round(self.reprojection_px, 3),
            "spread_m": round(self.spread_m, 4),
        }


def _aruco_detector(dictionary: str):
    import cv2  # deferred: OpenCV is slow to import and only frame work needs it

    if not hasattr(cv2.aruco, dictionary):
        raise ConfigError(f"camera.marker_dictionary: unknown ArUco dictionary {dictionary!r}")
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params
    )


def marker_pose(
    frame_bgr: np.ndarray,
    intr: Intrinsics,
    marker_id: int = 0,
    side_m: float = 0.10,
    dictionary: str = "DICT_4X4_50",
    detector=None,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(R, t, reprojection error px) of the marker in the camera frame, or None if not seen.

    R, t map marker coordinates to camera coordinates. Corner order is OpenCV's (top-left,
    top-right, bottom-right, bottom-left), so the marker's x is right, y up, z out of the paper.
    """
    import cv2  # deferred: OpenCV is slow to import and only frame work needs it

    detector = detector or _aruco_detector(dictionary)
    gray = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2GRAY) if frame_bgr.ndim == 3 else frame_bgr
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None:
        return None
    for c, i in zip(corners, ids.ravel()):
        if int(i) != marker_id:
            continue
        h = side_m / 2.0
        obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
        img = c.reshape(4, 2).astype(np.float64)
        ok, rvec, tvec = cv2.solvePnP(
            obj, img, intr.matrix, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        if not ok:
            continue
        proj, _ = cv2.projectPoints(obj, rvec, tvec, intr.matrix, None)
        err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - img) ** 2, axis=1))))
        R, _ = cv2.Rodrigues(rvec)
        return R, tvec.ravel(), err
    return None


def _mean_rotation(rotations: Sequence[np.ndarray]) -> np.ndarray:
    """Chordal L2 mean of rotation matrices (the nearest rotation to their sum)."""
    u, _, vt = np.linalg.svd(np.sum(rotations, axis=0))
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def combine_marker_poses(
    poses: Sequence[tuple[int, np.ndarray, np.ndarray, float]],
    marker_id: int,
    side_m: float,
) -> WorldFrame | None:
    """A world frame from per-frame (frame, R, t, err) marker poses; outliers dropped.

    A pose more than 3 cm or 10 degrees away from the median position / mean rotation of the
    others is dropped (a flipped planar solution or a partly occluded marker), then the rest are
    averaged.
    """
    if not poses:
        return None
    ts = np.array([p[2] for p in poses])
    rs = [p[1] for p in poses]
    t_med = np.median(ts, axis=0)
    r_mean = _mean_rotation(rs)
    keep = [
        k for k in range(len(poses))
        if np.linalg.norm(ts[k] - t_med) < 0.03 and _rotation_angle(rs[k], r_mean) < 10.0
    ] or list(range(len(poses)))
    R = _mean_rotation([rs[k] for k in keep])
    t = np.mean(ts[keep], axis=0)
    spread = float(np.sqrt(np.mean(np.sum((ts[keep] - t) ** 2, axis=1))))
    # camera -> marker: p_m = R^T (p_c - t)
    return WorldFrame(
        rotation=R.T,
        translation=-R.T @ t,
        marker_id=marker_id,
        marker_side_m=side_m,
        frames=tuple(int(poses[k][0]) for k in keep),
        reprojection_px=float(np.mean([poses[k][3] for k in keep])),
        spread_m=spread,
    )


def find_world_frame(
    video: str | Path,
    frames: Sequence[int],
    camera: CameraSettings,
    intrinsics: Intrinsics | None = None,
    extra_frames: int = 8,
) -> WorldFrame | None:
    """The marker's world frame seen in `frames` of `video`, or None when it is nowhere seen.

    Besides `frames`, up to `extra_frames` frames spread over the video are tried, because the
    marker can be hidden (by an arm, a subtitle) in the few frames a caller names.
    Intrinsics are the camera settings' scaled to the video's frame size unless given.
    """
    info = probe_video(video)
    intr = (intrinsics or Intrinsics.from_camera(camera)).scaled_to((info.width, info.height))
    wanted = {int(f) for f in frames if 0 <= int(f) < info.n_frames}
    if extra_frames > 0:
        wanted |= {int(f) for f in np.linspace(0, info.n_frames - 1, extra_frames)}
    detector = _aruco_detector(camera.marker_dictionary)
    poses = []
    for index, frame in sorted(read_frames(video, sorted(wanted)).items()):
        found = marker_pose(
            frame, intr, camera.marker_id, camera.marker_side_m, camera.marker_dictionary,
            detector,
        )
        if found is not None:
            poses.append((index, *found))
    return combine_marker_poses(poses, camera.marker_id, camera.marker_side_m)


# ---------------------------------------------------------------------------------------------
# fits


def unit(v: np.ndarray) -> np.ndarray:
    """`v` scaled to length 1 (zero stays zero)."""
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


@dataclass(frozen=True, eq=False)
class PlaneFit:
    """A plane through `point` with unit `normal`; `rms_m` is the points' RMS distance to it."""

    point: np.ndarray
    normal: np.ndarray
    rms_m: float
    singular_values: np.ndarray = field(default_factory=lambda: np.zeros(3))


def fit_plane(points: np.ndarray) -> PlaneFit:
    """Least-squares plane (total least squares, by SVD of the centred points)."""
    p = np.asarray(points, dtype=float)
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[-1]
    rms = float(np.sqrt(np.mean(((p - c) @ n) ** 2)))
    return PlaneFit(point=c, normal=n, rms_m=rms, singular_values=s / np.sqrt(len(p)))


def ransac_plane(
    points: np.ndarray, threshold_m: float = 0.01, iterations: int = 200, seed: int = 0
) -> PlaneFit | None:
    """A plane fitted to the largest consensus set (for a surface seen with clutter on it)."""
    p = np.asarray(points, dtype=float)
    if len(p) < 3:
        return None
    rng = np.random.default_rng(seed)
    best: np.ndarray | None = None
    for _ in range(iterations):
        a, b, c = p[rng.choice(len(p), 3, replace=False)]
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) < 1e-9:
            continue
        n = n / np.linalg.norm(n)
        inliers = np.abs((p - a) @ n) < threshold_m
        if best is None or inliers.sum() > best.sum():
            best = inliers
    if best is None or best.sum() < 3:
        return None
    return fit_plane(p[best])


@dataclass(frozen=True, eq=False)
class CircleFit:
    """A circle in 3D: the hinge a hand turned about."""

    center: np.ndarray
    axis: np.ndarray
    """Unit normal of the circle's plane, signed so that `angle_deg` is positive."""
    radius_m: float
    angle_deg: float
    """Angle swept from the first to the last point about `axis`."""
    residual_m: float
    """RMS 3D distance of the points to the circle."""
    plane_rms_m: float
    """RMS distance of the points to the circle's plane."""


def _circle_2d(q: np.ndarray) -> tuple[np.ndarray, float]:
    """Kasa's algebraic circle fit refined by geometric least squares."""
    from scipy.optimize import least_squares  # deferred: scipy's submodules take seconds to import

    A = np.column_stack([q[:, 0], q[:, 1], np.ones(len(q))])
    b = -(q[:, 0] ** 2 + q[:, 1] ** 2)
    (d, e, f), *_ = np.linalg.lstsq(A, b, rcond=None)
    c = np.array([-d / 2, -e / 2])
    r = float(np.sqrt(max(c @ c - f, 1e-12)))

    def res(x: np.ndarray) -> np.ndarray:  # noqa: D103 (a residual)
        return np.hypot(q[:, 0] - x[0], q[:, 1] - x[1]) - x[2]

    sol = least_squares(res, np.array([c[0], c[1], r]), method="lm")
    return sol.x[:2], float(abs(sol.x[2]))


def fit_circle_3d(points: np.ndarray) -> CircleFit:
    """The circle a 3D path follows: plane by SVD, circle in it, then both refined in 3D.

    The 3D refinement minimises each point's true distance to the circle (out-of-plane and
    in-plane parts together), which on a short arc tilts the axis less than a plane fit alone.
    """
    from scipy.optimize import least_squares  # deferred: scipy's submodules take seconds to import

    p = np.asarray(points, dtype=float)
    if len(p) < 4:
        raise ValueError("a circle fit needs at least 4 points")
    plane = fit_plane(p)
    n0 = plane.normal
    e1 = unit(np.cross(n0, [1.0, 0.0, 0.0]) if abs(n0[0]) < 0.9 else np.cross(n0, [0.0, 1.0, 0.0]))
    e2 = np.cross(n0, e1)
    q = np.column_stack([(p - plane.point) @ e1, (p - plane.point) @ e2])
    c2, r = _circle_2d(q)
    c0 = plane.point + c2[0] * e1 + c2[1] * e2

    def frame(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        # the normal as a small rotation of n0 (two tilt parameters), so it cannot collapse
        n = unit(n0 + x[3] * e1 + x[4] * e2)
        return x[:3], n, x[5]

    def res(x: np.ndarray) -> np.ndarray:
        c, n, rad = frame(x)
        d = p - c
        h = d @ n
        rho = np.linalg.norm(d - np.outer(h, n), axis=1)
        return np.concatenate([h, rho - rad])

    sol = least_squares(res, np.concatenate([c0, [0.0, 0.0, r]]), method="lm")
    center, axis, radius = frame(sol.x)
    radius = float(abs(radius))
    d = p - center
    h = d @ axis
    inplane = d - np.outer(h, axis)
    b1 = unit(inplane[0])
    b2 = np.cross(axis, b1)
    ang = np.unwrap(np.arctan2(inplane @ b2, inplane @ b1))
    swept = float(np.degrees(ang[-1] - ang[0]))
    if swept < 0:
        axis, swept = -axis, -swept
    rho = np.linalg.norm(inplane, axis=1)
    residual = float(np.sqrt(np.mean(h**2 + (rho - radius) ** 2)))
    return CircleFit(
        center=center, axis=axis, radius_m=radius, angle_deg=swept, residual_m=residual,
        plane_rms_m=float(np.sqrt(np.mean(h**2))),
    )


@dataclass(frozen=True, eq=False)
class LineFit:
    """A straight path: unit `direction` (from start to end), `distance_m` along it."""

    point: np.ndarray
    direction: np.ndarray
    distance_m: float
    residual_m: float
    """RMS distance of the points to the line."""


def fit_line(points: np.ndarray, end_samples: int = 3) -> LineFit:
    """Principal direction of the points, signed from start to end; distance between the ends.

    The ends are the medians of the first and last `end_samples` projections (the hand rests at
    both ends of a stop-to-stop segment, so these are stable).
    """
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        raise ValueError("a line fit needs at least 2 points")
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    d = vt[0]
    proj = (p - c) @ d
    k = max(1, min(end_samples, len(p) // 3 or 1))
    start, end = float(np.median(proj[:k])), float(np.median(proj[-k:]))
    if end < start:
        d, start, end = -d, -start, -end
    perp = (p - c) - np.outer((p - c) @ d, d)
    return LineFit(
        point=c, direction=d, distance_m=end - start,
        residual_m=float(np.sqrt(np.mean(np.sum(perp**2, axis=1)))),
    )


def direction_near_end(
    points: np.ndarray, at: str = "end", span_m: float = 0.08, min_motion_m: float = 0.01
) -> np.ndarray | None:
    """Unit direction of the hand's motion over the last (or first) `span_m` of its path.

    `at="end"`: the motion arriving at the last point (approach, attach); `at="start"`: the
    motion leaving the first point (depart, detach). The samples within `span_m` of that end
    point, and the first one beyond it, get a line fit signed along the motion. The hand rests
    at the ends of a segment, so looking by distance (not by time) skips the still frames.
    None when the hand never moved `min_motion_m` away from that end.
    """
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return None
    if at == "start":
        p = p[::-1]
    end = p[-1]
    dist = np.linalg.norm(p - end, axis=1)
    if dist.max() < min_motion_m:
        return None
    beyond = np.nonzero(dist >= span_m)[0]
    first = int(beyond[-1]) if beyond.size else int(np.argmax(dist))
    seg = p[first:]
    if len(seg) >= 3:
        d = fit_line(seg, end_samples=1).direction
    else:
        d = unit(seg[-1] - seg[0])
    if np.dot(d, end - seg[0]) < 0:
        d = -d
    return d if at == "end" else -d


def point_at_distance_before_end(points: np.ndarray, distance_m: float) -> np.ndarray:
    """The last path point at least `distance_m` from the final one (else the first point)."""
    p = np.asarray(points, dtype=float)
    dist = np.linalg.norm(p - p[-1], axis=1)
    far = np.nonzero(dist >= distance_m)[0]
    return p[int(far[-1])] if far.size else p[0]


# ---------------------------------------------------------------------------------------------
# trajectories


def reject_outliers(points: np.ndarray, window: int = 5, threshold: float = 3.5,
                    floor_m: float = 0.01) -> np.ndarray:
    """Boolean mask of samples to keep: a Hampel filter on the 3D path.

    Each sample's distance to the component-wise median of its `window` neighbours (itself
    excluded) is compared with the median of all those distances; beyond `threshold` times the
    robust deviation (and beyond `floor_m`, so a smooth path's tiny deviations never count) it
    is an outlier (a hand mistaken for the other, a depth sample on the background).
    """
    p = np.asarray(points, dtype=float)
    n = len(p)
    if n < 4:
        return np.ones(n, dtype=bool)
    half = max(1, window // 2)
    dev = np.zeros(n)
    for i in range(n):
        lo, hi = max(0, i - half), min(n, i + half + 1)
        nb = np.concatenate([p[lo:i], p[i + 1:hi]])
        dev[i] = np.linalg.norm(p[i] - np.median(nb, axis=0))
    scale = 1.4826 * np.median(dev) + 1e-9
    return ~((dev > threshold * scale) & (dev > floor_m))


def smooth_path(points: np.ndarray, window: int = 5) -> np.ndarray:
    """Savitzky-Golay (quadratic) smoothing of each coordinate; short paths are returned as is.

    Each point is the least-squares parabola through the `window` points centred on it,
    evaluated at it; the first and last half-windows take the parabola of the first (last)
    full window, as scipy's `savgol_filter(..., mode="interp")` does. Written in numpy
    because importing scipy.signal took a second of every encoding's start-up.
    """
    p = np.asarray(points, dtype=float)
    n = len(p)
    w = min(window, n if n % 2 else n - 1)
    if w < 3:
        return p.copy()
    x = np.arange(w, dtype=float) - w // 2
    vander = np.vander(x, 3, increasing=True)
    hat = vander @ np.linalg.pinv(vander)  # row k: the fit through a window, evaluated at k
    half = w // 2
    out = np.empty_like(p)
    interior = np.lib.stride_tricks.sliding_window_view(p, w, axis=0)  # (n-w+1, dims, w)
    out[half:n - half] = interior @ hat[half]
    out[:half] = hat[:half] @ p[:w]
    out[n - half:] = hat[w - half:] @ p[n - w:]
    return out


def clean_trajectory(
    frames: Sequence[int], points: np.ndarray, window: int = 5, threshold: float = 3.5
) -> tuple[list[int], np.ndarray, list[int]]:
    """(kept frames, smoothed points, rejected frames): outliers removed, then smoothed."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    keep = reject_outliers(p, window=window, threshold=threshold)
    kept = [int(f) for f, k in zip(frames, keep) if k]
    dropped = [int(f) for f, k in zip(frames, keep) if not k]
    return kept, smooth_path(p[keep], window), dropped


def rotation_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle in degrees of the rotation taking orientation `a` (3x3) to `b`."""
    return _rotation_angle(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
