"""A webcam through OpenCV, with a microphone through sounddevice.

A capture thread reads frames as the camera delivers them, dates each on `time.monotonic()`
right after the read returns, and puts it on the 30 Hz timeline (`SlotClock`): a camera that
runs slow leaves gaps (counted in `dropped`, filled by consumers), one that runs fast has its
extra frames skipped. The first frame sets the clock's origin for the microphone too.

Opening refuses quickly with a one-line `DeviceNotFound` naming the camera looked for: on
Linux the `/dev/videoN` node is checked before OpenCV is asked, and the first frame must come
within `capture.open_timeout_s`.
"""

from __future__ import annotations

import logging
import platform
import threading
import time
from pathlib import Path

import numpy as np

from ites_agent.capture.base import FramePacket, Intrinsics, Packet, PacketBuffer, SlotClock, Source
from ites_agent.capture.devices import opencv_backend, quiet_stderr, video_device_paths
from ites_agent.capture.microphone import open_microphone
from ites_agent.config import CameraSettings, CaptureSettings, Settings
from ites_agent.errors import DeviceNotFound

log = logging.getLogger(__name__)


class WebcamSource(Source):
    """Camera `index` (OpenCV numbering; /dev/video`index` on Linux) and a microphone."""

    def __init__(self, index: int | None = None, settings: Settings | None = None) -> None:
        """`settings`: the command's (None: the built-in capture and camera settings)."""
        super().__init__()
        self._capture = settings.capture if settings is not None else CaptureSettings()
        self._camera = settings.camera if settings is not None else CameraSettings()
        cap_settings = self._capture
        self.index = cap_settings.webcam_index if index is None else int(index)
        self.name = f"webcam:{self.index}"
        self._fps = float(cap_settings.webcam_fps)
        self._size = (cap_settings.webcam_width, cap_settings.webcam_height)
        self._buffer = PacketBuffer(cap_settings.buffer_frames)
        self._cap = None
        self._mic = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._clock = SlotClock(self._fps)
        self._first_frame: np.ndarray | None = None
        self._intrinsics: Intrinsics | None = None

    def open(self) -> None:
        import cv2  # deferred: OpenCV costs ~0.3 s to import, only when the webcam opens

        if self._opened:
            return
        settings = self._capture
        if platform.system() == "Linux" and not Path(f"/dev/video{self.index}").exists():
            found = ", ".join(str(p) for p in video_device_paths()) or "no /dev/video* at all"
            raise DeviceNotFound(
                f"webcam {self.index}: no camera at /dev/video{self.index} (found: {found})"
            )
        with quiet_stderr():
            cap = cv2.VideoCapture(self.index, opencv_backend())
        if not cap.isOpened():
            cap.release()
            raise DeviceNotFound(f"webcam {self.index}: OpenCV cannot open camera {self.index}")
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, settings.webcam_width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, settings.webcam_height)
        cap.set(cv2.CAP_PROP_FPS, settings.webcam_fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        frame = _first_frame(cap, settings.open_timeout_s)
        if frame is None:
            cap.release()
            raise DeviceNotFound(
                f"webcam {self.index}: opened but delivered no frame within "
                f"{settings.open_timeout_s:g} s"
            )
        self._cap = cap
        self._size = (frame.shape[1], frame.shape[0])
        reported = float(cap.get(cv2.CAP_PROP_FPS))
        if np.isfinite(reported) and 1.0 <= reported <= 120.0:
            self._fps = reported
            self._clock = SlotClock(self._fps)
        self._intrinsics = Intrinsics.from_camera(self._camera, self._size)
        try:
            self._mic = open_microphone(
                settings.microphone, self._buffer, required=settings.require_microphone,
                sample_rate=settings.sample_rate, chunk_s=settings.audio_chunk_s,
            )
        except Exception:
            cap.release()
            self._cap = None
            raise
        self._opened = True
        self._thread = threading.Thread(target=self._capture, name=self.name, daemon=True)
        self._thread.start()

    def _capture(self) -> None:
        cap = self._cap
        origin: float | None = None
        try:
            while not self._stop.is_set():
                ok, frame = cap.read()
                now = time.monotonic()
                if not ok or frame is None:
                    raise DeviceNotFound(f"webcam {self.index}: stopped delivering frames")
                if origin is None:
                    origin = now
                    if self._mic is not None:
                        self._mic.set_origin(origin)
                index = self._clock.slot(now - origin)
                if index is None:
                    continue
                self._buffer.put(
                    FramePacket(index=index, t=index / self._fps, color_bgr=frame, host_t=now)
                )
        except BaseException as exc:
            self._buffer.close(exc)
            return
        self._buffer.close()

    def read(self, timeout: float | None = None) -> Packet | None:
        return self._buffer.get(timeout)

    def close(self) -> None:
        self._stop.set()
        if self._mic is not None:
            self._mic.stop()
            self._mic = None
        if self._thread is not None:
            self._thread.join(timeout=3)
            self._thread = None
        if self._cap is not None:
            self._cap.release()
            self._cap = None
        self._opened = False

    @property
    def has_audio(self) -> bool:
        return self._mic is not None

    @property
    def sample_rate(self) -> int:
        return self._mic.rate if self._mic is not None else self._capture.sample_rate

    @property
    def dropped(self) -> int:
        return self._buffer.dropped + self._clock.lost

    @property
    def ended(self) -> bool:
        return self._buffer.closed and len(self._buffer) == 0

    @property
    def audio_drift_s(self) -> float:
        """Latest difference between the microphone's sample clock and the host clock."""
        return self._mic.clock.drift_s if self._mic is not None else 0.0


def _first_frame(cap, timeout_s: float) -> np.ndarray | None:
    """The camera's first frame, or None when it gives none within `timeout_s` (a read can
    block forever on a broken device, so it runs in a helper thread)."""
    result: list = []

    def grab() -> None:
        ok, frame = cap.read()
        result.append(frame if ok else None)

    thread = threading.Thread(target=grab, daemon=True)
    thread.start()
    thread.join(timeout_s)
    return result[0] if result else None
