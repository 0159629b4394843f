"""Capture: what the agent is shown (an Azure Kinect, a webcam with a microphone, or recorded
files played as a camera) and the recorder that keeps it in the session folder.

`make_source(spec)` picks the source from the `--source` text: `kinect`, `kinect:N`, `webcam`,
`webcam:N`, a video file, an Azure Kinect `.mkv`, or a recording folder written by the
recorder. `open_source_or_fail(spec)` also opens it, so a missing device is reported (a
one-line `DeviceNotFound` saying what was looked for) before any window or model loads.
Importing this package imports no device library; each source loads its own when it opens.
"""

from __future__ import annotations

from pathlib import Path

from ites_agent.capture.base import (
    AudioChunk,
    FramePacket,
    Intrinsics,
    Packet,
    PacketBuffer,
    SlotClock,
    Source,
)
from ites_agent.errors import DeviceNotFound, MediaError

__all__ = [
    "AudioChunk",
    "FramePacket",
    "Intrinsics",
    "Packet",
    "PacketBuffer",
    "SlotClock",
    "Source",
    "make_source",
    "open_source_or_fail",
    "parse_spec",
]


def parse_spec(spec: str) -> tuple[str, int | None]:
    """(`kinect` | `webcam` | `file`, device index or None) of a `--source` text."""
    text = (spec or "").strip()
    lower = text.lower()
    for kind in ("kinect", "webcam"):
        if lower == kind:
            return kind, None
        if lower.startswith(kind + ":"):
            rest = text[len(kind) + 1 :]
            if rest.isdigit():
                return kind, int(rest)
            if not Path(text).exists():
                raise DeviceNotFound(f"--source {text}: the device number must be an integer")
    if not text:
        raise DeviceNotFound("--source is empty: give kinect, webcam, webcam:N or a FILE")
    return "file", None


def _is_kinect_recording(path: Path) -> bool:
    """Whether libk4arecord opens `path` (an Azure Kinect MKV rather than any Matroska file)."""
    from ites_agent.capture.devices import quiet_k4a_log, quiet_stderr

    quiet_k4a_log()
    try:
        with quiet_stderr():
            from pyk4a import PyK4APlayback

            playback = PyK4APlayback(path)
            playback.open()
            try:
                config = playback.configuration
            finally:
                playback.close()
        # libk4arecord opens any Matroska file; a Kinect recording has its COLOR track
        return bool(config["color_track_enabled"])
    except Exception:  # not a k4a recording, or pyk4a unusable here
        return False


def make_source(spec: str, settings=None, **options) -> Source:
    """The (unopened) source `spec` names; `options` go to a file source (start_s, stop_s,
    realtime, speed, audio, depth, intrinsics).

    A recording folder (a session's `recording/` or the session folder itself) plays its
    `color.mkv` with `audio.wav`, `depth.npy` and `intrinsics.json`.
    """
    from ites_agent.config import get_settings

    settings = settings or get_settings()
    kind, index = parse_spec(spec)
    if kind == "kinect":
        from ites_agent.capture.kinect import KinectSource

        return KinectSource(index, settings=settings)
    if kind == "webcam":
        from ites_agent.capture.webcam import WebcamSource

        return WebcamSource(index, settings=settings)
    cap = settings.capture
    file_options = {
        "realtime": cap.realtime, "sample_rate": cap.sample_rate, "chunk_s": cap.audio_chunk_s,
        "buffer_frames": cap.buffer_frames, "settings": settings,
    }
    file_options.update(options)
    path = Path(spec).expanduser()
    if path.is_dir():
        from ites_agent.capture.files import FileSource
        from ites_agent.capture.recorder import open_recording_files

        files = open_recording_files(path)
        file_options.setdefault("audio", files.audio)
        file_options.setdefault("depth", files.depth)
        file_options.setdefault("intrinsics", files.intrinsics)
        return FileSource(files.video, use_video_audio=False, **file_options)
    if not path.exists():
        raise MediaError(path, "file not found (and not kinect, webcam or webcam:N)")
    if path.suffix.lower() == ".mkv" and _is_kinect_recording(path):
        from ites_agent.capture.kinect import KinectPlayback

        file_options.pop("depth", None)
        file_options.pop("intrinsics", None)
        return KinectPlayback(path, **file_options)
    from ites_agent.capture.files import FileSource

    return FileSource(path, **file_options)


def open_source_or_fail(spec: str, settings=None, **options) -> Source:
    """`make_source(spec)` opened; raises a one-line `DeviceNotFound` (no camera, no Kinect, no
    microphone: says what was looked for) or `MediaError` (a bad file) within seconds."""
    source = make_source(spec, settings, **options)
    try:
        source.open()
    except BaseException:
        source.close()
        raise
    return source
