"""Recognizers: whisper (offline default), Azure, pocketsphinx (commands), scripted (in code).

Import the interface from here; engines are found by name in `registry.RECOGNIZERS`, and each
engine's module imports its SDK only when it is built.
"""

from ites_agent.speech.recognizers.base import (
    ASR_RATE,
    FallbackRecognizer,
    Recognizer,
    Transcript,
    Word,
)
from ites_agent.speech.recognizers.media import transcribe_media
from ites_agent.speech.recognizers.registry import RECOGNIZERS, make_recognizer
from ites_agent.speech.recognizers.scripted import ScriptedRecognizer

__all__ = [
    "ASR_RATE",
    "FallbackRecognizer",
    "RECOGNIZERS",
    "Recognizer",
    "ScriptedRecognizer",
    "Transcript",
    "Word",
    "make_recognizer",
    "transcribe_media",
]
