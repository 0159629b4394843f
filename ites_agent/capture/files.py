"""Recorded files played as a camera: a video, its own audio track or a separate WAV, a depth array.

Why files are a `Source` like the devices: live teaching, the recorder and their tests then run
on the real demonstrations exactly as they would in front of a camera. With `realtime=True` a
producer thread releases every frame at its recorded time (and every audio chunk when its last
sample would have been captured), into a ring (`capture.buffer_frames`) that drops the oldest
frame when the reader falls behind, as a camera does, or (`lossless`, a rehearsal's replay)
waits for the reader; the clock starts at the first `read()`,
so models loaded between `open()` and reading cost no frames. With `realtime=False` packets
come as fast as they are decoded and none is dropped.

Timing: `t` is the file's own time (frame `i` at `i / fps`, audio by sample position), so a part
played from `start_s` keeps the file's frame numbers and a demonstration's annotations apply
as they are.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ites_agent.capture.base import AudioChunk, FramePacket, Intrinsics, Packet, PacketBuffer, Source
from ites_agent.config import Settings
from ites_agent.errors import MediaError
from ites_agent.media import has_audio, open_capture, read_audio

log = logging.getLogger(__name__)


def load_depth(path: str | Path, frame_size: tuple[int, int] | None = None) -> np.ndarray:
    """A depth recording as an (n, height, width) uint16 array in millimetres (memory-mapped).

    Accepts one `.npy` file or a folder of `depth_*.npy` chunks (assembled in name order).
    """
    path = Path(path)
    if not path.exists():
        raise MediaError(path, "depth file not found")
    if path.is_dir():
        chunks = sorted(path.glob("depth_*.npy"))
        if not chunks:
            raise MediaError(path, "folder holds no depth_*.npy chunks")
        arrays = [_load_npy(c) for c in chunks]
        depth = np.concatenate(arrays, axis=0)
    else:
        depth = _load_npy(path)
    if depth.ndim != 3:
        raise MediaError(path, f"depth must be (frames, height, width), got shape {depth.shape}")
    if frame_size is not None and (depth.shape[2], depth.shape[1]) != tuple(frame_size):
        raise MediaError(
            path,
            f"depth frames are {depth.shape[2]}x{depth.shape[1]}, the video's are "
            f"{frame_size[0]}x{frame_size[1]} (depth must be aligned to colour)",
        )
    return depth


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise MediaError(path, f"not a readable .npy array ({exc})") from None


def merge_av(
    frames: Iterator[FramePacket],
    samples: np.ndarray | None,
    sample_rate: int,
    chunk: int,
    start_s: float = 0.0,
    fps: float = 30.0,
) -> Iterator[Packet]:
    """Frames and audio chunks in the order a camera and a microphone would deliver them.

    A chunk is due when its last sample is in (its end time), a frame at its time. Audio starts
    at `start_s` and stops at the end of the last frame.
    """
    n_samples = 0 if samples is None else len(samples)
    a_pos = int(round(start_s * sample_rate))
    pending = next(frames, None)
    last_end: float | None = None
    end_t: float | None = None
    while True:
        if pending is None and end_t is None:
            end_t = last_end if last_end is not None else start_s
        audio_due = None
        if a_pos < n_samples and (end_t is None or a_pos / sample_rate < end_t):
            audio_due = min(a_pos + chunk, n_samples) / sample_rate
        frame_due = pending.t if pending is not None else None
        if frame_due is None and audio_due is None:
            return
        if frame_due is not None and (audio_due is None or frame_due <= audio_due):
            yield pending
            last_end = pending.t + 1.0 / fps
            pending = next(frames, None)
        else:
            stop = min(a_pos + chunk, n_samples)
            if end_t is not None:
                stop = min(stop, max(a_pos + 1, int(round(end_t * sample_rate))))
            yield AudioChunk(t=a_pos / sample_rate, samples=samples[a_pos:stop],
                             sample_rate=sample_rate)
            a_pos = stop


class RecordedSource(Source):
    """Shared playback of recordings: merge frames with audio, pace them, or run flat out.

    Subclasses open their files in `_open_media()` (setting `_fps`, `_size`, `_samples`,
    `_intrinsics`) and yield `FramePacket`s from `_frames()` starting at `start_s`.
    """

    def __init__(
        self,
        *,
        realtime: bool = True,
        speed: float = 1.0,
        start_s: float = 0.0,
        stop_s: float | None = None,
        sample_rate: int = 48000,
        chunk_s: float = 0.032,
        buffer_frames: int = 30,
        settings: Settings | None = None,
        lossless: bool = True,
    ) -> None:
        super().__init__()
        self.live = bool(realtime)
        self.lossless = bool(lossless)
        """Realtime playback paced by its reader: a reader too slow to keep up makes it wait
        instead of losing frames, and the frames held back are released as soon as it is
        ready (the clock does not move: it catches up). Every packet keeps the host time at
        which a camera would have delivered it (`host_t`), so a reader's delays are measured
        on the camera's clock and say how late it is; only no frame is lost. The result then
        does not depend on how loaded the machine is. A camera cannot wait: without
        `lossless` the oldest frame is dropped, as a camera's ring buffer does."""
        self.speed = float(speed)
        if self.speed <= 0:
            raise ValueError("speed must be positive")
        self.start_s = max(0.0, float(start_s))
        self.stop_s = stop_s
        self._rate = int(sample_rate)
        self._chunk = max(1, int(round(chunk_s * self._rate)))
        self._buffer_frames = buffer_frames
        self._settings = settings
        self._fps = 30.0
        self._size = (0, 0)
        self._samples: np.ndarray | None = None
        self._intrinsics: Intrinsics | None = None
        self._has_depth = False
        self._gen: Iterator[Packet] | None = None
        self._buffer: PacketBuffer | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._ended = False
        self.t0_host: float | None = None
        """`time.monotonic()` at which media time `start_s` was (realtime playback)."""

    # subclasses -------------------------------------------------------------------------

    def _open_media(self) -> None:
        raise NotImplementedError

    def _frames(self) -> Iterator[FramePacket]:
        raise NotImplementedError

    def _close_media(self) -> None:
        pass

    # the stream -------------------------------------------------------------------------

    def open(self) -> None:
        if self._opened:
            return
        self._open_media()
        self._gen = merge_av(
            self._frames(), self._samples, self._rate, self._chunk, self.start_s, self._fps
        )
        self._opened = True
        if self.live:
            self._buffer = PacketBuffer(self._buffer_frames)

    def _start_playback(self) -> None:
        """Realtime: start the clock and the producer at the first `read()`, so the models a
        reader loads after opening do not eat into the recording."""
        self._thread = threading.Thread(target=self._produce, name="playback", daemon=True)
        self._thread.start()

    @staticmethod
    def due(packet: Packet) -> float:
        """Media time at which a camera would have delivered `packet`."""
        return packet.end_t if isinstance(packet, AudioChunk) else packet.t

    def _produce(self) -> None:
        """Realtime: release packets at their due time into the ring buffer."""
        buffer = self._buffer
        assert buffer is not None and self._gen is not None
        t0 = time.monotonic()
        self.t0_host = t0
        try:
            for packet in self._gen:
                due = t0 + (self.due(packet) - self.start_s) / self.speed
                wait = due - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    break
                if self._stop.is_set():
                    break
                # stamped with the time a camera would have delivered it, not the time it got
                # into the buffer: a reader that made the replay wait sees how late it is
                buffer.put(_stamped(packet, due), block=self.lossless)
        except BaseException as exc:  # carried to the reader, raised by read()
            buffer.close(exc)
            return
        buffer.close()

    def read(self, timeout: float | None = None) -> Packet | None:
        if not self._opened:
            raise RuntimeError("read() before open()")
        if self._buffer is not None:
            if self._thread is None and not self._stop.is_set():
                self._start_playback()
            packet = self._buffer.get(timeout)
            if packet is None and self._buffer.closed and len(self._buffer) == 0:
                self._ended = True
            return packet
        assert self._gen is not None
        try:
            return _stamped(next(self._gen))
        except StopIteration:
            self._ended = True
            return None

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        self._close_media()
        self._opened = False

    def media_time(self) -> float | None:
        """The media time a camera would be at now (realtime playback only)."""
        if self.t0_host is None:
            return None
        return self.start_s + (time.monotonic() - self.t0_host) * self.speed

    # properties -------------------------------------------------------------------------

    @property
    def has_audio(self) -> bool:
        return self._samples is not None and len(self._samples) > 0

    @property
    def has_depth(self) -> bool:
        return self._has_depth

    @property
    def sample_rate(self) -> int:
        return self._rate

    @property
    def dropped(self) -> int:
        return self._buffer.dropped if self._buffer is not None else 0

    @property
    def ended(self) -> bool:
        return self._ended

    def _default_intrinsics(self) -> Intrinsics:
        """The settings' camera (None: the built-in reference camera) at this frame size."""
        camera = self._settings.camera if self._settings is not None else None
        return Intrinsics.from_camera(camera, self._size)


