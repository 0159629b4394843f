"""The colour camera's pinhole model, one class for the whole program.

Why its own module: capture measures or assumes it (the Kinect's factory calibration, the
settings' reference camera) and writes it beside a recording; perception projects and
back-projects with it; the pipeline reads it from `--intrinsics`. One class with one scaling
rule keeps a recorded `intrinsics.json` and the numbers the daemons use the same.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ites_agent.config import CameraSettings
from ites_agent.errors import MediaError


@dataclass(frozen=True, kw_only=True)
class Intrinsics:
    """Pinhole intrinsics of the colour camera at `width` x `height` (pixels).

    `distortion` follows OpenCV's order (k1, k2, p1, p2, k3, k4, k5, k6); empty when unknown.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = ()
    model: str = "pinhole"
    source: str = "settings"
    """Where the values came from: `settings` (the reference Kinect's), `kinect` (factory
    calibration of the device), `file`, `scaled` (any of these scaled to another frame size)."""

    @classmethod
    def from_camera(
        cls, camera: CameraSettings | None = None, frame_size: tuple[int, int] | None = None
    ) -> Intrinsics:
        """The configured camera (None: the built-in reference Azure Kinect at 1280x720),
        scaled to `frame_size` (width, height) when given."""
        if camera is None:
            camera = CameraSettings()
        intr = cls(width=camera.width, height=camera.height, fx=camera.fx, fy=camera.fy,
                   cx=camera.cx, cy=camera.cy, model="pinhole", source="settings")
        return intr.scaled_to(frame_size) if frame_size else intr

    def scaled_to(self, frame_size: tuple[int, int]) -> Intrinsics:
        """The same camera at another frame size (a resized picture; the lens is unchanged).

        Each axis scales by its own ratio; pixel centres move by half a pixel under scaling:
        cx' = (cx + 0.5) * sx - 0.5.
        """
        width, height = int(frame_size[0]), int(frame_size[1])
        if (width, height) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            width=width, height=height, fx=self.fx * sx, fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5, cy=(self.cy + 0.5) * sy - 0.5,
            distortion=self.distortion, model=self.model, source="scaled",
        )

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    def back_project(self, uv: np.ndarray, depth_m: np.ndarray | float) -> np.ndarray:
        """Camera-frame points (N x 3, metres) of pixels `uv` (N x 2) at depths `depth_m`."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        z = np.broadcast_to(np.asarray(depth_m, dtype=float), (len(uv),))
        x = (uv[:, 0] - self.cx) * z / self.fx
        y = (uv[:, 1] - self.cy) * z / self.fy
        return np.stack([x, y, z], axis=1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (N x 2) of camera-frame points (N x 3)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return np.stack(
            [self.fx * p[:, 0] / p[:, 2] + self.cx, self.fy * p[:, 1] / p[:, 2] + self.cy], axis=1
        )

    def to_json(self) -> dict:
        """A plain dict for `intrinsics.json` (what `ites encode --intrinsics` reads)."""
        data = asdict(self)
        data["distortion"] = list(self.distortion)
        return data

    @classmethod
    def from_file(cls, path: str | Path) -> Intrinsics:
        """Read an `intrinsics.json` (`ites record` writes one; `--intrinsics` takes one).

        Raises `MediaError` naming the file and what is wrong with it.
        """
        path = Path(path)
        try:
            return cls.from_json(json.loads(path.read_text(encoding="utf-8")))
        except FileNotFoundError:
            raise MediaError(path, "intrinsics file not found") from None
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise MediaError(path, "intrinsics file is not valid JSON") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise MediaError(path, "intrinsics need numbers fx, fy, cx, cy, width, height "
                                   f"(bad or missing {exc})") from None

    @classmethod
    def from_json(cls, data: dict) -> Intrinsics:
        """Read what `to_json` wrote; `fx, fy, cx, cy, width, height` are required, other keys
        optional, unknown keys ignored. Raises KeyError, TypeError or ValueError when not."""
        return cls(
            width=int(data["width"]), height=int(data["height"]),
            fx=float(data["fx"]), fy=float(data["fy"]),
            cx=float(data["cx"]), cy=float(data["cy"]),
            distortion=tuple(float(x) for x in data.get("distortion", ())),
            model=str(data.get("model", "pinhole")), source=str(data.get("source", "file")),
        )
