"""Capture: what the agent is shown (an Azure Kinect, a webcam with a microphone, or recorded
files played as a camera) and the recorder that keeps it in the session folder.

`make_source(spec)` picks the source from the `--source` text through one registry of source
kinds (`SOURCES`: name -> factory): `kinect`, `kinect:N`, `webcam`, `webcam:N`,
`replay:FILE` (a recording played in real time as a live camera and microphone, see
`capture.replay`), or a bare FILE (a video, an Azure Kinect `.mkv`, or a recording folder
written by the recorder). `open_source_or_fail(spec)` also opens it, so a missing device is
reported (a one-line `DeviceNotFound` saying what was looked for) before any window or model
loads. Importing this package imports no device library; each source loads its own when it
opens. Capture knows nothing of the dialogue: drivers (`ites_agent.drivers`) consume sources.
"""

from __future__ import annotations

from collections.abc import Callable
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
from ites_agent.capture.kinect import KinectSource
from ites_agent.capture.replay import recorded_source, replay_source
from ites_agent.capture.webcam import WebcamSource
from ites_agent.config import Settings
from ites_agent.errors import DeviceNotFound

__all__ = [
    "AudioChunk",
    "FramePacket",
    "Intrinsics",
    "LIVE_KINDS",
    "Packet",
    "PacketBuffer",
    "SOURCES",
    "SlotClock",
    "Source",
    "make_source",
    "open_source_or_fail",
    "parse_spec",
]

#: A source factory: (the text after `kind:` -- a device index, a path or None -- the
#: settings, options) -> an unopened Source.
SourceFactory = Callable[..., Source]

#: Kinds whose `:N` suffix is a device index.
_DEVICE_KINDS = ("kinect", "webcam")


def _kinect(arg, settings, **options) -> Source:
    return KinectSource(arg, settings=settings)


def _webcam(arg, settings, **options) -> Source:
    return WebcamSource(arg, settings=settings)


def _file(arg, settings, **options) -> Source:
    return recorded_source(Path(arg), settings, **options)


def _replay(arg, settings, **options) -> Source:
    return replay_source(Path(arg), settings, **options)


#: Every kind of source by name: `--source NAME[:ARG]` (a bare path is `file`).
SOURCES: dict[str, SourceFactory] = {
    "kinect": _kinect,
    "webcam": _webcam,
    "file": _file,
    "replay": _replay,
}

#: Kinds that show what happens now, or a recording as if it happened now: `ites teach`
#: runs these as live stop-and-go teaching.
LIVE_KINDS = ("kinect", "webcam", "replay")


def parse_spec(spec: str) -> tuple[str, int | str | None]:
    """(kind, argument) of a `--source` text: the kind names a `SOURCES` entry; the argument is
    a device index (or None) for `kinect`/`webcam`, the path for `replay:` and a bare FILE."""
    text = (spec or "").strip()
    lower = text.lower()
    if not text:
        raise DeviceNotFound("--source is empty: give kinect, webcam, webcam:N, replay:FILE "
                             "or a FILE")
    for kind in _DEVICE_KINDS:
        if lower == kind:
            return kind, None
        if lower.startswith(kind + ":"):
            rest = text[len(kind) + 1 :]
            if rest.isdigit():
                return kind, int(rest)
            if not Path(text).exists():
                raise DeviceNotFound(f"--source {text}: the device number must be an integer")
    if lower.startswith("replay:") and not Path(text).exists():
        rest = text[len("replay:") :].strip()
        if not rest:
            raise DeviceNotFound("--source replay: needs a recording: replay:FILE or "
                                 "replay:FOLDER")
        return "replay", rest
    return "file", text


def make_source(spec: str, settings: Settings | None = None, **options) -> Source:
    """The (unopened) source `spec` names; `options` go to a recorded source (start_s, stop_s,
    realtime, speed, audio, depth, intrinsics; see `capture.replay.recorded_source`).
    `settings`: the command's (None: the built-in ones)."""
    kind, arg = parse_spec(spec)
    return SOURCES[kind](arg, settings, **options)


def open_source_or_fail(spec: str, settings: Settings | None = None, **options) -> Source:
    """`make_source(spec)` opened; raises a one-line `DeviceNotFound` (no camera, no Kinect, no
    microphone: says what was looked for) or `MediaError` (a bad file) within seconds."""
    source = make_source(spec, settings, **options)
    try:
        source.open()
    except BaseException:
        source.close()
        raise
    return source
