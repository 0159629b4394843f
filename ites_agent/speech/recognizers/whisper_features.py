"""Whisper's log-Mel features of a long recording, computed a minute at a time.

Why: faster-whisper computes the features of the whole audio at once, and its short-time
Fourier transform holds every frame windowed (float32) and transformed (complex128) together:
about 0.8 MB per second of audio. Transcribing a ten-minute recording in one pass (`ites encode`
hears the whole recording in context) grew the process by 500 MB for that alone (297 -> 798 MB
resident, 615 s of audio), on top of the perception running beside it. Computed
`CHUNK_FRAMES` frames at a time, the transform's working arrays stay at a minute's size
whatever the length; the features themselves (80 floats per 10 ms) are all that grow.

A recording up to `CHUNK_FRAMES` frames long is computed in one piece, exactly as faster-whisper
does, so its features are bit-identical (the demos, every clip, every reply). A longer one may
differ by one unit in the last place in a few bins: the matrix product of the Mel filters takes
its sums in another order on a narrower matrix. The frames themselves are the same, and the
floor whisper puts 8 decades under the loudest bin is taken over the whole recording, as
before.
"""

from __future__ import annotations

import numpy as np
from faster_whisper.feature_extractor import FeatureExtractor

CHUNK_FRAMES = 6000
"""Frames (10 ms each) transformed at once: a minute."""


class WindowedFeatures(FeatureExtractor):
    """faster-whisper's `FeatureExtractor`, its transform taken `CHUNK_FRAMES` at a time."""

    def __call__(self, waveform: np.ndarray, padding: int = 160, chunk_length=None):
        n_frames = (len(waveform) + padding) // self.hop_length
        if n_frames <= CHUNK_FRAMES:
            return super().__call__(waveform, padding=padding, chunk_length=chunk_length)
        if chunk_length is not None:  # as the parent: the decoder's window follows it
            self.n_samples = chunk_length * self.sampling_rate
            self.nb_max_frames = self.n_samples // self.hop_length
        waveform = np.pad(np.asarray(waveform, dtype=np.float32), (0, padding))
        half = self.n_fft // 2
        padded = np.pad(waveform, (half, half), mode="reflect")  # the parent's centring
        kept = (len(padded) - self.n_fft) // self.hop_length  # the parent drops the last frame
        window = np.hanning(self.n_fft + 1)[:-1].astype("float32")
        log_spec = np.empty((self.mel_filters.shape[0], kept), np.float32)
        for first in range(0, kept, CHUNK_FRAMES):
            last = min(first + CHUNK_FRAMES, kept)
            piece = padded[first * self.hop_length:(last - 1) * self.hop_length + self.n_fft]
            stft = self.stft(piece, self.n_fft, self.hop_length, window=window,
                             return_complex=True, center=False).astype("complex64")
            mel_spec = self.mel_filters @ (np.abs(stft) ** 2)
            log_spec[:, first:last] = np.log10(np.clip(mel_spec, a_min=1e-10, a_max=None))
        log_spec = np.maximum(log_spec, log_spec.max() - 8.0)
        return (log_spec + 4.0) / 4.0


def use_windowed_features(model) -> None:
    """Give a loaded `WhisperModel` the windowed extractor, with its own settings."""
    model.feature_extractor = WindowedFeatures(**model.feat_kwargs)