class FileSource(RecordedSource):
    """A recorded demonstration (any video OpenCV reads) played as a camera with a microphone.

    `audio`: a separate audio file (any rate; resampled to `sample_rate`); without it the video's
    own track is used when `use_video_audio` and there is one. `depth`: a `.npy` of aligned
    depth frames. `start_s` / `stop_s` play a part. `speed` > 1 plays faster in real time.
    """

    def __init__(
        self,
        video: str | Path,
        *,
        audio: str | Path | None = None,
        use_video_audio: bool = True,
        depth: str | Path | None = None,
        intrinsics: str | Path | Intrinsics | None = None,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        self.video = Path(video)
        self.audio_path = Path(audio) if audio is not None else None
        self.use_video_audio = use_video_audio
        self.depth_path = Path(depth) if depth is not None else None
        self._intrinsics_arg = intrinsics
        self.name = str(self.video)
        self._cap = None
        self._depth: np.ndarray | None = None
        self.frames_read = 0

    def _open_media(self) -> None:
        import cv2  # deferred: OpenCV costs ~0.3 s to import, only when a recording opens

        path = self.video
        cap = open_capture(path)
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        self._fps = fps if np.isfinite(fps) and 0.0 < fps < 1000.0 else 30.0
        self._size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if self._size[0] <= 0 or self._size[1] <= 0:
            cap.release()
            raise MediaError(path, "has no video frames")
        self._cap = cap
        try:
            if self.audio_path is not None:
                self._samples = read_audio(self.audio_path, self._rate)
            elif self.use_video_audio and has_audio(path):
                self._samples = read_audio(path, self._rate)
            if self.depth_path is not None:
                self._depth = load_depth(self.depth_path, self._size)
                self._has_depth = True
            arg = self._intrinsics_arg
            if isinstance(arg, Intrinsics):
                self._intrinsics = arg.scaled_to(self._size)
            elif arg is not None:
                self._intrinsics = Intrinsics.from_file(arg).scaled_to(self._size)
            else:
                self._intrinsics = self._default_intrinsics()
        except BaseException:
            self._close_media()
            raise

    def _frames(self) -> Iterator[FramePacket]:
        cap = self._cap
        fps = self._fps
        first = int(round(self.start_s * fps))
        last = None if self.stop_s is None else int(round(self.stop_s * fps))
        index = 0
        while index < first and cap.grab():
            index += 1
        if index < first:
            return
        while last is None or index < last:
            ok, frame = cap.read()
            if not ok:
                if index == 0:
                    raise MediaError(self.video, "has no video frames")
                return
            depth = None
            if self._depth is not None and index < len(self._depth):
                depth = np.asarray(self._depth[index])
            yield FramePacket(index=index, t=index / fps, color_bgr=frame, depth_mm=depth)
            self.frames_read += 1
            index += 1

    def _close_media(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def _stamped(packet: Packet, at: float | None = None) -> Packet:
    """The packet with `host_t` set to `at` (when it became available), or to now."""
    now = time.monotonic() if at is None else at
    if isinstance(packet, FramePacket):
        return FramePacket(packet.index, packet.t, packet.color_bgr, packet.depth_mm, now)
    return AudioChunk(packet.t, packet.samples, packet.sample_rate, now)
