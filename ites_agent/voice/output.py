"""Voice out: playing the agent's synthesized speech so that it can be cut short.

Why not `Speaker.speak`: it blocks until the sentence is over, and barge-in must stop a long
read-back when the user speaks a command, and the answer should start as soon as its first
sentence is synthesized. The loop synthesizes with the speaker a sentence at a time and plays
the pieces through a `Player` (`start` the first, `then` the next): `DevicePlayer` plays on
the output device without blocking and stops on `stop()`; `SilentPlayer` (no device:
headless runs, tests, a machine without sound) plays nothing. Either way the voice "lasts"
its duration on the audio source's stream clock, which is what echo gating and barge-in go
by.
"""

from __future__ import annotations

import logging
import queue
import threading
from typing import Protocol

import numpy as np

log = logging.getLogger(__name__)


class Player(Protocol):
    """Plays samples without blocking; `stop()` cuts them short."""

    def start(self, samples: np.ndarray, sample_rate: int) -> None:
        """Begin playing (returns at once), cutting short whatever plays."""
        ...

    def then(self, samples: np.ndarray, sample_rate: int) -> None:
        """Play these after what plays now (the next sentence, synthesized meanwhile)."""
        ...

    def stop(self) -> None:
        """Stop what is playing and what is queued (nothing when nothing plays)."""
        ...


class SilentPlayer:
    """No output device: the agent's words are only shown and logged."""

    def start(self, samples: np.ndarray, sample_rate: int) -> None:
        """Nothing to play on."""

    def then(self, samples: np.ndarray, sample_rate: int) -> None:
        """Nothing to play on."""

    def stop(self) -> None:
        """Nothing plays."""


class DevicePlayer:
    """The output device through sounddevice: pieces play one after another in a worker
    thread (`sd.play` blocking there), so the loop goes on at once; `stop` empties the queue
    and `sd.stop`s the piece playing."""

    def __init__(self, device: str | int | None = None) -> None:
        # deferred: the speakers' package imports every engine's module (~1 s)
        from ites_agent.speech.speakers.base import find_output

        self.device = None if device is None else find_output(device)
        self._queue: queue.Queue[tuple[np.ndarray, int, int]] = queue.Queue()
        self._generation = 0  # pieces queued before the last start/stop are dropped
        self._lock = threading.Lock()
        self._worker: threading.Thread | None = None

    def _play_queued(self) -> None:
        import sounddevice as sd  # deferred: PortAudio is looked up on import

        while True:
            samples, rate, generation = self._queue.get()
            if generation != self._generation:
                continue
            try:
                sd.play(samples, rate, device=self.device, blocking=True)
            except sd.PortAudioError as exc:
                log.warning("could not play sound (%s)", exc)

    def _put(self, samples: np.ndarray, sample_rate: int) -> None:
        with self._lock:
            if self._worker is None:
                self._worker = threading.Thread(target=self._play_queued, daemon=True,
                                                name="voice-out")
                self._worker.start()
            self._queue.put((np.asarray(samples, np.float32), int(sample_rate),
                             self._generation))

    def start(self, samples: np.ndarray, sample_rate: int) -> None:
        """Begin playing; a device error is logged and the words stay on screen."""
        self.stop()
        self._put(samples, sample_rate)

    def then(self, samples: np.ndarray, sample_rate: int) -> None:
        """Queue the next piece."""
        self._put(samples, sample_rate)

    def stop(self) -> None:
        """Cut the voice short (barge-in)."""
        import sounddevice as sd  # deferred: see _play_queued

        with self._lock:
            self._generation += 1
        sd.stop()


def make_player(output_device: str | int | None = None) -> Player:
    """A `DevicePlayer` when something can play here, else a `SilentPlayer`."""
    # deferred: see DevicePlayer
    from ites_agent.speech.speakers.base import has_output_device

    return DevicePlayer(output_device) if has_output_device(output_device) else SilentPlayer()


__all__ = ["DevicePlayer", "Player", "SilentPlayer", "make_player"]
