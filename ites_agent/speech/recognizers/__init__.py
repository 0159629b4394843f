"""Recognizers: whisper (offline default), Azure (configured), pocketsphinx (commands), scripted.

Import the interface from here; each engine's module imports its SDK only when it is built.
"""

from ites_agent.speech.recognizers.base import (
    ASR_RATE,
    FallbackRecognizer,
    Recognizer,
    Transcript,
    Word,
    make_recognizer,
)
from ites_agent.speech.recognizers.media import transcribe_media
from ites_agent.speech.recognizers.scripted import ScriptedRecognizer

__all__ = [
    "ASR_RATE",
    "FallbackRecognizer",
    "Recognizer",
    "ScriptedRecognizer",
    "Transcript",
    "Word",
    "make_recognizer",
    "transcribe_media",
]
