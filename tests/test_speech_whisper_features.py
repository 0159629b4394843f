"""Whisper's features a minute at a time (speech/recognizers/whisper_features.py): the same
features as faster-whisper's own extractor, bit for bit up to a minute, within float32 rounding
beyond it, and the loaded model uses them."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("faster_whisper")

from faster_whisper.feature_extractor import FeatureExtractor  # noqa: E402

from ites_agent.speech.recognizers.whisper_features import (  # noqa: E402
    CHUNK_FRAMES,
    WindowedFeatures,
)


def sound(seconds: float, seed: int = 0) -> np.ndarray:
    """Noise with a tone whose loudness changes, at 16 kHz (float32)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * 16000)) / 16000
    tone = np.sin(2 * np.pi * 440 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 0.1 * t))
    return (0.3 * tone + 0.05 * rng.standard_normal(t.size)).astype(np.float32)


@pytest.mark.parametrize("seconds", [0.01, 0.4, 12.3, CHUNK_FRAMES / 100 - 0.2])
def test_up_to_a_minute_the_features_are_faster_whispers_own(seconds):
    audio = sound(seconds)
    assert np.array_equal(WindowedFeatures()(audio), FeatureExtractor()(audio))


def test_a_longer_recording_gets_the_same_features_within_rounding():
    audio = sound(2.5 * CHUNK_FRAMES / 100 + 0.37, seed=1)  # two whole pieces and a part
    got, want = WindowedFeatures()(audio), FeatureExtractor()(audio)
    assert got.shape == want.shape and got.dtype == want.dtype == np.float32
    assert float(np.abs(got - want).max()) <= 1e-6
    # the floor 8 decades under the loudest bin is the whole recording's, as before
    assert got.min() == pytest.approx(want.min())


def test_chunk_length_sets_the_decoders_window_as_the_parent_does():
    extractor = WindowedFeatures()
    extractor(sound(CHUNK_FRAMES / 100 + 5.0), chunk_length=20)
    assert extractor.n_samples == 20 * 16000 and extractor.nb_max_frames == 2000


def test_the_loaded_whisper_model_computes_its_features_so():
    from ites_agent.speech.recognizers.whisper import load_model
    from ites_agent.speech.weights import whisper_base_dir

    model = load_model(whisper_base_dir())
    assert isinstance(model.feature_extractor, WindowedFeatures)
    assert model.feature_extractor.mel_filters.shape == (80, 201)
