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
from typing import Any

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
    info = _probe(path)
    keys = _key_frames(path, info.n_frames)
    with _stores_lock:
        _known_keys[(path, _size, _mtime_ns)] = keys
    return info


_known_keys: dict[tuple[Path, int, int], dict[int, int]] = {}
"""Per file (path, size, modification time): its key frames, decoded index -> timestamp, as
`_key_frames` read them when the file was probed; a new `FrameStore` of the file starts with
them."""


def _key_frames(path: Path, n_frames: int) -> dict[int, int]:
    """The key frames of the video's packets (decoded index -> timestamp), read without
    decoding; empty when the packets are not one a frame (their count is not `n_frames`, the
    decoded count), since then a packet's place in time is no frame index.

    Why: a frame store learns key frames only by decoding through them, so its first reads of
    a video, far apart, decoded from the start or from where it stood (up to a key-frame
    interval, 133 frames on the demos, for each); knowing them, it seeks to the one before.
    A seek is checked all the same: the first frame after it must carry the key's timestamp.
    """
    import av  # deferred: PyAV loads only when media is read

    stamps: list[int] = []
    keys: list[int] = []
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            for packet in container.demux(stream):
                if packet.pts is None or packet.size == 0:
                    continue  # the demuxer's flush packet
                stamps.append(int(packet.pts))
                if packet.is_keyframe:
                    keys.append(int(packet.pts))
    except (av.error.FFmpegError, OSError, IndexError):
        return {}
    if len(stamps) != n_frames or len(set(stamps)) != n_frames:
        return {}
    index = {stamp: i for i, stamp in enumerate(sorted(stamps))}
    return {index[k]: k for k in keys}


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


FRAME_CACHE_BYTES = 64 * 2**20
"""Decoded frames kept per process: about 3 s of BGR frames at 640x360, twice that of frames
only passed on the way (kept as decoded). A window, not the video: a store seeks back to a key
frame for what it no longer holds, so the cost of a miss is at most one key-frame interval of
decoding.

Why 64 MB (192 MB until session 8): the process grew with the recording far beyond the window
itself. A ten-minute recording (`benchmarks/encode.py --rounds 7`, 615 s) peaked at 2097 MB
with 192 MB, climbing ~17 MB/s through stage 2's hand search, and at 1483 MB with 64 MB (stage
2 alone on it: 1683 MB at 192, 938 MB at 16, no slower). What beyond the counted bytes grows is
not found (PyAV's plane sizes are right for held frames; `MALLOC_ARENA_MAX=2` took 170 MB off).
The demos pay 2-7 % more CPU for the re-decoding (ABAB, 192 -> 64 MB: place 14.5 -> 14.7-15.8
s, shelf 19.2 -> 19.5-20.4 s, throw 11.3 -> 12.1-12.2 s) and peak 100-150 MB lower (1.1 GB)."""


class _Cursor:
    """One decoder open on a store's file, and where it is (the next frame it decodes)."""

    def __init__(self) -> None:
        self.container = None
        self.decoder: Iterator | None = None
        self.stream = None
        self.position = 0
        self.resumed_at: int | None = None
        """The timestamp the first frame after a seek must carry (None: no seek pending)."""
        self.busy = False
        self.used = 0
        """When it was last lent (the store's counter), to re-place the least recently used."""

    def release(self) -> None:
        if self.container is not None:
            self.container.close()
        self.container = self.decoder = self.stream = None
        self.position = 0


