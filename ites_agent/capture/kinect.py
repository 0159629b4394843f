"""The Azure Kinect through pyk4a: live colour at 1280x720 and 30 Hz, depth aligned to colour, the
microphone array, and playback of its MKV recordings (`k4arecorder`, `PyK4APlayback`).

Why depth is aligned here: every later stage (skill parameters, object positions) reads depth
at colour pixels. libk4a's own transformation runs on the GPU (its depth engine needs OpenGL);
where it fails, as on a machine without a GPU, `DepthToColor` does the same mapping on the CPU
from the device's factory calibration: unproject each depth pixel with the depth camera's lens
model, move it into the colour camera (extrinsics), project it with the colour lens model, and
keep the nearest reading per colour pixel, then close one-pixel holes.

Why the colour conversions are plain functions: a device gives BGRA32, a recording MJPG (the
k4arecorder default), NV12 or YUY2; `color_to_bgr` turns any of them into the BGR frames the
rest of ites uses, and can be tested without a device.

Timing: frames are dated by the device's timestamps (microseconds, very regular) and put on the
30 Hz slot clock; the microphone is dated on the host clock from the first frame's system
timestamp (pyk4a gives it on the `perf_counter` clock), so audio and video share one origin.
Importing this module does not import pyk4a; it is loaded when a source opens.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ites_agent.capture.base import FramePacket, Intrinsics, Packet, PacketBuffer, SlotClock, Source
from ites_agent.capture.devices import KINECT_MIC_NAME, kinect_count, quiet_k4a_log, quiet_stderr
from ites_agent.capture.files import RecordedSource
from ites_agent.capture.microphone import open_microphone
from ites_agent.config import CameraSettings, CaptureSettings, Settings
from ites_agent.errors import DeviceNotFound, EngineUnavailable, MediaError
from ites_agent.media import read_audio

log = logging.getLogger(__name__)

# libk4a's enums (pyk4a.ImageFormat, ColorResolution, DepthMode, FPS), as plain ints so that
# the conversion helpers need no pyk4a.
COLOR_MJPG, COLOR_NV12, COLOR_YUY2, COLOR_BGRA32 = 0, 1, 2, 3
COLOR_SIZES = {1: (1280, 720), 2: (1920, 1080), 3: (2560, 1440), 4: (2048, 1536),
               5: (3840, 2160), 6: (4096, 3072)}
DEPTH_SIZES = {1: (320, 288), 2: (640, 576), 3: (512, 512), 4: (1024, 1024), 5: (1024, 1024)}
FPS_VALUES = {0: 5.0, 1: 15.0, 2: 30.0}


def color_to_bgr(image: np.ndarray, color_format: int, size: tuple[int, int] | None = None) -> np.ndarray:
    """A Kinect colour image (BGRA32, MJPG bytes, NV12 or YUY2) as a BGR uint8 frame.

    `size` (width, height) is needed for NV12 and YUY2 buffers that arrive flat.
    """
    import cv2  # deferred: OpenCV costs ~0.3 s to import, only once a Kinect frame arrives

    fmt = int(color_format)
    if fmt == COLOR_BGRA32:
        if image.ndim != 3 or image.shape[2] != 4:
            raise ValueError(f"BGRA32 image of shape {image.shape}")
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if fmt == COLOR_MJPG:
        frame = cv2.imdecode(np.frombuffer(np.ascontiguousarray(image).tobytes(), np.uint8),
                             cv2.IMREAD_COLOR)
        if frame is None:
            raise ValueError("MJPG colour image does not decode")
        return frame
    if fmt == COLOR_NV12:
        if size is not None:
            image = image.reshape(size[1] * 3 // 2, size[0])
        return cv2.cvtColor(image, cv2.COLOR_YUV2BGR_NV12)
    if fmt == COLOR_YUY2:
        if size is not None:
            image = image.reshape(size[1], size[0], 2)
        return cv2.cvtColor(image, cv2.COLOR_YUV2BGR_YUY2)
    raise ValueError(f"unknown Kinect colour format {fmt}")


def intrinsics_from_calibration(calibration, width: int, height: int) -> Intrinsics:
    """The colour camera of a pyk4a `Calibration` (factory values for this colour mode)."""
    from pyk4a.calibration import CalibrationType  # deferred: pyk4a is optional (libk4a)

    k = calibration.get_camera_matrix(CalibrationType.COLOR)
    dist = calibration.get_distortion_coefficients(CalibrationType.COLOR)
    return Intrinsics(
        width=width, height=height, fx=float(k[0, 0]), fy=float(k[1, 1]),
        cx=float(k[0, 2]), cy=float(k[1, 2]), distortion=tuple(float(x) for x in dist),
        model="rational_polynomial", source="kinect",
    )


@dataclass
class DepthToColor:
    """Depth image (depth camera) -> depth in millimetres at colour pixels, on the CPU.

    Lens models are OpenCV's 8-coefficient rational polynomial (k1 k2 p1 p2 k3 k4 k5 k6), which
    is libk4a's Brown-Conrady model with the centre of distortion at the principal point.
    """

    depth_matrix: np.ndarray
    depth_dist: np.ndarray
    color_matrix: np.ndarray
    color_dist: np.ndarray
    rotation: np.ndarray
    """Depth-to-colour rotation (3x3)."""
    translation_mm: np.ndarray
    """Depth-to-colour translation (3,), millimetres."""
    depth_size: tuple[int, int]
    color_size: tuple[int, int]

    def __post_init__(self) -> None:
        import cv2  # deferred: OpenCV costs ~0.3 s to import, only with a Kinect's depth

        w, h = self.depth_size
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        rays = cv2.undistortPoints(pixels, self.depth_matrix, self.depth_dist).reshape(-1, 2)
        rays = np.concatenate([rays, np.ones((len(rays), 1), np.float32)], axis=1)
        # A point at depth z on a ray r lands at z * (R r) + t in the colour camera: keep R r.
        self._turned = (rays.astype(np.float64) @ self.rotation.T).astype(np.float32)

    @classmethod
    def from_calibration(cls, calibration, depth_size, color_size) -> DepthToColor:
        """Built from a pyk4a `Calibration` (a device's or a recording's)."""
        from pyk4a.calibration import CalibrationType  # deferred: pyk4a is optional (libk4a)

        rotation, translation_m = calibration.get_extrinsic_parameters(
            CalibrationType.DEPTH, CalibrationType.COLOR
        )
        return cls(
            depth_matrix=calibration.get_camera_matrix(CalibrationType.DEPTH).astype(np.float64),
            depth_dist=calibration.get_distortion_coefficients(CalibrationType.DEPTH).astype(np.float64),
            color_matrix=calibration.get_camera_matrix(CalibrationType.COLOR).astype(np.float64),
            color_dist=calibration.get_distortion_coefficients(CalibrationType.COLOR).astype(np.float64),
            rotation=np.asarray(rotation, np.float64).reshape(3, 3),
            translation_mm=np.asarray(translation_m, np.float64).reshape(3) * 1000.0,
            depth_size=tuple(depth_size), color_size=tuple(color_size),
        )

    def project(self, depth_pixels: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
        """Colour pixel (u, v) of depth pixels (N, 2) at depths (N,) millimetres."""
        w = self.depth_size[0]
        idx = depth_pixels[:, 1].astype(int) * w + depth_pixels[:, 0].astype(int)
        uv, _ = self._to_color(idx, np.asarray(depth_mm, np.float32))
        return uv

    def _to_color(self, idx: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Colour pixels (N, 2) and colour-camera depths (N,) of depth pixels `idx` at `z` mm.

        OpenCV's rational model written out in float32 numpy (cv2.projectPoints takes about
        300 ms for a 640x576 frame; this about 20 ms).
        """
        a = self._turned[idx]
        t = self.translation_mm.astype(np.float32)
        zc = z * a[:, 2] + t[2]
        inv = 1.0 / np.where(zc > 0, zc, np.float32(1.0))
        x = (z * a[:, 0] + t[0]) * inv
        y = (z * a[:, 1] + t[1]) * inv
        k1, k2, p1, p2, k3, k4, k5, k6 = (float(c) for c in self.color_dist[:8])
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6)
        xy2 = 2 * x * y
        xd = x * radial + p1 * xy2 + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + p2 * xy2
        k = self.color_matrix
        u = k[0, 0] * xd + k[0, 2]
        v = k[1, 1] * yd + k[1, 2]
        return np.stack([u, v], axis=1), zc

    def __call__(self, depth: np.ndarray) -> np.ndarray:
        """The aligned depth image (color height x width, uint16 mm, 0 where unknown)."""
        import cv2  # deferred: OpenCV costs ~0.3 s to import, only with a Kinect's depth

        z = np.asarray(depth, dtype=np.uint16).ravel()
        idx = np.flatnonzero(z)
        uv, zc = self._to_color(idx, z[idx].astype(np.float32))
        cw, ch = self.color_size
        u = np.rint(uv[:, 0]).astype(np.int32)
        v = np.rint(uv[:, 1]).astype(np.int32)
        inside = (u >= 0) & (u < cw) & (v >= 0) & (v < ch) & (zc > 0)
        lin = v[inside] * cw + u[inside]
        zc = np.clip(np.rint(zc[inside]), 1, 65534).astype(np.uint16)
        out = np.full(cw * ch, 65535, dtype=np.uint16)
        np.minimum.at(out, lin, zc)  # the nearest reading wins where several land
        out = out.reshape(ch, cw)
        # close holes one pixel wide with the nearest neighbouring reading (a min filter)
        filled = cv2.erode(out, np.ones((3, 3), np.uint8))
        holes = out == 65535
        out[holes] = filled[holes]
        out[out == 65535] = 0
        return out


