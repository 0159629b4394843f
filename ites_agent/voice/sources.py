"""Audio in: what the voice loop listens to (a microphone, a recording, pushed chunks).

Why one small interface: the app listens to a microphone, the headless runner to a script's
WAV replies, the tests and benchmarks to synthesized recordings, the live driver to the audio
its camera source delivers. The loop needs only `chunks()`: 16 kHz mono float32 blocks of a
contiguous stream (stream time = samples seen / 16 kHz), ending when the audio ends.

`room` says whether the audio goes on while the agent speaks. A microphone and a recording
of a room do (the agent's voice takes stream time: echo gating and barge-in act on it); a
recording of replies, one after another, does not: it waits for each question, as the old
scripted microphone did.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from ites_agent.speech.audio import RATE, StreamResampler, resample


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


class PushedAudio:
    """Audio another thread pushes (the live driver's capture loop), as a source.

    `push(samples, rate)` takes chunks at any rate (one streaming resampler per rate);
    `close()` ends the stream. `chunks()` blocks until audio comes.
    """

    room = True

    def __init__(self, max_queue: int = 2048) -> None:
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=max_queue)
        self._resamplers: dict[int, StreamResampler] = {}
        self._lock = threading.Lock()

    def push(self, samples: np.ndarray, sample_rate: int) -> None:
        """One chunk from the capture thread (dropped, oldest first, when nobody listens)."""
        rate = int(sample_rate)
        with self._lock:
            if rate not in self._resamplers:
                self._resamplers[rate] = StreamResampler(rate)
            x = self._resamplers[rate].process(samples)
        while True:
            try:
                self._queue.put_nowait(x)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                except queue.Empty:
                    pass

    def close(self) -> None:
        """No more audio: `chunks()` ends once the queue is read."""
        self._queue.put(None)

    def chunks(self) -> Iterator[np.ndarray]:
        """Chunks as they are pushed, until `close()`."""
        while True:
            chunk = self._queue.get()
            if chunk is None:
                return
            yield chunk

    def drain(self) -> None:
        """Forget the chunks queued so far."""
        while True:
            try:
                chunk = self._queue.get_nowait()
            except queue.Empty:
                return
            if chunk is None:
                self._queue.put(None)
                return


__all__ = ["AudioSource", "PushedAudio", "Recording", "is_room"]
