"""Hearing one clip again in small variants: a cheap n-best from a recognizer that gives one.

Why: on accented speech whisper-base flips a word on a hair's difference in the audio ("Grasp
the juice" heard as "Rest the juice"). Silence before or after, or a softer level, which a
person would not hear, move its beam search; the transcript heard most often among the
variants that the caller accepts is the better guess.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

#: (name, seconds of silence before (>0) or after (<0), gain).
VARIANTS: tuple[tuple[str, float, float], ...] = (
    ("lead-in", 0.3, 1.0), ("tail", -0.3, 1.0), ("softer", 0.0, 0.7),
)


def variant(samples: np.ndarray, rate: int, pad_s: float, gain: float) -> np.ndarray:
    """The clip with `abs(pad_s)` s of silence before (pad_s > 0) or after it, times `gain`."""
    pad = np.zeros(int(abs(pad_s) * rate), np.float32)
    x = samples * np.float32(gain)
    return np.concatenate([pad, x]) if pad_s > 0 else np.concatenate([x, pad])


def hear_in_variants(
    recognizer: Any, samples: np.ndarray, rate: int, hints: list[str],
    accepted: Callable[[str], bool],
) -> tuple[str | None, Counter[str]]:
    """The transcript heard most often among the variants that `accepted` takes, and all heard.

    Hearing stops early once one accepted transcript has come twice: a third cannot outvote
    it. None when no variant's transcript is accepted.
    """
    heard: Counter[str] = Counter()
    fits: dict[str, bool] = {}
    for _, pad, gain in VARIANTS:
        text = recognizer.transcribe(variant(samples, rate, pad, gain), rate,
                                     hints=hints).text.strip()
        heard[text] += 1
        if text not in fits:
            fits[text] = accepted(text)
        if fits[text] and heard[text] >= 2:
            break
    best = next((text for text, _n in heard.most_common() if fits[text]), None)
    return best, heard