class DepthAligner:
    """libk4a's transformation when it works (GPU), else `DepthToColor` on the CPU."""

    def __init__(self, calibration, depth_size, color_size) -> None:
        self.calibration = calibration
        self.depth_size = depth_size
        self.color_size = color_size
        self._cpu: DepthToColor | None = None
        self._gpu_ok: bool | None = None

    def __call__(self, capture) -> np.ndarray | None:
        depth = capture.depth
        if depth is None:
            return None
        if self._gpu_ok is not False:
            try:
                with quiet_stderr():
                    aligned = capture.transformed_depth
            except Exception:  # K4AException: no depth engine here
                aligned = None
            if aligned is not None:
                self._gpu_ok = True
                return aligned
            if self._gpu_ok is None:
                log.info("kinect: libk4a depth transformation unavailable; aligning on the CPU")
            self._gpu_ok = False
        if self._cpu is None:
            self._cpu = DepthToColor.from_calibration(self.calibration, self.depth_size, self.color_size)
        return self._cpu(depth)


def _import_pyk4a():
    quiet_k4a_log()
    try:
        with quiet_stderr():
            import pyk4a  # deferred: optional; loads libk4a, only when a Kinect is opened
    except Exception as exc:  # ImportError, OSError (libk4a), numpy-2 incompatibility
        raise EngineUnavailable(
            f"Azure Kinect support (pyk4a) cannot load: {exc.__class__.__name__}: {exc}"
        ) from None
    return pyk4a


