"""Reading recorded media: video frames through OpenCV, the audio track through PyAV.

Why two libraries: OpenCV decodes frames fast and is already here for MediaPipe, but it does
not expose audio; PyAV decodes the Opus/AAC track of webm/mp4/mkv without a system ffmpeg.
Every failure is a `MediaError` naming the file and what is wrong with it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ites_agent.errors import MediaError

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
        return self.n_frames / self.fps if self.fps else 0.0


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
    """Frame rate, frame count and size; the count is decoded, not trusted from the header."""
    path = Path(path)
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


def read_frames(path: str | Path, indices: list[int]) -> dict[int, np.ndarray]:
    """The frames at `indices` (in one sequential pass); missing indices are left out."""
    wanted = sorted(set(int(i) for i in indices if i >= 0))
    if not wanted:
        return {}
    out: dict[int, np.ndarray] = {}
    targets = set(wanted)
    for index, frame in iter_frames(path, 0, wanted[-1] + 1):
        if index in targets:
            out[index] = frame
    return out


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
    """Write mono float samples as 16-bit PCM WAV (no extra dependency: the stdlib `wave`)."""
    import wave

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pcm = (np.clip(np.asarray(samples, dtype=np.float32), -1.0, 1.0) * 32767).astype("<i2")
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(sample_rate))
        w.writeframes(pcm.tobytes())
    return path