class FrameStore:
    """The decoded frames of one video, a window of them kept for the readers that come back.

    Why: encoding a demonstration asks for frames of one video many times (each segment's
    boundaries and hand path, the laterality vote, the marker search, pose seeds), often from
    two threads. The store decodes forward from where a reader last stopped, keeping the
    frames it decodes while fewer than `max_bytes` are held (then the least recently used go).
    For a frame behind every decoder that it no longer holds, or far ahead of them, it seeks
    to the nearest key frame before it that an earlier pass saw, and decodes forward from there.

    Why up to `CURSORS` decoders: the threads finding hands read the video forward each from
    its own place (one the segments' ends, one their paths; stage 2's workers a segment each),
    and one decoder shared between them seeked back at every turn: shelf.webm's 932 frames
    were decoded 4679 times, half an encoding's decoding. Each reader now takes the decoder
    that reaches its frame soonest, and two decoders run at once.

    Why PyAV with key frames learnt while decoding: webm seeks inexactly by time, so an index
    must come from counting decoded frames; a key frame seen at decoded index k, with its
    timestamp, is a place the count can resume from exactly (the first frame decoded after a
    seek must carry that timestamp, else the store decodes from the start). PyAV's BGR frames
    are OpenCV's byte for byte (both convert with FFmpeg's swscale), so indices and pixels
    match `iter_frames`; a frame decoded from a key frame is the frame decoded from the start,
    whichever decoder decoded it.
    """

    SEEK_AHEAD = 64
    """Frames ahead beyond which a known key frame nearer the target is sought rather than
    decoded through."""
    CURSORS = 3
    """Decoders open at most (the hands' threads and the main thread's reads)."""

    def __init__(self, path: str | Path, max_bytes: int = FRAME_CACHE_BYTES) -> None:
        self.path = Path(path)
        self.max_bytes = int(max_bytes)
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()
        """Frames a reader asked for, least recently used first."""
        self._passed: OrderedDict[int, tuple[Any, int]] = OrderedDict()
        """Frames decoded on the way to an asked one, as the decoder gave them (PyAV frames,
        YUV 4:2:0, half of BGR's bytes) with their size, kept while there is room; the first
        to go when an asked frame needs it. Converted when asked for: the same swscale
        conversion of the same frame, so the same bytes as converting at once."""
        self._bytes = 0
        self._cursors: list[_Cursor] = []
        self._lent = 0
        self._keys: dict[int, int] = {}
        """Decoded index -> timestamp of the key frames seen (places to resume from)."""
        self._end: int | None = None
        """Frame count, once a pass reached the end of the file."""
        self._lock = threading.Lock()
        self._free = threading.Condition(self._lock)
        self.decoded = 0
        """Frames decoded so far (benchmarks and tests read it)."""
        self.seeks = 0
        """Seeks to a key frame so far (tests read it)."""

    def read(self, indices: Iterable[int]) -> dict[int, np.ndarray]:
        """The frames at `indices` that exist, decoding what is not held."""
        wanted = sorted({int(i) for i in indices if int(i) >= 0})
        out: dict[int, np.ndarray] = {}
        with self._lock:
            if self._end is not None:
                wanted = [i for i in wanted if i < self._end]
            for i in wanted:
                frame = self._held(i)
                if frame is not None:
                    out[i] = frame
            missing = [i for i in wanted if i not in out]
        for run in _runs(missing, self.SEEK_AHEAD):
            with self._lock:
                if self._end is not None:
                    run = [i for i in run if i < self._end]
                held = {i: f for i in run if (f := self._held(i)) is not None}
                out.update(held)
                run = [i for i in run if i not in held]
                if not run:
                    continue
                cursor = self._lend(run[0])
            try:
                out.update(self._decode_through(cursor, run))
            finally:
                with self._lock:
                    cursor.busy = False
                    self._free.notify()
        return out

    def close(self) -> None:
        """Drop the frames and the open decoders."""
        with self._lock:
            for cursor in self._cursors:
                cursor.release()
            self._cursors = []
            self._frames.clear()
            self._passed.clear()
            self._bytes = 0

    def _lend(self, target: int) -> _Cursor:
        """The idle decoder that reaches `target` soonest (called with the lock held; waits
        while every decoder is busy): one at or a little before it, else a new one while
        fewer than `CURSORS` are open, else the least recently used, to seek."""
        while True:
            idle = [c for c in self._cursors if not c.busy]
            ahead = [c for c in idle if c.container is not None and self._reaches(c, target)]
            if ahead:
                cursor = max(ahead, key=lambda c: c.position)
            elif len(self._cursors) < self.CURSORS:
                cursor = _Cursor()
                self._cursors.append(cursor)
            elif idle:
                cursor = min(idle, key=lambda c: c.used)
            else:
                self._free.wait()
                continue
            self._lent += 1
            cursor.busy, cursor.used = True, self._lent
            return cursor

    def _reaches(self, cursor: _Cursor, target: int) -> bool:
        """Whether `cursor` gets to `target` by decoding forward rather than by a seek: it is
        at or before it, and near it or with no known key frame between."""
        if cursor.position > target:
            return False
        if target - cursor.position <= self.SEEK_AHEAD:
            return True
        return not any(cursor.position < k <= target for k in self._keys)

    def _open(self, cursor: _Cursor) -> None:
        import av  # deferred: PyAV loads only when frames are read

        if not self.path.exists():
            raise MediaError(self.path, "file not found")
        if self.path.is_dir():
            raise MediaError(self.path, "is a folder, not a video")
        try:
            cursor.container = av.open(str(self.path))
        except (av.error.FFmpegError, OSError, UnicodeDecodeError):
            raise MediaError(self.path, "not a video OpenCV can decode") from None
        if not cursor.container.streams.video:
            cursor.container.close()
            cursor.container = None
            raise MediaError(self.path, "not a video OpenCV can decode")
        cursor.stream = cursor.container.streams.video[0]
        cursor.stream.thread_type = "AUTO"
        cursor.decoder = iter(cursor.container.decode(cursor.stream))
        cursor.position = 0

    def _reopen(self, cursor: _Cursor) -> None:
        cursor.release()
        self._open(cursor)

    def _start_for(self, cursor: _Cursor, target: int) -> None:
        """Put the decoder at or before `target`: where it is, a known key frame, or frame 0."""
        with self._lock:
            if cursor.container is not None and self._reaches(cursor, target):
                return
            key = max((k for k in self._keys if k <= target), default=None)
            stamp = self._keys.get(key) if key is not None else None
        if key is None or key == 0 or stamp is None:
            self._reopen(cursor)
            return
        import av  # deferred: PyAV loads only when media is read

        if cursor.container is None:
            self._open(cursor)
        try:
            cursor.container.seek(stamp, stream=cursor.stream, backward=True, any_frame=False)
        except av.error.FFmpegError:  # a file that cannot seek is decoded from its start
            with self._lock:
                self._keys = {}
            self._reopen(cursor)
            return
        cursor.decoder = iter(cursor.container.decode(cursor.stream))
        cursor.position = key
        cursor.resumed_at = stamp
        with self._lock:
            self.seeks += 1

    @staticmethod
    def _next(cursor: _Cursor):
        """The next decoded frame, or None at the end (a damaged tail ends the video there)."""
        import av  # deferred: PyAV loads only when media is read

        try:
            return next(cursor.decoder)
        except StopIteration:
            return None
        except av.error.FFmpegError:
            return None

    def _decode_through(self, cursor: _Cursor, missing: list[int]) -> dict[int, np.ndarray]:
        """Decode with `cursor` up to the last of `missing` from the best start for the first
        of them; returns those frames (kept or not) it passed."""
        cursor.resumed_at = None
        self._start_for(cursor, missing[0])
        targets = set(missing)
        got: dict[int, np.ndarray] = {}
        while cursor.position <= missing[-1]:
            index = cursor.position
            frame = self._next(cursor)
            if cursor.resumed_at is not None:
                if frame is None or frame.pts != cursor.resumed_at:
                    # the seek landed elsewhere: count from the start instead
                    with self._lock:
                        self._keys = {k: v for k, v in self._keys.items() if k == 0}
                    self._reopen(cursor)
                    cursor.resumed_at = None
                    continue
                cursor.resumed_at = None
            if frame is None:
                cursor.release()
                if index == 0:
                    raise MediaError(self.path, "has no video frames")
                with self._lock:
                    self._end = index
                break
            with self._lock:
                if frame.key_frame and frame.pts is not None:
                    self._keys[index] = int(frame.pts)
                self.decoded += 1
                # frames on the way are kept as decoded while there is room; when full, or
                # already held, they are only decoded
                if index not in targets:
                    size = sum(plane.buffer_size for plane in frame.planes)
                    if (index not in self._frames and index not in self._passed
                            and self._bytes + size <= self.max_bytes):
                        self._passed[index] = (frame, size)
                        self._bytes += size
            cursor.position += 1
            if index not in targets:
                continue
            image = _bgr(frame)
            got[index] = image
            with self._lock:
                self._keep(index, image)
        return got

    def _held(self, index: int) -> np.ndarray | None:
        """Frame `index` if held (called with the lock held); asked for now, so it counts as
        an asked frame from here on."""
        frame = self._frames.get(index)
        if frame is not None:
            self._frames.move_to_end(index)
            return frame
        passed = self._passed.pop(index, None)
        if passed is None:
            return None
        self._bytes -= passed[1]
        image = _bgr(passed[0])
        self._keep(index, image)
        return image

    def _keep(self, index: int, frame: np.ndarray) -> None:
        """Hold `frame` (called with the lock held). Room is made by dropping the frames only
        passed first, then the least recently asked for.

        Why asked frames stay longest: an encoding asks for a few hundred frames of a video
        (shelf.webm: 194 of 932), again and again from the prefetch, the laterality vote and
        each segment's extraction; when the frames merely passed on the way pushed them out,
        every return decoded from a key frame again (4137 frames decoded for shelf)."""
        if index in self._frames:
            return
        while self._bytes + frame.nbytes > self.max_bytes and (self._passed or self._frames):
            if self._passed:
                self._bytes -= self._passed.popitem(last=False)[1][1]
            else:
                self._bytes -= self._frames.popitem(last=False)[1].nbytes
        self._frames[index] = frame
        self._bytes += frame.nbytes


