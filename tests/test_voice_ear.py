"""The voice loop's ear (`voice.turns.Ear`), the one turn-taking of the app and the live
driver: its audio room (one streaming resampler per input rate, chunks placed by their time).
Turn-taking, echo gating and barge-in through both drivers' paths: tests/test_voice_loop.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from speech_support import RATE

from ites_agent.config import Settings
from ites_agent.speech.audio import resample
from ites_agent.voice.turns import Ear


def test_the_ear_resamples_48k_chunks_as_the_offline_resampler_does():
    """Chunks of 32 ms at 48 kHz through the audio room's streaming resampler: the same
    signal and timing as one offline pass, no clicks at the chunk edges."""
    rng = np.random.default_rng(0)
    t = np.arange(48000) / 48000
    x = (0.3 * np.sin(2 * np.pi * 300 * t) + 0.01 * rng.standard_normal(48000)).astype(np.float32)
    ear = Ear(Settings())
    placed = []
    for i in range(0, len(x), 1536):
        placed.append(ear.place(x[i:i + 1536], 48000, i / 48000))
        ear.feed(placed[-1])
    y = np.concatenate(placed)
    ref = resample(x, 48000)
    n = min(len(y), len(ref))
    assert abs(len(y) - 16000) <= 16 and ear.padded == 0
    assert np.abs(y[100:n - 100] - ref[100:n - 100]).max() < 0.01


def test_the_ear_places_chunks_by_their_time():
    """A gap (audio the device lost) becomes silence and is counted; an overlap is cut."""
    ear = Ear(Settings())
    one = np.full(1600, 0.01, np.float32)
    ear.feed(ear.place(one, RATE, 0.0))
    gap = ear.place(2 * one, RATE, 0.3)  # 0.2 s lost in between
    assert len(gap) == 4800 and ear.padded == 3200
    assert gap[0] == 0 and gap[3199] == 0 and gap[3200] == pytest.approx(0.02)
    ear.feed(gap)
    assert ear.time_s == pytest.approx(0.4)
    late = ear.place(3 * one, RATE, 0.35)  # half of it was already placed
    assert len(late) == 800 and ear.padded == 3200
