"""What a recognizer hears: the words of one utterance, with their timing and a confidence.

Why a module of its own: the recognizers produce these and the vocabulary's leak guard reads
them; neither should import the other to name the types (`recognizers.base` re-exports them).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Word:
    """One recognized word and where it lies in the audio given to `transcribe`."""

    text: str
    start_s: float
    end_s: float
    probability: float


@dataclass
class Transcript:
    """What a recognizer heard in one utterance.

    `start_s`/`end_s` bound the speech inside the samples given (0..duration when the engine
    gives no timing); `confidence` is in [0, 1]; `engine` names who produced the text, so a
    session shows when the fallback answered instead of the configured engine.
    """

    text: str
    confidence: float
    start_s: float
    end_s: float
    engine: str
    words: list[Word] = field(default_factory=list)

    def shifted(self, offset_s: float) -> Transcript:
        """The same transcript with its times moved by `offset_s` (a clip cut from a file)."""
        return Transcript(
            text=self.text,
            confidence=self.confidence,
            start_s=self.start_s + offset_s,
            end_s=self.end_s + offset_s,
            engine=self.engine,
            words=[
                Word(w.text, w.start_s + offset_s, w.end_s + offset_s, w.probability)
                for w in self.words
            ],
        )
