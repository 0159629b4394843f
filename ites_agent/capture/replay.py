"""A recording replayed as a live camera and microphone (`--source replay:FILE`).

Why: live stop-and-go teaching is the main use, and without this it needs a Kinect or a webcam in
front of a person. A replay releases the recording's frames at their time stamps and its audio
track as microphone chunks (each when its last sample would have been captured), with depth and
intrinsics when the recording has them, into the same ring buffer a camera fills: a reader that
falls behind loses the oldest frames, counted in `dropped`, exactly as with a device. So the live
driver, the recorder and the app take one path whatever shows the demonstration.

What can be replayed (`recorded_source` decides, also for a bare `--source FILE`):
- a video file, with its own audio track;
- a recording folder written by `capture.recorder` (or a session folder holding `recording/`):
  `color.mkv` with `audio.wav`, `depth.npy` and `intrinsics.json`;
- an Azure Kinect MKV (k4arecorder), through pyk4a playback, depth aligned to colour.

`speed` > 1 plays faster in real time (2 = twice as fast, for tests); time stamps stay those
of the recording, so frame numbers and annotations apply unchanged.

A replay is paced by its reader (`lossless`, the default): a file can wait where a camera
cannot, so a live driver that falls behind (a model answering, a loaded machine) loses no frame
and the stop detector sees every frame the batch encoder sees. Nothing is hidden by it: each
packet carries the host time a camera would have delivered it at (`host_t`), so the driver's
clock, and the delay from a stop to the agent's prompt, include how late the driver is
(`benchmarks/live.py` reports that lag). `lossless=False` (`--drop-late`) plays as a camera
does: the oldest frame is dropped when the reader falls behind, counted in `dropped`.
"""

from __future__ import annotations

from pathlib import Path

from ites_agent.capture.base import Source
from ites_agent.capture.devices import quiet_k4a_log, quiet_stderr
from ites_agent.capture.files import FileSource
from ites_agent.capture.kinect import KinectPlayback
from ites_agent.capture.recorder import open_recording_files
from ites_agent.config import CaptureSettings, Settings
from ites_agent.errors import MediaError


def is_kinect_recording(path: Path) -> bool:
    """Whether libk4arecord opens `path` (an Azure Kinect MKV rather than any Matroska file)."""
    quiet_k4a_log()
    try:
        with quiet_stderr():
            from pyk4a import PyK4APlayback  # deferred: optional; loads libk4a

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


def recorded_source(path: Path, settings: Settings | None, **options) -> Source:
    """The (unopened) source that plays the recording at `path`; `options` go to the source
    (start_s, stop_s, realtime, speed, audio, depth, intrinsics).

    Realtime pacing, audio rate, chunk length and the ring's size default to the capture
    settings (None: the built-in ones), so a recording is played with the buffers of a live
    device.
    """
    cap = settings.capture if settings is not None else CaptureSettings()
    file_options = {
        "realtime": cap.realtime, "sample_rate": cap.sample_rate, "chunk_s": cap.audio_chunk_s,
        "buffer_frames": cap.buffer_frames, "settings": settings,
    }
    file_options.update(options)
    path = Path(path).expanduser()
    if path.is_dir():
        files = open_recording_files(path)
        file_options.setdefault("audio", files.audio)
        file_options.setdefault("depth", files.depth)
        file_options.setdefault("intrinsics", files.intrinsics)
        return FileSource(files.video, use_video_audio=False, **file_options)
    if not path.exists():
        raise MediaError(path, "file not found (and not kinect, webcam or webcam:N)")
    if path.suffix.lower() == ".mkv" and is_kinect_recording(path):
        file_options.pop("depth", None)
        file_options.pop("intrinsics", None)
        return KinectPlayback(path, **file_options)
    return FileSource(path, **file_options)


def replay_source(path: Path, settings: Settings | None, speed: float = 1.0, lossless: bool = True,
                  **options) -> Source:
    """The recording at `path` as a live camera and microphone: always paced in real time (times
    `speed`), by its reader unless not `lossless` (see the module docstring), named
    `replay:PATH` in logs and on screen."""
    if not speed or speed <= 0:
        raise MediaError(path, f"--speed must be positive, got {speed}")
    options["realtime"] = True
    source = recorded_source(Path(path), settings, speed=float(speed), lossless=lossless,
                             **options)
    source.name = f"replay:{path}"
    return source
