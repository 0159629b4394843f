"""The recognizer interface: audio in, text with a confidence and its timing out.

Why one small protocol: the pipeline, the live listener and the scripted test runner all ask
"what was said in these samples?" and must not care which engine answers. This module knows no
engine: the engines import it, and `registry.make_recognizer` finds them by name.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from ites_agent.config import redact
from ites_agent.errors import EngineUnavailable
from ites_agent.speech.audio import RATE, resample
from ites_agent.speech.transcript import Transcript, Word

log = logging.getLogger(__name__)

#: The rate every engine here decodes at (the audio room's); other rates are resampled first.
ASR_RATE = RATE
#: Number words as a recognizer writes them, in order ("five" for 5): what the voice loop's
#: snapping may restore ("ive" -> "five"), and how whisper's repeats are compared ("Segment 5
#: says ... Segment five says ...").
NUMBER_WORDS = ("one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten",
                "eleven", "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen",
                "eighteen", "nineteen", "twenty")

Purpose = Literal["instruction", "command"]


@runtime_checkable
class Recognizer(Protocol):
    """Speech to text for one utterance at a time."""

    name: str

    def transcribe(
        self, samples: np.ndarray, sample_rate: int, *, hints: Sequence[str] = ()
    ) -> Transcript:
        """Text of the speech in `samples` (mono float); `hints` are extra domain phrases
        such as the scene's object names."""
        ...


def to_asr_rate(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """Mono float32 at 16 kHz, whatever came in (int16 PCM, stereo, 48 kHz): `audio.resample`."""
    return resample(samples, sample_rate, ASR_RATE)


def empty_transcript(engine: str, duration_s: float = 0.0) -> Transcript:
    """No speech heard."""
    return Transcript(text="", confidence=0.0, start_s=0.0, end_s=duration_s, engine=engine)


class FallbackRecognizer:
    """The configured engine, and the offline one when it fails.

    The first failure is logged once as one line (with the reason, secrets redacted) and
    recorded in `fallback_reason`; after it every utterance goes straight to the fallback, so a
    session without network does not wait for the cloud on each turn.
    """

    def __init__(self, primary: Recognizer, fallback_factory) -> None:
        self.primary = primary
        self._fallback_factory = fallback_factory
        self._fallback: Recognizer | None = None
        self.fallback_reason: str | None = None

    @property
    def name(self) -> str:
        """The engine that answers now."""
        if self.fallback_reason is None:
            return self.primary.name
        return f"{self.fallback.name} (fallback from {self.primary.name})"

    @property
    def fallback(self) -> Recognizer:
        """The offline recognizer, built on first need."""
        if self._fallback is None:
            self._fallback = self._fallback_factory()
        return self._fallback

    def transcribe(
        self, samples: np.ndarray, sample_rate: int, *, hints: Sequence[str] = ()
    ) -> Transcript:
        """The primary's transcript, or the fallback's once the primary has failed."""
        if self.fallback_reason is None:
            try:
                return self.primary.transcribe(samples, sample_rate, hints=hints)
            except EngineUnavailable as exc:
                self.fallback_reason = redact(str(exc))
                log.warning(
                    "%s failed (%s); using %s instead",
                    self.primary.name,
                    self.fallback_reason,
                    self.fallback.name,
                )
        return self.fallback.transcribe(samples, sample_rate, hints=hints)


__all__ = [
    "ASR_RATE", "FallbackRecognizer", "Purpose", "Recognizer", "Transcript", "Word",
    "empty_transcript", "to_asr_rate",
]
