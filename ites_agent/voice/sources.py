"""Audio in: what the voice loop reads (a microphone, a recording).

Why one small interface: the app listens to a microphone, the headless runner to a script's
WAV replies, the tests and benchmarks to synthesized recordings. (The live driver's audio
comes with its camera's frames: it pushes it into the loop, `VoiceLoop.push`.) The loop
needs only `chunks()`: 16 kHz mono float32 blocks of a contiguous stream (stream time =
samples seen / 16 kHz), ending when the audio ends.

`room` says whether the audio goes on while the agent speaks. A microphone and a recording
of a room do (the agent's voice takes stream time: echo gating and barge-in act on it); a
recording of replies, one after another, does not: it waits for each question, as the old
scripted microphone did.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from ites_agent.speech.audio import RATE, resample


@runtime_checkable
class AudioSource(Protocol):
    """A stream of 16 kHz mono float32 chunks (`speech.microphone.Microphone` is one)."""

    def chunks(self) -> Iterator[np.ndarray]:
        """The stream's chunks as they come; ends when the audio ends."""
        ...


def is_room(source: object) -> bool:
    """Whether `source`'s audio goes on while the agent speaks (see the module docstring)."""
    return bool(getattr(source, "room", True))


class Recording:
    """A recording played as a microphone: `chunks()` goes on where the last turn stopped.

    `room=False` (a recording of replies): the agent's voice takes no time of it. `realtime`
    paces the chunks as a live microphone would (for the app's tests and demos).
    """

    def __init__(self, samples: np.ndarray, sample_rate: int = RATE, *, chunk_s: float = 0.032,
                 room: bool = True, realtime: bool = False) -> None:
        self.samples = resample(samples, sample_rate)
        self.chunk = max(1, int(chunk_s * RATE))
        self.room = room
        self.realtime = realtime
        self.position = 0
        self.clock: float | None = None
        """With `realtime`: the wall time (perf_counter) at which stream time 0 was, so that
        stream time t is due at `clock + t`."""

    @classmethod
    def from_wav(cls, path: str | Path, **options) -> Recording:
        """A WAV (or any audio file `media.read_audio` reads) as the source."""
        from ites_agent import media  # deferred: media loads the video decoders (~0.2 s)

        return cls(media.read_audio(Path(path), RATE), RATE, **options)

    @property
    def time_s(self) -> float:
        """Stream time of the next chunk."""
        return self.position / RATE

    def chunks(self) -> Iterator[np.ndarray]:
        """The rest of the recording, chunk by chunk (ends with the recording). With
        `realtime` each chunk comes when a microphone would have it complete: not before,
        and at once when the reader is late (a microphone's queue does not wait either)."""
        if self.realtime:
            self.clock = time.perf_counter() - self.position / RATE
        while self.position < len(self.samples):
            chunk = self.samples[self.position:self.position + self.chunk]
            self.position += len(chunk)
            if self.clock is not None:
                time.sleep(max(0.0, self.clock + self.position / RATE - time.perf_counter()))
            yield chunk

    def drain(self) -> None:
        """A recording holds no queued audio: nothing to drop."""


__all__ = ["AudioSource", "Recording", "is_room"]
