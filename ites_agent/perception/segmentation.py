"""Cutting a recorded demonstration into segments, in one call: `segment_video`.

The video is decoded once for the motion signal (OpenCV); its audio track (PyAV), or a separate
audio file, gives the speech (silero-vad), the second signal of the `ites` method; the stops come
from `stops.detect_stops`, and the segments are the parts between consecutive stops
(docs/ARCHITECTURE.md, "Segments"):
- a still stretch before the first movement is no segment of its own: the first segment runs
  from frame 0 to the stop after the first movement, and its instruction is the speech in that
  opening stretch (its `pause`);
- a still stretch after the last movement is no stop, so the last segment runs to the end;
- each segment's `pause` is the still stretch that begins it, where its instruction is spoken.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ites_agent.config import SegmentationSettings
from ites_agent.errors import MediaError
from ites_agent.media import has_audio, read_audio
from ites_agent.perception.motion import motion_signal
from ites_agent.perception.stops import Pause, detect_stops
from ites_agent.sound.vad import VAD_RATE, speech_intervals

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Segment:
    """One step of the demonstration: frames `start_frame`..`end_frame` (a stop frame is the end
    of one segment and the start of the next), and `pause`, the frame range of the instruction
    pause that begins it ((0, 0) when the video begins with movement)."""

    index: int
    start_frame: int
    end_frame: int
    start_s: float
    end_s: float
    pause: tuple[int, int]


@dataclass
class SegmentationResult:
    """Everything the segmentation found in one video."""

    fps: float
    n_frames: int
    width: int
    height: int
    signal: np.ndarray
    """The motion signal, one value per frame (see `motion.py` for its units)."""
    stops: list[int]
    segments: list[Segment]
    speech: list[tuple[float, float]]
    """Speech intervals in seconds (empty without audio)."""
    method: str
    pauses: list[Pause] = field(default_factory=list)
    """One per stop: the pause it lies in."""
    candidates: list[Pause] = field(default_factory=list)
    """Every still stretch the detector considered, rejected ones included."""
    curve: np.ndarray | None = None
    """The filtered signal the detector decided on (for the plot)."""

    def to_json(self) -> dict:
        """`ites segment --json`: fps, n_frames, stops, segments; plus pauses, speech, method."""
        return {
            "fps": round(float(self.fps), 3),
            "n_frames": int(self.n_frames),
            "stops": [int(s) for s in self.stops],
            "segments": [[int(s.start_frame), int(s.end_frame)] for s in self.segments],
            "pauses": [[int(s.pause[0]), int(s.pause[1])] for s in self.segments],
            "speech": [[round(a, 3), round(b, 3)] for a, b in self.speech],
            "method": self.method,
        }


def segments_from_pauses(pauses: list[Pause], n_frames: int, fps: float) -> list[Segment]:
    """The segments between consecutive stops, following the rules of the module docstring."""
    if n_frames <= 0:
        return []
    last = n_frames - 1
    if pauses and pauses[0].start == 0:
        # the video opens still: that stretch is the first segment's pause, not a segment
        bounds = [0] + [p.stop for p in pauses[1:]] + [last]
        spans = [(p.start, p.end) for p in pauses]
    else:
        bounds = [0] + [p.stop for p in pauses] + [last]
        spans = [(0, 0)] + [(p.start, p.end) for p in pauses]
    segments = []
    for i, (a, b) in enumerate(zip(bounds, bounds[1:])):
        segments.append(
            Segment(
                index=i,
                start_frame=int(a),
                end_frame=int(b),
                start_s=round(a / fps, 3),
                end_s=round(b / fps, 3),
                pause=(int(spans[i][0]), int(spans[i][1])),
            )
        )
    return segments


def _speech_of(video: Path, audio: Path | None, use: bool) -> list[tuple[float, float]] | None:
    """Speech intervals from `audio` (required to have sound) or the video's own track."""
    if audio is not None:
        samples = read_audio(audio, VAD_RATE)  # MediaError when it has no audio track
        if len(samples) == 0:
            raise MediaError(audio, "audio track is empty")
    elif use and has_audio(video):
        samples = read_audio(video, VAD_RATE)
    else:
        if use:
            log.warning("%s: no audio track; finding stops from motion alone", video)
        return None
    return speech_intervals(samples, VAD_RATE)


def segment_video(
    video: str | Path,
    *,
    audio: str | Path | None = None,
    settings: SegmentationSettings | None = None,
    progress: Callable[[int], None] | None = None,
) -> SegmentationResult:
    """Find the stops of `video` and cut it into segments (see the module docstring).

    `audio`: a separate recording of the same demonstration (same start time); without it the
    video's own track is used when it has one. Raises `MediaError` for a file that is not a
    video, has no frames, or (when `audio` is given) has no audio.
    """
    if settings is None:
        settings = SegmentationSettings()  # the defaults, never the global settings (issue 14)
    video = Path(video)
    track = motion_signal(
        video,
        window_px_at_720p=settings.window_px_at_720p,
        compensate=settings.method == "ites",
        progress=progress,
    )
    speech = _speech_of(video, Path(audio) if audio is not None else None, settings.use_speech)
    detection = detect_stops(track.signal, track.fps, speech=speech, settings=settings)
    segments = segments_from_pauses(detection.pauses, track.n_frames, track.fps)
    return SegmentationResult(
        fps=track.fps,
        n_frames=track.n_frames,
        width=track.width,
        height=track.height,
        signal=track.signal,
        stops=detection.stops,
        segments=segments,
        speech=list(speech or []),
        method=detection.method,
        pauses=detection.pauses,
        candidates=detection.candidates,
        curve=detection.curve,
    )
