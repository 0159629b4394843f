"""The recognizer interface: audio in, text with a confidence and its timing out.

Why one small protocol: the pipeline, the live listener and the scripted test runner all ask
"what was said in these samples?" and must not care which engine answers. `make_recognizer`
picks the engine from the settings: whisper offline by default; Azure when a key and region are
configured, wrapped so that a failure (offline, bad key) falls back to whisper and says so;
pocketsphinx for short command replies only when chosen for them. Engines import their SDKs and
load their models inside their own constructors, so importing this module is cheap.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

import numpy as np

from ites_agent.errors import EngineUnavailable

if TYPE_CHECKING:
    from ites_agent.config import Settings

log = logging.getLogger(__name__)

#: The rate every engine here decodes at; other rates are resampled first.
ASR_RATE = 16000

Purpose = Literal["instruction", "command"]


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
    """Mono float32 at 16 kHz, whatever came in (int16 PCM, stereo, 48 kHz)."""
    x = np.asarray(samples)
    if x.dtype.kind in "iu":
        x = x.astype(np.float32) / float(np.iinfo(x.dtype).max)
    x = x.astype(np.float32, copy=False)
    if x.ndim == 2:
        x = x.mean(axis=0 if x.shape[0] < x.shape[1] else 1)
    if sample_rate == ASR_RATE:
        return np.ascontiguousarray(x)
    if sample_rate <= 0:
        raise ValueError(f"sample rate {sample_rate} is not positive")
    from math import gcd

    from scipy.signal import resample_poly

    g = gcd(int(sample_rate), ASR_RATE)
    return resample_poly(x, ASR_RATE // g, int(sample_rate) // g).astype(np.float32)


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
                from ites_agent.config import redact

                self.fallback_reason = redact(str(exc))
                log.warning(
                    "%s failed (%s); using %s instead",
                    self.primary.name,
                    self.fallback_reason,
                    self.fallback.name,
                )
        return self.fallback.transcribe(samples, sample_rate, hints=hints)


def make_recognizer(
    settings: Settings | None = None, *, purpose: Purpose = "instruction"
) -> Recognizer:
    """The recognizer the settings ask for.

    - `purpose="command"` with `asr.command_engine = "pocketsphinx"`: the JSGF grammar engine.
    - `asr.engine = "azure"`, or a key and region configured while the engine is the default
      whisper: Azure, falling back to whisper on failure.
    - `scripted` cannot be built from settings (it needs its texts): use `ScriptedRecognizer`.
    """
    from ites_agent.config import get_settings

    settings = settings or get_settings()
    asr = settings.asr
    if purpose == "command" and asr.command_engine == "pocketsphinx":
        from ites_agent.speech.recognizers.pocketsphinx import PocketSphinxRecognizer

        return PocketSphinxRecognizer()
    engine = asr.engine
    if engine == "pocketsphinx":
        from ites_agent.speech.recognizers.pocketsphinx import PocketSphinxRecognizer

        return PocketSphinxRecognizer()
    if engine == "scripted":
        raise EngineUnavailable(
            "asr.engine = scripted needs its texts: build ScriptedRecognizer(texts) in code"
        )

    def whisper() -> Recognizer:
        from ites_agent.speech.recognizers.whisper import WhisperRecognizer

        return WhisperRecognizer.shared(settings, purpose=purpose)

    if engine == "azure" or settings.azure.configured:
        if not settings.azure.configured:
            log.warning("asr.engine = azure but no Azure key and region are set; using whisper")
            return whisper()
        from ites_agent.speech.recognizers.azure import AzureRecognizer

        return FallbackRecognizer(AzureRecognizer(settings, purpose=purpose), whisper)
    return whisper()
