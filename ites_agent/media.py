"""Reading recorded media: video frames through OpenCV, the audio track through PyAV.

Why two libraries: OpenCV decodes frames fast and is already here for MediaPipe, but it does
not expose audio; PyAV decodes the Opus/AAC track of webm/mp4/mkv without a system ffmpeg.
Every failure is a `MediaError` naming the file and what is wrong with it.
"""

from __future__ import annotations

import functools
import io
import threading
import wave
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ites_agent.errors import MediaError
from ites_agent.private_files import atomic_write_bytes

AUDIO_SUFFIXES = {".wav", ".flac", ".ogg", ".mp3", ".opus", ".m4a"}


@dataclass(frozen=True)
class VideoInfo:
    """What a video file holds."""

    path: Path
    fps: float
    n_frames: int
    width: int
    height: int

    @property
    def duration_s(self) -> float:
        """Decoded length in seconds (frames over the header's rate)."""
        return self.n_frames / self.fps if self.fps else 0.0


@dataclass(frozen=True)
class ContainerHeader:
    """What a file's container says it holds, before anything is decoded.

    A recording that was cut short (a copy interrupted, a recorder killed) still carries the
    header written when it began, so comparing it with what decodes tells a damaged file from
    a short one.
    """

    path: Path
    duration_s: float | None
    """The container's declared duration (None when it declares none, as live webm may not)."""
    fps: float | None
    frames: int | None
    """Declared video frames: the stream's index count, else duration x rate; None if neither."""
    width: int | None
    height: int | None
    audio_duration_s: float | None


def read_header(path: str | Path) -> ContainerHeader:
    """The container's declared duration, rate, frame count and size (PyAV, nothing decoded)."""
    import av

    path = Path(path)
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:
        raise MediaError(path, f"cannot be opened as media ({exc.__class__.__name__})") from None
    with container:
        duration = container.duration / 1e6 if container.duration else None
        video = next((s for s in container.streams if s.type == "video"), None)
        audio = next((s for s in container.streams if s.type == "audio"), None)
        fps = frames = width = height = None
        if video is not None:
            rate = video.average_rate or video.guessed_rate
            fps = float(rate) if rate else None
            own = _stream_seconds(video)
            if video.frames:
                frames = int(video.frames)
            elif fps and (own or duration):
                frames = int(round((own or duration) * fps))
            width, height = video.codec_context.width or None, video.codec_context.height or None
        audio_s = _stream_seconds(audio) if audio is not None else None
    return ContainerHeader(path=path, duration_s=duration, fps=fps, frames=frames, width=width,
                           height=height, audio_duration_s=audio_s)


def _stream_seconds(stream) -> float | None:
    if stream.duration and stream.time_base:
        return float(stream.duration * stream.time_base)
    return None


def open_capture(path: Path):
    """An opened cv2.VideoCapture of `path`; MediaError when it is missing or no video."""
    import cv2

    if not path.exists():
        raise MediaError(path, "file not found")
    if path.is_dir():
        raise MediaError(path, "is a folder, not a video")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise MediaError(path, "not a video OpenCV can decode")
    return cap


def probe_video(path: str | Path) -> VideoInfo:
    """Frame rate, frame count and size; the count is decoded, not trusted from the header.

    Counting decodes the whole video, so the answer is kept per file (path, size and
    modification time): the pipeline, the laterality vote and the marker search all ask.
    """
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        return _probe(path)
    return _probe_cached(path.resolve(), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=16)
def _probe_cached(path: Path, _size: int, _mtime_ns: int) -> VideoInfo:
    return _probe(path)


def _probe(path: Path) -> VideoInfo:
    import cv2

    cap = open_capture(path)
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS)) or 30.0
        width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        n = 0
        while cap.grab():
            n += 1
    finally:
        cap.release()
    if n == 0:
        raise MediaError(path, "has no video frames")
    return VideoInfo(path=path, fps=fps, n_frames=n, width=width, height=height)


