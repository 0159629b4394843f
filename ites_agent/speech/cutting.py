"""The instruction audio of each segment: the speech spoken in the pause that begins it.

Why by voice activity: the instruction of a stop-and-go demonstration is spoken while the hand
is still, so the speech intervals (silero-vad) that overlap a segment's pause are its
instruction. They are taken whole, since a sentence may start just before the hand settles or end
after it starts moving again, and padded by `PAD_S`. A pause with no speech in it gives the
whole pause (the reference's cut, between motion maxima, also held one pause each), so the
recognizer still gets to try.

Noise reduction (noisereduce's spectral gating, `noise_reduction=True`) is optional and off by
default: it also removes some speech, and measured with whisper-base on the 21 instruction clips
of the real demonstrations it raised the word error rate instead of lowering it, on the real
audio and with white noise added 10 dB below the speech (`benchmarks/segmentation.py --asr`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ites_agent.perception.segmentation import Segment, SegmentationResult

#: The recognizer's rate.
RATE = 16000
#: Silence kept around the speech (seconds), so the recognizer sees its onset and decay.
PAD_S = 0.15


def span_of(
    pause: tuple[int, int], speech: Sequence[Sequence[float]], fps: float, duration_s: float
) -> tuple[float, float]:
    """(start, end) seconds of the instruction of the pause `pause` (inclusive frames): the
    speech intervals overlapping it, padded by `PAD_S`; the whole pause when nobody spoke in
    it. A session keeps the pause and the speech, so stage 1 finds the span again from them."""
    a = pause[0] / fps
    b = (pause[1] + 1) / fps
    spoken = [(s, e) for s, e in speech if e > a and s < b]
    if spoken:
        start, end = min(s for s, _ in spoken) - PAD_S, max(e for _, e in spoken) + PAD_S
    else:
        start, end = a, b
    return max(0.0, start), min(duration_s, end)


def instruction_span(result: SegmentationResult, segment: Segment) -> tuple[float, float]:
    """(start, end) seconds of the segment's instruction (`span_of` its pause)."""
    return span_of(tuple(segment.pause), result.speech, result.fps, result.n_frames / result.fps)


def denoise(samples: np.ndarray, sample_rate: int = RATE) -> np.ndarray:
    """Spectral-gating noise reduction (noisereduce, stationary noise estimate)."""
    import noisereduce  # deferred: it imports scipy's signal stack, only for a noisy clip

    x = np.asarray(samples, dtype=np.float32)
    out = noisereduce.reduce_noise(y=x, sr=sample_rate, stationary=True)
    return np.asarray(out, dtype=np.float32)


def instruction_audio(
    audio_16k: np.ndarray,
    result: SegmentationResult,
    segment: Segment,
    *,
    noise_reduction: bool = False,
) -> np.ndarray:
    """The segment's instruction from the whole recording at 16 kHz (mono float32)."""
    x = np.asarray(audio_16k, dtype=np.float32).reshape(-1)
    start, end = instruction_span(result, segment)
    clip = x[int(round(start * RATE)) : int(round(end * RATE))].copy()
    if noise_reduction and len(clip) > RATE // 10:
        clip = denoise(clip, RATE)
    return clip.astype(np.float32)


def instruction_clips(
    audio_16k: np.ndarray, result: SegmentationResult, *, noise_reduction: bool = False
) -> list[np.ndarray]:
    """`instruction_audio` for every segment, in order."""
    return [
        instruction_audio(audio_16k, result, seg, noise_reduction=noise_reduction)
        for seg in result.segments
    ]