def _bgr(frame) -> np.ndarray:
    """A decoded PyAV frame as a read-only BGR array (OpenCV's bytes, see `FrameStore`)."""
    image = frame.to_ndarray(format="bgr24")
    image.flags.writeable = False
    return image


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
            store._keys.update(_known_keys.get(key, {}))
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
    while True:
        with _audio_lock:
            held = _audio.get(key)
            if held is not None:
                _audio.move_to_end(key)
                return held.copy()
            pending = _audio_decoding.get(key)
            if pending is None:  # this caller decodes; one asking meanwhile waits for it
                done = _audio_decoding[key] = threading.Event()
                break
        pending.wait()  # then held, or that decode failed and this caller tries itself
    try:
        samples = _decode_audio(path, sample_rate)
        with _audio_lock:
            _audio[key] = samples
            while len(_audio) > _AUDIO_KEPT:
                _audio.popitem(last=False)
    finally:
        with _audio_lock:
            _audio_decoding.pop(key, None)
        done.set()
    return samples.copy()


def read_audio_ahead(path: str | Path, sample_rate: int = 16000) -> threading.Thread:
    """Decode the track into `read_audio`'s store on a background thread, now; a failure is
    left for the caller's own `read_audio` to raise.

    Why: the input checks count the video's frames (a whole decode, native) before they read
    the audio; decoding both at once takes the shorter off the start-up's critical path."""

    def run() -> None:
        try:
            read_audio(path, sample_rate)
        except Exception:  # noqa: BLE001 - the caller's own read reports it
            return

    thread = threading.Thread(target=run, name="ites-audio-ahead", daemon=True)
    thread.start()
    return thread


_audio: OrderedDict[tuple[Path, int, int, int], np.ndarray] = OrderedDict()
_audio_lock = threading.Lock()
_audio_decoding: dict[tuple[Path, int, int, int], threading.Event] = {}
"""The tracks being decoded now, by key, so that a second reader waits instead of decoding
the same track again (the input checks and the early hearing read it at once)."""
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
