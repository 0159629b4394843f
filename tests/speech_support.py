"""Helpers shared by the speech tests: piper-synthesized speech with silence around it.

The speech is real synthesized audio (piper with its generator noise off, so the same text
always gives the same samples), resampled to 16 kHz; a little Gaussian noise with a fixed seed
stands in for a room, so voice activity sees what a microphone gives.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

RATE = 16000


@lru_cache(maxsize=1)
def speaker():
    from ites_agent.speech.speakers.piper import PiperSpeaker

    return PiperSpeaker(deterministic=True)


@dataclass(frozen=True)
class Spoken:
    """A clip: silence, the sentence, silence; `speech_start_s`/`speech_end_s` where it is."""

    text: str
    samples: np.ndarray
    speech_start_s: float
    speech_end_s: float


@lru_cache(maxsize=32)
def spoken(text: str, before_s: float = 1.0, after_s: float = 1.5, noise: float = 0.002) -> Spoken:
    """`text` said by piper with `before_s`/`after_s` of quiet room around it, at 16 kHz."""
    from ites_agent.speech.recognizers.base import to_asr_rate

    audio, rate = speaker().synthesize(text)
    x = to_asr_rate(audio, rate)
    loud = np.nonzero(np.abs(x) > 0.02)[0]
    first, last = loud[0] / RATE, loud[-1] / RATE
    signal = np.concatenate(
        [np.zeros(int(before_s * RATE)), x, np.zeros(int(after_s * RATE))]
    ).astype(np.float32)
    signal += np.random.default_rng(0).normal(0.0, noise, len(signal)).astype(np.float32)
    return Spoken(text, signal, before_s + first, before_s + last)


def quiet_room(seconds: float, noise: float = 0.002) -> np.ndarray:
    """Only the room: low noise, no speech."""
    return np.random.default_rng(1).normal(0.0, noise, int(seconds * RATE)).astype(np.float32)
