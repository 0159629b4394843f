"""Transcribing (part of) a media file: the body of `ites transcribe MEDIA [--start S --end E]`.

The audio track (a WAV, or the audio of a webm/mp4/mkv) is read at 16 kHz, cut to the range
asked for, and given to the configured recognizer; times in the result are file times.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ites_agent.config import Settings
from ites_agent.errors import MediaError
from ites_agent.media import read_audio
from ites_agent.speech.recognizers.base import ASR_RATE, Transcript
from ites_agent.speech.recognizers.registry import make_recognizer


def transcribe_media(
    path: Path,
    start_s: float | None,
    end_s: float | None,
    settings: Settings,
    *,
    hints: Sequence[str] = (),
) -> Transcript:
    """What is said in `path` between `start_s` and `end_s` (seconds; None = file start/end)."""
    path = Path(path)
    samples = read_audio(path, ASR_RATE)
    duration = len(samples) / ASR_RATE
    lo = 0.0 if start_s is None else float(start_s)
    hi = duration if end_s is None else min(float(end_s), duration)
    if lo < 0 or (end_s is not None and end_s <= lo):
        raise MediaError(path, f"bad range --start {start_s} --end {end_s}")
    if lo >= duration:
        raise MediaError(path, f"--start {lo:g} s is past the end of the audio ({duration:.2f} s)")
    clip = samples[int(round(lo * ASR_RATE)) : int(round(hi * ASR_RATE))]
    recognizer = make_recognizer(settings, purpose="instruction")
    return recognizer.transcribe(clip, ASR_RATE, hints=hints).shifted(lo)


def transcript_json(transcript: Transcript) -> dict:
    """The JSON object `ites transcribe --json` prints (docs/ARCHITECTURE.md, plus timing)."""
    return {
        "text": transcript.text,
        "engine": transcript.engine,
        "confidence": round(float(transcript.confidence), 4),
        "start": round(float(transcript.start_s), 3),
        "end": round(float(transcript.end_s), 3),
        "words": [
            {
                "text": w.text,
                "start": round(w.start_s, 3),
                "end": round(w.end_s, 3),
                "probability": round(w.probability, 4),
            }
            for w in transcript.words
        ],
    }
