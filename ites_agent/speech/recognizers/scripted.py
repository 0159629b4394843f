"""A recognizer that returns given texts in order, for tests and scripted dialogues.

Why not a mock: the dialogue and the pipeline are tested end to end with it, and it behaves
like an engine (a Transcript with the audio's timing and engine "scripted"); it only skips the
listening. Running out of texts is an error, so a test that asks more often than scripted fails.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ites_agent.errors import ItesError
from ites_agent.speech.recognizers.base import Transcript


class ScriptedRecognizer:
    """Answers each `transcribe` with the next of `texts`; records the hints it was given."""

    name = "scripted"

    def __init__(self, texts: Iterable[str], confidence: float = 1.0) -> None:
        self.texts = list(texts)
        self.confidence = confidence
        self.calls = 0
        self.hints_seen: list[tuple[str, ...]] = []

    def transcribe(
        self, samples: np.ndarray, sample_rate: int, *, hints: Sequence[str] = ()
    ) -> Transcript:
        """The next scripted text, timed as the whole clip."""
        if self.calls >= len(self.texts):
            raise ItesError(
                f"scripted recognizer: asked for utterance {self.calls + 1} but only "
                f"{len(self.texts)} texts were scripted"
            )
        text = self.texts[self.calls]
        self.calls += 1
        self.hints_seen.append(tuple(hints))
        duration = len(samples) / sample_rate if sample_rate else 0.0
        return Transcript(
            text=text,
            confidence=self.confidence if text else 0.0,
            start_s=0.0,
            end_s=duration,
            engine=self.name,
        )
