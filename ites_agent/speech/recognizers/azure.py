"""Azure Speech, the paper's recognizer: used when a key and a region are configured.

Why it raises instead of returning an empty text on failure: offline, or with a bad key, the SDK
answers `Canceled` (in about a second); `EngineUnavailable` with the SDK's reason in one line
lets `FallbackRecognizer` switch to whisper and say why. The teaching vocabulary goes in as a
phrase list, which only boosts phrases and cannot insert them, so it needs no leak guard. The
SDK's own wait has no time limit, so the request runs in a worker thread that is given
`azure.timeout_s`. The key is never logged: messages pass through `config.redact`.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ites_agent.config import redact
from ites_agent.errors import EngineUnavailable
from ites_agent.speech.recognizers.base import (
    ASR_RATE,
    Purpose,
    Transcript,
    Word,
    empty_transcript,
    to_asr_rate,
)
from ites_agent.speech.vocabulary import phrase_list

if TYPE_CHECKING:
    from ites_agent.config import Settings

log = logging.getLogger(__name__)

_TICKS_PER_S = 10_000_000  # the SDK's offsets are in 100 ns units

#: ISO 639-1 code -> the locale Azure wants.
LOCALES = {"en": "en-US", "ja": "ja-JP", "de": "de-DE", "fr": "fr-FR", "es": "es-ES"}


def locale_of(language: str) -> str:
    """`en` -> `en-US`; a full locale passes through."""
    return language if "-" in language else LOCALES.get(language, f"{language}-{language.upper()}")


def import_sdk():
    """The Azure Speech SDK module, or a one-line `EngineUnavailable`."""
    try:
        import azure.cognitiveservices.speech as speechsdk  # deferred: heavy to import
    except ImportError:
        raise EngineUnavailable(
            "Azure Speech SDK is not installed (pip install azure-cognitiveservices-speech==1.53.0)"
        ) from None
    return speechsdk


def speech_config(settings: Settings):
    """An SDK SpeechConfig from the settings (key, region, language)."""
    if not settings.azure.configured:
        raise EngineUnavailable("Azure Speech needs a key and a region (AZURE_SPEECH_KEY/REGION)")
    speechsdk = import_sdk()
    config = speechsdk.SpeechConfig(
        subscription=settings.azure.key.get_secret_value(), region=settings.azure.region
    )
    config.speech_recognition_language = locale_of(settings.asr.language)
    return config


def run_with_timeout(call, timeout_s: float, what: str):
    """`call()` in a daemon thread; `EngineUnavailable` when it takes longer than `timeout_s`."""
    box: dict = {}

    def target() -> None:
        try:
            box["value"] = call()
        except Exception as exc:  # the SDK raises RuntimeError with its own message
            box["error"] = exc

    worker = threading.Thread(target=target, name=f"azure-{what}", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        raise EngineUnavailable(f"Azure Speech: no answer to {what} within {timeout_s:g} s")
    if "error" in box:
        first = str(box["error"]).strip().splitlines()[0] if str(box["error"]).strip() else ""
        raise EngineUnavailable(f"Azure Speech: {what} failed ({first})")
    return box["value"]


def cancellation_reason(details) -> str:
    """The SDK's cancellation details as one short line."""
    reason = str(getattr(details, "reason", "")).split(".")[-1]
    code = str(getattr(details, "code", "")).split(".")[-1]
    text = (getattr(details, "error_details", "") or "").strip().splitlines()
    first = text[0] if text else ""
    return "; ".join(p for p in (reason, code, first[:160]) if p)


class AzureRecognizer:
    """One utterance per request (`recognize_once`), with the domain phrases as a phrase list."""

    name = "azure"

    def __init__(self, settings: Settings, *, purpose: Purpose = "instruction") -> None:
        self.settings = settings
        self.purpose = purpose
        self._sdk = import_sdk()
        self._config = speech_config(settings)
        self._config.output_format = self._sdk.OutputFormat.Detailed
        self._config.request_word_level_timestamps()
        self.timeout_s = float(settings.azure.timeout_s)

    def transcribe(
        self, samples: np.ndarray, sample_rate: int, *, hints: Sequence[str] = ()
    ) -> Transcript:
        """Send the utterance to Azure; `EngineUnavailable` when it is canceled or late."""
        sdk = self._sdk
        x = to_asr_rate(samples, sample_rate)
        duration = len(x) / ASR_RATE
        pcm = (np.clip(x, -1.0, 1.0) * 32767).astype("<i2").tobytes()
        fmt = sdk.audio.AudioStreamFormat(
            samples_per_second=ASR_RATE, bits_per_sample=16, channels=1
        )
        stream = sdk.audio.PushAudioInputStream(stream_format=fmt)
        recognizer = sdk.SpeechRecognizer(
            speech_config=self._config, audio_config=sdk.audio.AudioConfig(stream=stream)
        )
        if self.settings.asr.domain_biasing:
            phrases = sdk.PhraseListGrammar.from_recognizer(recognizer)
            for phrase in phrase_list(hints, purpose=self.purpose):
                phrases.addPhrase(phrase)
        stream.write(pcm)
        stream.close()
        result = run_with_timeout(
            lambda: recognizer.recognize_once_async().get(), self.timeout_s, "recognition"
        )
        if result.reason == sdk.ResultReason.Canceled:
            details = sdk.CancellationDetails(result)
            raise EngineUnavailable(
                redact(f"Azure Speech: canceled ({cancellation_reason(details)})")
            )
        if result.reason != sdk.ResultReason.RecognizedSpeech or not result.text:
            return empty_transcript(self.name, duration)
        return self._transcript(result, duration)

    def _transcript(self, result, duration: float) -> Transcript:
        start = result.offset / _TICKS_PER_S
        end = start + result.duration / _TICKS_PER_S
        confidence = 0.0
        words: list[Word] = []
        try:
            best = json.loads(result.json)["NBest"][0]
            confidence = float(best.get("Confidence", 0.0))
            for w in best.get("Words", []):
                w0 = w["Offset"] / _TICKS_PER_S
                words.append(Word(w["Word"], w0, w0 + w["Duration"] / _TICKS_PER_S, confidence))
        except (KeyError, IndexError, ValueError, TypeError):
            pass  # the simple format: text and timing only
        return Transcript(
            text=result.text.strip(),
            confidence=confidence,
            start_s=start,
            end_s=min(end, duration) if duration else end,
            engine=self.name,
            words=words,
        )
