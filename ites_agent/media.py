"""Reading recorded media: video frames through OpenCV and PyAV, the audio track through PyAV.

Why two libraries: OpenCV decodes frames fast and is already here for MediaPipe, but it does
not expose audio or exact seeking; PyAV decodes the Opus/AAC track of webm/mp4/mkv without a
system ffmpeg, and its packets' timestamps let the frame store seek back to a key frame
(`FrameStore`; its BGR frames are OpenCV's byte for byte). Every failure is a `MediaError`
naming the file and what is wrong with it.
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
    import av  # deferred: PyAV loads only when media is read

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
    import cv2  # deferred: OpenCV is slow to import; only frame work needs it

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
    import cv2  # deferred: OpenCV is slow to import; only frame work needs it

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


def bgr_to_rgb(frame: np.ndarray) -> np.ndarray:
    """A new contiguous RGB copy of a BGR frame (MediaPipe's order).

    OpenCV's conversion: the same bytes as reversing the channel axis with numpy, several
    times faster (numpy copies a reversed axis element by element).
    """
    import cv2  # deferred: OpenCV loads only when frames are read

    return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)


def read_frames(path: str | Path, indices: Iterable[int]) -> dict[int, np.ndarray]:
    """The BGR frames at `indices`; indices past the end are left out.

    They come from the file's `FrameStore`, so a frame decoded once is not decoded again.
    The arrays are shared and read-only: copy one before drawing on it.
    """
    return frame_store(path).read(indices)


FRAME_CACHE_BYTES = 128 * 2**20
"""Decoded frames kept per process: about 6 s at 640x360, 1.6 s at 1280x720.

A window, not the video: a store seeks back to a key frame for what it no longer holds, so
the cost of a miss is at most one key-frame interval of decoding, and a ten-minute recording
holds no more frames than a short one."""


class FrameStore:
    """The decoded frames of one video, a window of them kept for the readers that come back.

    Why: encoding a demonstration asks for frames of one video many times (each segment's
    boundaries and hand path, the laterality vote, the marker search, pose seeds), often from
    two threads. The store decodes forward from where it last stopped, keeping the frames it
    decodes while fewer than `max_bytes` are held (then the least recently used go). For a
    frame behind its position that it no longer holds, or far ahead of it, it seeks to the
    nearest key frame before it that an earlier pass saw, and decodes forward from there.

    Why PyAV with key frames learnt while decoding: webm seeks inexactly by time, so an index
    must come from counting decoded frames; a key frame seen at decoded index k, with its
    timestamp, is a place the count can resume from exactly (the first frame decoded after a
    seek must carry that timestamp, else the store decodes from the start). PyAV's BGR frames
    are OpenCV's byte for byte (both convert with FFmpeg's swscale), so indices and pixels
    match `iter_frames`.
    """

    SEEK_AHEAD = 64
    """Frames ahead beyond which a known key frame nearer the target is sought rather than
    decoded through."""

    def __init__(self, path: str | Path, max_bytes: int = FRAME_CACHE_BYTES) -> None:
        self.path = Path(path)
        self.max_bytes = int(max_bytes)
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()
        self._bytes = 0
        self._frame_bytes = 0
        self._container = None
        self._decoder: Iterator | None = None
        self._stream = None
        self._position = 0
        self._keys: dict[int, int] = {}
        self._resumed_at: int | None = None
        """Decoded index -> timestamp of the key frames seen (places to resume from)."""
        self._end: int | None = None
        """Frame count, once a pass reached the end of the file."""
        self._lock = threading.Lock()
        self.decoded = 0
        """Frames decoded so far (benchmarks and tests read it)."""
        self.seeks = 0
        """Seeks to a key frame so far (tests read it)."""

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
            for run in _runs(missing, self.SEEK_AHEAD):
                if self._end is not None and run[0] >= self._end:
                    break
                out.update(self._decode_through(run))
            return out

    def close(self) -> None:
        """Drop the frames and the open decoder."""
        with self._lock:
            self._release()
            self._frames.clear()
            self._bytes = 0

    def _release(self) -> None:
        if self._container is not None:
            self._container.close()
        self._container = self._decoder = self._stream = None
        self._position = 0

    def _open(self) -> None:
        import av  # deferred: PyAV loads only when frames are read

        if not self.path.exists():
            raise MediaError(self.path, "file not found")
        if self.path.is_dir():
            raise MediaError(self.path, "is a folder, not a video")
        try:
            self._container = av.open(str(self.path))
        except (av.error.FFmpegError, OSError, UnicodeDecodeError):
            raise MediaError(self.path, "not a video OpenCV can decode") from None
        if not self._container.streams.video:
            self._container.close()
            self._container = None
            raise MediaError(self.path, "not a video OpenCV can decode")
        self._stream = self._container.streams.video[0]
        self._stream.thread_type = "AUTO"
        self._decoder = iter(self._container.decode(self._stream))
        self._position = 0

    def _start_for(self, target: int) -> None:
        """Put the decoder at or before `target`: where it is, a known key frame, or frame 0."""
        if self._container is not None and self._position <= target and (
            target - self._position <= self.SEEK_AHEAD
        ):
            return
        before = [k for k in self._keys if k <= target]
        key = max(before) if before else None
        if self._container is not None and self._position <= target and (
            key is None or key <= self._position
        ):
            return  # ahead, but no key frame between: decode through
        if key is None or key == 0:
            self._release()
            self._open()
            return
        import av  # deferred: PyAV loads only when media is read

        if self._container is None:
            self._open()
        try:
            self._container.seek(self._keys[key], stream=self._stream, backward=True,
                                 any_frame=False)
        except av.error.FFmpegError:  # a file that cannot seek is decoded from its start
            self._keys = {}
            self._release()
            self._open()
            return
        self._decoder = iter(self._container.decode(self._stream))
        self._position = key
        self._resumed_at = self._keys[key]
        self.seeks += 1

    def _next(self):
        """The next decoded frame, or None at the end (a damaged tail ends the video there)."""
        import av  # deferred: PyAV loads only when media is read

        try:
            return next(self._decoder)
        except StopIteration:
            return None
        except av.error.FFmpegError:
            return None

    def _decode_through(self, missing: list[int]) -> dict[int, np.ndarray]:
        """Decode up to the last of `missing` from the best start for the first of them;
        returns those frames (kept or not) it passed."""
        self._resumed_at = None
        self._start_for(missing[0])
        targets = set(missing)
        got: dict[int, np.ndarray] = {}
        while self._position <= missing[-1]:
            index = self._position
            frame = self._next()
            if self._resumed_at is not None:
                if frame is None or frame.pts != self._resumed_at:
                    # the seek landed elsewhere: count from the start instead
                    self._keys = {k: v for k, v in self._keys.items() if k == 0}
                    self._release()
                    self._open()
                    self._resumed_at = None
                    continue
                self._resumed_at = None
            if frame is None:
                if index == 0:
                    self._release()
                    raise MediaError(self.path, "has no video frames")
                self._end = index
                self._release()
                break
            if frame.key_frame and frame.pts is not None:
                self._keys[index] = int(frame.pts)
            self.decoded += 1
            self._position += 1
            # frames on the way are kept while there is room; when full, or already held, they
            # are only decoded (not converted to BGR)
            wanted = index in targets or (
                index not in self._frames and self._bytes + self._frame_bytes <= self.max_bytes
            )
            if not wanted:
                continue
            image = frame.to_ndarray(format="bgr24")
            image.flags.writeable = False
            self._frame_bytes = image.nbytes
            if index in targets:
                got[index] = image
            self._keep(index, image)
        return got

    def _keep(self, index: int, frame: np.ndarray) -> None:
        while self._frames and self._bytes + frame.nbytes > self.max_bytes:
            _old, dropped = self._frames.popitem(last=False)
            self._bytes -= dropped.nbytes
        self._frames[index] = frame
        self._bytes += frame.nbytes


def _runs(indices: list[int], gap: int) -> list[list[int]]:
    """Sorted `indices` cut where two are more than `gap` apart (each run is one decoding)."""
    runs: list[list[int]] = []
    for i in indices:
        if runs and i - runs[-1][-1] <= gap:
            runs[-1].append(i)
        else:
            runs.append([i])
    return runs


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
    import av  # deferred: PyAV loads only when media is read

    path = Path(path)
    try:
        with av.open(str(path)) as container:
            return any(s.type == "audio" for s in container.streams)
    except (av.error.FFmpegError, OSError):
        return False


def read_audio(path: str | Path, sample_rate: int = 16000) -> np.ndarray:
    """The whole audio track as mono float32 in [-1, 1] at `sample_rate` (a copy, the caller's).

    Works for wav/flac and for the audio track of webm/mp4/mkv. Raises `MediaError` when the
    file has no audio or cannot be decoded. The decoded track is kept per file (path, size,
    modification time) and rate for the most recent files: an encoding reads its recording's
    track four times (the input checks, the voice detector, the instruction clips, the
    whole-recording hearing), and decoding and resampling it was a tenth of the start-up.
    """
    path = Path(path)
    if not path.exists():
        raise MediaError(path, "file not found")
    try:
        stat = path.stat()
    except OSError:
        return _decode_audio(path, sample_rate)
    key = (path.resolve(), stat.st_size, stat.st_mtime_ns, int(sample_rate))
    with _audio_lock:
        held = _audio.get(key)
        if held is not None:
            _audio.move_to_end(key)
            return held.copy()
    samples = _decode_audio(path, sample_rate)
    with _audio_lock:
        _audio[key] = samples
        while len(_audio) > _AUDIO_KEPT:
            _audio.popitem(last=False)
    return samples.copy()


_audio: OrderedDict[tuple[Path, int, int, int], np.ndarray] = OrderedDict()
_audio_lock = threading.Lock()
_AUDIO_KEPT = 3
"""Decoded tracks kept (a recording at two rates and a separate microphone file)."""


def _decode_audio(path: Path, sample_rate: int) -> np.ndarray:
    import av  # deferred: PyAV loads only when media is read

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
