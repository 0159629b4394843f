"""Voice out: playing the agent's synthesized speech so that it can be cut short.

Why not `Speaker.speak`: it blocks until the sentence is over, and barge-in must stop a long
read-back when the user speaks a command. The loop synthesizes with the speaker and plays the
samples through a `Player`: `DevicePlayer` plays on the output device without blocking and
stops on `stop()`; `SilentPlayer` (no device: headless runs, tests, a machine without sound)
plays nothing. Either way the voice "lasts" its duration on the audio source's stream clock,
which is what echo gating and barge-in go by.
"""

from __future__ import annotations

import logging
from typing import Protocol

import numpy as np

log = logging.getLogger(__name__)


class Player(Protocol):
    """Plays samples without blocking; `stop()` cuts them short."""

    def start(self, samples: np.ndarray, sample_rate: int) -> None:
        """Begin playing (returns at once)."""
        ...

    def stop(self) -> None:
        """Stop what is playing (nothing when nothing plays)."""
        ...


class SilentPlayer:
    """No output device: the agent's words are only shown and logged."""

    def start(self, samples: np.ndarray, sample_rate: int) -> None:
        """Nothing to play on."""

    def stop(self) -> None:
        """Nothing plays."""


class DevicePlayer:
    """The output device through sounddevice (`sd.play` without blocking, `sd.stop`)."""

    def __init__(self, device: str | int | None = None) -> None:
        from ites_agent.speech.speakers.base import find_output

        self.device = None if device is None else find_output(device)

    def start(self, samples: np.ndarray, sample_rate: int) -> None:
        """Begin playing; a device error is logged and the words stay on screen."""
        import sounddevice as sd  # deferred: PortAudio is looked up on import

        try:
            sd.play(np.asarray(samples, np.float32), int(sample_rate), device=self.device)
        except sd.PortAudioError as exc:
            log.warning("could not play sound (%s)", exc)

    def stop(self) -> None:
        """Cut the voice short (barge-in)."""
        import sounddevice as sd  # deferred: see start

        sd.stop()


def make_player(output_device: str | int | None = None) -> Player:
    """A `DevicePlayer` when something can play here, else a `SilentPlayer`."""
    from ites_agent.speech.speakers.base import has_output_device

    return DevicePlayer(output_device) if has_output_device(output_device) else SilentPlayer()


__all__ = ["DevicePlayer", "Player", "SilentPlayer", "make_player"]
