"""The speakers by name: `tts.engine` -> a factory, and the offline chain piper -> espeak -> none.

Why a table: adding a voice is one module with a class that has `name`, `synthesize` and
`speak` (`base.Speaker`) plus one line here; nothing else branches on engine names. Each engine
loads its voice in its own constructor, so importing this table is cheap.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from ites_agent.config import Settings
from ites_agent.errors import EngineUnavailable
from ites_agent.speech.speakers.azure import AzureSpeaker
from ites_agent.speech.speakers.base import FallbackSpeaker, Speaker
from ites_agent.speech.speakers.espeak import NATURAL_WPM, EspeakSpeaker
from ites_agent.speech.speakers.none import NoneSpeaker
from ites_agent.speech.speakers.piper import PiperSpeaker

log = logging.getLogger(__name__)

#: The agent's speaking pace, the one speech-rate setting: every sound of its voice lasts this
#: many times the voice's natural length (piper's `length_scale`; espeak-ng's words per minute
#: are its natural `NATURAL_WPM` divided by it). Why slower than natural: the bundled piper
#: voice says 190-210 words a minute at 1.0, hard to follow from a robot; at 1.35 about 165
#: (benchmarks/voice.py measures and prints each voice's rate).
SPEECH_LENGTH_SCALE = 1.35

SPEAKERS: dict[str, Callable[[Settings], Speaker]] = {
    "piper": lambda s: PiperSpeaker(voice=s.tts.voice, output_device=s.tts.output_device,
                                    length_scale=SPEECH_LENGTH_SCALE),
    "espeak": lambda s: EspeakSpeaker(voice=s.tts.voice or "en-us",
                                      output_device=s.tts.output_device,
                                      words_per_minute=round(NATURAL_WPM / SPEECH_LENGTH_SCALE)),
    "azure": AzureSpeaker,
    "none": lambda s: NoneSpeaker(),
}
"""Every engine `tts.engine` may name."""

OFFLINE_CHAIN = ("piper", "espeak", "none")
"""The voices tried in turn when one cannot run here (the last always can)."""


def offline_speaker(settings: Settings, first: str = "piper") -> Speaker:
    """The first voice of `OFFLINE_CHAIN` from `first` on that can run here."""
    for engine in OFFLINE_CHAIN[OFFLINE_CHAIN.index(first):]:
        try:
            return SPEAKERS[engine](settings)
        except EngineUnavailable as exc:
            log.warning("speaker %s cannot run here (%s)", engine, exc)
    raise AssertionError("the none speaker always builds")  # pragma: no cover


def make_speaker(settings: Settings) -> Speaker:
    """The voice the settings ask for; Azure falls back to piper, piper to espeak-ng, to none."""
    engine = settings.tts.engine
    if engine == "none":
        return SPEAKERS["none"](settings)
    if engine == "azure":
        if not settings.azure.configured:
            log.warning("tts.engine = azure but no Azure key and region are set; using piper")
            return offline_speaker(settings)
        return FallbackSpeaker(SPEAKERS["azure"](settings), lambda: offline_speaker(settings))
    return offline_speaker(settings, first=engine)