class KinectSource(Source):
    """A live Azure Kinect: colour 1280x720 BGRA at 30 Hz, NFOV depth aligned to colour, and
    its microphone array (or the microphone `capture.microphone` names)."""

    def __init__(self, device_id: int | None = None, settings: Settings | None = None) -> None:
        """`settings`: the command's (None: the built-in capture and camera settings)."""
        super().__init__()
        self._capture = settings.capture if settings is not None else CaptureSettings()
        self._camera = settings.camera if settings is not None else CameraSettings()
        cap = self._capture
        self.device_id = cap.kinect_device if device_id is None else int(device_id)
        self.name = "kinect" if self.device_id == 0 else f"kinect:{self.device_id}"
        self._with_depth = bool(cap.kinect_depth)
        self._buffer = PacketBuffer(cap.buffer_frames)
        self._fps = 30.0
        self._size = COLOR_SIZES[1]
        self._clock = SlotClock(self._fps)
        self._device = None
        self._mic = None
        self._aligner: DepthAligner | None = None
        self._intrinsics: Intrinsics | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def open(self) -> None:
        if self._opened:
            return
        count = kinect_count()
        if count <= self.device_id:
            raise DeviceNotFound(
                f"no Azure Kinect {self.device_id}: pyk4a connected_device_count() is {count} "
                "(is it plugged into USB 3 and powered, and may this user open it?)"
            )
        pyk4a = _import_pyk4a()
        config = pyk4a.Config(
            color_resolution=pyk4a.ColorResolution.RES_720P,
            color_format=pyk4a.ImageFormat.COLOR_BGRA32,
            depth_mode=pyk4a.DepthMode.NFOV_UNBINNED if self._with_depth else pyk4a.DepthMode.OFF,
            camera_fps=pyk4a.FPS.FPS_30,
            synchronized_images_only=self._with_depth,
        )
        device = pyk4a.PyK4A(config=config, device_id=self.device_id)
        try:
            with quiet_stderr():
                device.start()
        except Exception as exc:  # K4AException with no message
            raise DeviceNotFound(
                f"Azure Kinect {self.device_id}: cannot be started ({exc.__class__.__name__}; "
                "is another program using it?)"
            ) from None
        self._device = device
        try:
            calibration = device.calibration
            self._intrinsics = intrinsics_from_calibration(calibration, *self._size)
            if self._with_depth:
                self._aligner = DepthAligner(calibration, DEPTH_SIZES[2], self._size)
        except Exception as exc:  # a device with unreadable calibration: use the configured one
            log.warning("kinect: calibration unreadable (%s); using configured intrinsics", exc)
            self._intrinsics = Intrinsics.from_camera(self._camera, self._size)
        cap = self._capture
        try:
            self._mic = open_microphone(
                cap.microphone, self._buffer, prefer=KINECT_MIC_NAME,
                required=cap.require_microphone, sample_rate=cap.sample_rate,
                chunk_s=cap.audio_chunk_s,
            )
        except Exception:
            self._stop_device()
            raise
        self._opened = True
        self._thread = threading.Thread(target=self._capture, name=self.name, daemon=True)
        self._thread.start()

    def _capture(self) -> None:
        first_ts: int | None = None
        offset = time.monotonic() - time.perf_counter()
        try:
            while not self._stop.is_set():
                try:
                    capture = self._device.get_capture(timeout=1000)
                except Exception as exc:  # K4ATimeoutException: a second without frames
                    raise DeviceNotFound(
                        f"Azure Kinect {self.device_id}: stopped delivering frames ({exc.__class__.__name__})"
                    ) from None
                color = capture.color
                if color is None:
                    continue
                ts = int(capture.color_timestamp_usec)
                host = capture.color_system_timestamp_nsec / 1e9 + offset
                if first_ts is None:
                    first_ts = ts
                    if self._mic is not None:
                        self._mic.set_origin(host)
                index = self._clock.slot((ts - first_ts) / 1e6)
                if index is None:
                    continue
                depth = self._aligner(capture) if self._aligner is not None else None
                self._buffer.put(FramePacket(
                    index=index, t=index / self._fps, color_bgr=color_to_bgr(color, COLOR_BGRA32),
                    depth_mm=depth, host_t=time.monotonic(),
                ))
        except BaseException as exc:
            self._buffer.close(exc)
            return
        self._buffer.close()

    def read(self, timeout: float | None = None) -> Packet | None:
        return self._buffer.get(timeout)

    def _stop_device(self) -> None:
        if self._device is not None:
            try:
                with quiet_stderr():
                    self._device.stop()
            except Exception:  # already stopped or unplugged
                pass
            self._device = None

    def close(self) -> None:
        self._stop.set()
        if self._mic is not None:
            self._mic.stop()
            self._mic = None
        if self._thread is not None:
            self._thread.join(timeout=3)
            self._thread = None
        self._stop_device()
        self._opened = False

    @property
    def has_audio(self) -> bool:
        return self._mic is not None

    @property
    def has_depth(self) -> bool:
        return self._with_depth

    @property
    def sample_rate(self) -> int:
        return self._mic.rate if self._mic is not None else self._capture.sample_rate

    @property
    def dropped(self) -> int:
        return self._buffer.dropped + self._clock.lost

    @property
    def ended(self) -> bool:
        return self._buffer.closed and len(self._buffer) == 0