def iter_frames(
    path: str | Path, start: int = 0, stop: int | None = None, step: int = 1
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield `(index, BGR frame)` for frames start <= index < stop, every `step`-th.

    Frames are decoded sequentially (grab without retrieve for skipped ones) because seeking
    in webm is inexact; indices therefore match a full decode.
    """
    path = Path(path)
    cap = open_capture(path)
    try:
        index = 0
        yielded = False
        while stop is None or index < stop:
            if index < start or (index - start) % step:
                if not cap.grab():
                    break
            else:
                ok, frame = cap.read()
                if not ok:
                    break
                yielded = True
                yield index, frame
            index += 1
        if not yielded and index == 0:
            raise MediaError(path, "has no video frames")
    finally:
        cap.release()


def read_frames(path: str | Path, indices: Iterable[int]) -> dict[int, np.ndarray]:
    """The BGR frames at `indices`; indices past the end are left out.

    They come from the file's `FrameStore`, so a frame decoded once is not decoded again.
    The arrays are shared and read-only: copy one before drawing on it.
    """
    return frame_store(path).read(indices)


FRAME_CACHE_BYTES = 768 * 2**20
"""Decoded frames kept per process: a 30 s demonstration at 640x360, or 10 s at 1280x720."""


class FrameStore:
    """The decoded frames of one video, kept for the readers that come back for them.

    Why: encoding a demonstration asks for frames of one video many times (each segment's
    boundaries and hand path, the laterality vote, the marker search, pose seeds), often from
    two threads, and webm seeks inexactly, so every request used to decode from the first
    frame. The store decodes forward from where it last stopped, keeping every frame it
    decodes until `max_bytes` are held (then the least recently used go), and goes back to the
    start only for a frame it no longer holds behind its position.
    """

    def __init__(self, path: str | Path, max_bytes: int = FRAME_CACHE_BYTES) -> None:
        self.path = Path(path)
        self.max_bytes = int(max_bytes)
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()
        self._bytes = 0
        self._frame_bytes = 0
        self._cap = None
        self._position = 0
        self._end: int | None = None
        """Frame count, once a pass reached the end of the file."""
        self._lock = threading.Lock()
        self.decoded = 0
        """Frames decoded so far (benchmarks and tests read it)."""

    def read(self, indices: Iterable[int]) -> dict[int, np.ndarray]:
        """The frames at `indices` that exist, decoding what is not held."""
        wanted = sorted({int(i) for i in indices if int(i) >= 0})
        with self._lock:
            if self._end is not None:
                wanted = [i for i in wanted if i < self._end]
            out = {}
            for i in wanted:
                frame = self._frames.get(i)
                if frame is not None:
                    self._frames.move_to_end(i)
                    out[i] = frame
            missing = [i for i in wanted if i not in out]
            if missing:
                out.update(self._decode_through(missing))
            return out

    def close(self) -> None:
        """Drop the frames and the open decoder."""
        with self._lock:
            self._release()
            self._frames.clear()
            self._bytes = 0

    def _release(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
        self._position = 0

    def _decode_through(self, missing: list[int]) -> dict[int, np.ndarray]:
        """Decode up to the last of `missing`; returns those frames (kept or not)."""
        if self._cap is None or missing[0] < self._position:
            self._release()
            self._cap = open_capture(self.path)
        targets = set(missing)
        got: dict[int, np.ndarray] = {}
        while self._position <= missing[-1]:
            index = self._position
            # frames on the way are kept while there is room; when full, or already held, they
            # are only grabbed (decoded without the conversion to BGR)
            wanted = index in targets or (
                index not in self._frames and self._bytes + self._frame_bytes <= self.max_bytes
            )
            if wanted:
                ok, frame = self._cap.read()
            else:
                ok, frame = self._cap.grab(), None
            if not ok:
                if index == 0:
                    raise MediaError(self.path, "has no video frames")
                self._end = index
                self._release()
                break
            self.decoded += 1
            self._position += 1
            if frame is None:
                continue
            frame.flags.writeable = False
            self._frame_bytes = frame.nbytes
            if index in targets:
                got[index] = frame
            self._keep(index, frame)
        return got

    def _keep(self, index: int, frame: np.ndarray) -> None:
        while self._frames and self._bytes + frame.nbytes > self.max_bytes:
            _old, dropped = self._frames.popitem(last=False)
            self._bytes -= dropped.nbytes
        self._frames[index] = frame
        self._bytes += frame.nbytes


_stores: OrderedDict[tuple[Path, int, int], FrameStore] = OrderedDict()
_stores_lock = threading.Lock()
_STORES_KEPT = 1


def frame_store(path: str | Path) -> FrameStore:
    """The process's store for `path`; one video's frames are kept (another's replace them)."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        raise MediaError(path, "file not found") from None
    key = (path.resolve(), stat.st_size, stat.st_mtime_ns)
    with _stores_lock:
        store = _stores.get(key)
        if store is None:
            store = _stores[key] = FrameStore(path)
            while len(_stores) > _STORES_KEPT:
                _stores.popitem(last=False)[1].close()
        _stores.move_to_end(key)
        return store


def has_audio(path: str | Path) -> bool:
    """Whether the file holds an audio stream."""
    import av

    path = Path(path)
    try:
        with av.open(str(path)) as container:
            return any(s.type == "audio" for s in container.streams)
    except (av.error.FFmpegError, OSError):
        return False


def read_audio(path: str | Path, sample_rate: int = 16000) -> np.ndarray:
    """The whole audio track as mono float32 in [-1, 1] at `sample_rate`.

    Works for wav/flac and for the audio track of webm/mp4/mkv. Raises `MediaError` when the
    file has no audio or cannot be decoded.
    """
    import av

    path = Path(path)
    if not path.exists():
        raise MediaError(path, "file not found")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:
        raise MediaError(path, f"cannot be opened as media ({exc.__class__.__name__})") from None
    with container:
        streams = [s for s in container.streams if s.type == "audio"]
        if not streams:
            raise MediaError(path, "has no audio track")
        resampler = av.AudioResampler(format="flt", layout="mono", rate=sample_rate)
        chunks: list[np.ndarray] = []
        try:
            for frame in container.decode(streams[0]):
                for out in resampler.resample(frame):
                    chunks.append(out.to_ndarray().reshape(-1))
            for out in resampler.resample(None):
                chunks.append(out.to_ndarray().reshape(-1))
        except av.error.FFmpegError as exc:
            raise MediaError(path, f"audio track is damaged ({exc})") from None
    if not chunks:
        return np.zeros(0, dtype=np.float32)
    return np.concatenate(chunks).astype(np.float32)


def write_wav(path: str | Path, samples: np.ndarray, sample_rate: int) -> Path:
    """Write mono float samples as 16-bit PCM WAV (no extra dependency: the stdlib `wave`).

    The file is built in memory and written atomically and private (600): a clip is a
    person's voice, and a crash must not leave half of one for the recognizer to choke on.
    """
    pcm = (np.clip(np.asarray(samples, dtype=np.float32), -1.0, 1.0) * 32767).astype("<i2")
    buffer = io.BytesIO()
    with wave.open(buffer, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(sample_rate))
        w.writeframes(pcm.tobytes())
    return atomic_write_bytes(Path(path), buffer.getvalue())
