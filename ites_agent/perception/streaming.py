"""The live stop detector: frames in, "hand stopped" / "moving again" out, for live teaching.

It is the offline `ites` method run one frame at a time: the same `MotionMeter`, the same causal
`StillnessTracker` and the same `PauseAssembler`, so a recording fed frame by frame gives the
offline decisions. Three events come out:
- `HandStopped(frame, t)`: the hand has been still since `frame` (reported about 0.2 s after it,
  so the agent can prompt for the instruction).
- `HandMoving(frame, t)`: the hand moves again since `frame` (reported about 0.1 s after it;
  0.3 s while the user is still speaking, because a gesture during an instruction is no move).
- `PauseFound(pause, t)`: the final decision on a still stretch, once the movement after it has
  lasted `min_move_s`: `pause.instruction` says whether it begins a segment (speech in it, or long
  enough), exactly as the offline detector decides.

Speech comes in through `push_speech(active, t)` from a live VAD (`speech.vad.StreamingVad`),
in seconds of the same clock as the frames (frame index / fps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ites_agent.config import SegmentationSettings
from ites_agent.perception.motion import MotionMeter
from ites_agent.perception.stops import Pause, PauseAssembler, StillnessTracker, speaking_frames


@dataclass(frozen=True)
class HandStopped:
    """The hand is still since `frame` (`t` seconds); decided at frame `decided_frame`."""

    frame: int
    t: float
    decided_frame: int = 0


@dataclass(frozen=True)
class HandMoving:
    """The hand moves again since `frame` (`t` seconds), ending the still stretch `pause`."""

    frame: int
    t: float
    pause: tuple[int, int] = (0, 0)
    decided_frame: int = 0


@dataclass(frozen=True)
class PauseFound:
    """Final decision on a still stretch: `pause.instruction` tells whether it is a stop."""

    pause: Pause
    t: float


Event = HandStopped | HandMoving | PauseFound


def _settings(settings: SegmentationSettings | None) -> SegmentationSettings:
    """The caller's settings; the defaults when it passes none (never the global settings)."""
    return settings if settings is not None else SegmentationSettings()


class StreamingStopDetector:
    """Feed frames with `push(frame_bgr)` and speech with `push_speech(active, t)`.

    `frame_shape` is (height, width[, channels]). Frame numbers in events count from the first
    frame pushed. `finish()` closes the stream (a still stretch left open is no stop).
    """

    def __init__(
        self,
        fps: float,
        frame_shape: tuple[int, ...],
        settings: SegmentationSettings | None = None,
    ) -> None:
        self.fps = float(fps)
        self.settings = _settings(settings)
        self.meter = MotionMeter(
            frame_shape, window_px_at_720p=self.settings.window_px_at_720p, compensate=True
        )
        self.tracker = StillnessTracker(self.fps, self.settings)
        self.assembler = PauseAssembler(self.tracker, self.settings)
        self._pushed = 0
        self._last_value = 0.0
        self._speaking = False
        self._speech_start: float | None = None
        self._speech: list[tuple[float, float]] = []
        self.pauses: list[Pause] = []
        """Every judged still stretch so far (instruction or not)."""
        self.signal: list[float] = []
        """The motion value of each frame (aligned like the offline signal)."""

    # ------------------------------------------------------------------ speech

    def push_speech(self, active: bool, t: float) -> None:
        """Speech started (`active`) or stopped at `t` seconds."""
        if active and not self._speaking:
            self._speech_start = float(t)
        elif not active and self._speaking and self._speech_start is not None:
            self._speech.append((self._speech_start, float(t)))
            self._speech_start = None
        self._speaking = bool(active)

    def speech_so_far(self) -> list[tuple[float, float]]:
        """Speech intervals known now (an ongoing one ends at the current frame)."""
        out = list(self._speech)
        if self._speaking and self._speech_start is not None:
            out.append((self._speech_start, max(self._speech_start, self._pushed / self.fps)))
        return out

    # ------------------------------------------------------------------ frames

    def push(self, frame_bgr: np.ndarray, limited_range: bool = False) -> list[Event]:
        """One video frame (BGR, or a luma plane as `motion.luma_frames` gives it with its
        `limited_range`); returns the events decided on it."""
        return self.push_value(self.meter.push(frame_bgr, limited_range))

    def push_value(self, value: float) -> list[Event]:
        """One motion value as `MotionMeter.push` returns it (for replaying a signal)."""
        self._pushed += 1
        if self._pushed <= self.meter.delay:
            return []  # the first value has no previous frame; the meter's delay is absorbed here
        self._last_value = float(value)
        return self._step(float(value))

    def _step(self, value: float) -> list[Event]:
        self.signal.append(value)
        events: list[Event] = []
        for ev in self.tracker.push(value, self._speaking):
            if ev.kind == "stopped":
                events.append(HandStopped(ev.frame, ev.frame / self.fps, ev.decided_at))
            elif ev.pause is not None:
                self.assembler.closed(ev.pause)
                span = (ev.pause.start, ev.pause.end)
                events.append(HandMoving(ev.frame, ev.frame / self.fps, span, ev.decided_at))
        for pause in self.assembler.tick(self.tracker.t - self.tracker.lag, self.speech_so_far()):
            self.pauses.append(pause)
            events.append(PauseFound(pause, self.tracker.t / self.fps))
        return events

    def finish(self) -> list[Event]:
        """End of the stream; returns the last decisions."""
        events: list[Event] = []
        if self._pushed > self.meter.delay:
            for _ in range(self.meter.delay):  # the offline signal repeats its last value
                events += self._step(self._last_value)
        if self._speaking and self._speech_start is not None:
            self.push_speech(False, self._pushed / self.fps)
        for pause in self.assembler.finish(self.tracker.finish(), self.speech_so_far()):
            self.pauses.append(pause)
            events.append(PauseFound(pause, self.tracker.t / self.fps))
        return events

    @property
    def stops(self) -> list[int]:
        """Stop frames of the instruction pauses judged so far."""
        return [p.stop for p in self.pauses if p.instruction]

    @property
    def still(self) -> bool:
        """Whether the hand is still now."""
        return self.tracker.still


def replay(
    signal: np.ndarray,
    fps: float,
    speech: list[tuple[float, float]] | None = None,
    settings: SegmentationSettings | None = None,
) -> tuple[StreamingStopDetector, list[Event]]:
    """Run the live detector over an offline (aligned) motion signal, with speech switched on
    and off at the frames the offline detector sees it; for benchmarks and tests without
    decoding the video again. Returns the detector (its `pauses`, `stops`) and every event."""
    s = _settings(settings)
    detector = StreamingStopDetector(fps, (2, 2), s)
    talking = speaking_frames(speech if s.use_speech else None, fps, len(signal))
    events: list[Event] = list(detector.push_value(0.0))  # the meter's first, previous-less value
    was = False
    for i, value in enumerate(signal[: len(signal) - detector.meter.delay]):
        if talking[i] != was:
            detector.push_speech(bool(talking[i]), i / fps)
            was = bool(talking[i])
        events += detector.push_value(float(value))
    events += detector.finish()
    return detector, events