class KinectPlayback(RecordedSource):
    """An Azure Kinect MKV recording (k4arecorder) played as a camera.

    k4arecorder stores no audio; pass the microphone's WAV recorded beside it as `audio`.
    Depth is aligned to colour like the live source's.
    """

    def __init__(self, path: str | Path, *, audio: str | Path | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.path = Path(path)
        self.audio_path = Path(audio) if audio is not None else None
        self.name = str(self.path)
        self._playback = None
        self._color_format = COLOR_BGRA32
        self._aligner: DepthAligner | None = None

    def _open_media(self) -> None:
        path = self.path
        if not path.exists():
            raise MediaError(path, "file not found")
        if path.is_dir():
            raise MediaError(path, "is a folder, not a Kinect recording")
        pyk4a = _import_pyk4a()
        playback = pyk4a.PyK4APlayback(path)
        try:
            with quiet_stderr():
                playback.open()
        except Exception:  # K4AException: not a k4a MKV
            raise MediaError(path, "not an Azure Kinect recording (libk4arecord cannot open it)") from None
        self._playback = playback
        try:
            config = playback.configuration
            if not config["color_track_enabled"]:
                raise MediaError(path, "not an Azure Kinect recording with colour (no COLOR track)")
            self._color_format = int(config["color_format"])
            self._fps = FPS_VALUES.get(int(config["camera_fps"]), 30.0)
            self._size = COLOR_SIZES.get(int(config["color_resolution"]), COLOR_SIZES[1])
            self._has_depth = bool(config["depth_track_enabled"])
            try:
                with quiet_stderr():
                    calibration = playback.calibration
                self._intrinsics = intrinsics_from_calibration(calibration, *self._size)
                if self._has_depth:
                    depth_size = DEPTH_SIZES.get(int(config["depth_mode"]), DEPTH_SIZES[2])
                    self._aligner = DepthAligner(calibration, depth_size, self._size)
            except Exception as exc:  # K4AException: no calibration attachment
                log.warning("%s: no usable calibration (%s); configured intrinsics used", path, exc)
                self._intrinsics = self._default_intrinsics()
                self._has_depth = False
            if self.audio_path is not None:
                self._samples = read_audio(self.audio_path, self._rate)
        except BaseException:
            self._close_media()
            raise

    def _frames(self) -> Iterator[FramePacket]:
        clock = SlotClock(self._fps)
        first_ts: int | None = None
        while True:
            try:
                with quiet_stderr():
                    capture = self._playback.get_next_capture()
            except EOFError:
                return
            color = capture.color
            if color is None:
                continue
            ts = int(capture.color_timestamp_usec)
            if first_ts is None:
                first_ts = ts
            t = (ts - first_ts) / 1e6
            if t + 0.5 / self._fps < self.start_s:
                continue
            if self.stop_s is not None and t >= self.stop_s:
                return
            index = clock.slot(t)
            if index is None:
                continue
            depth = self._aligner(capture) if self._aligner is not None else None
            yield FramePacket(
                index=index, t=index / self._fps,
                color_bgr=color_to_bgr(color, self._color_format, self._size), depth_mm=depth,
            )

    def _close_media(self) -> None:
        if self._playback is not None:
            try:
                self._playback.close()
            except Exception:  # already closed
                pass
            self._playback = None
