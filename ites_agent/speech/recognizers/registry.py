"""The recognizers by name: `asr.engine` (and `asr.command_engine`) -> a factory.

Why a table: adding an engine is one module with a class that has `name` and `transcribe`
(`base.Recognizer`) plus one line here; nothing else branches on engine names. Each engine
imports its SDK and loads its model in its own constructor, so importing this table is cheap.
`ScriptedRecognizer` is not in it: it needs its texts, so tests and scripted dialogues build
it in code.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from ites_agent.config import Settings
from ites_agent.speech.recognizers.azure import AzureRecognizer
from ites_agent.speech.recognizers.base import FallbackRecognizer, Purpose, Recognizer
from ites_agent.speech.recognizers.pocketsphinx import PocketSphinxRecognizer
from ites_agent.speech.recognizers.whisper import WhisperRecognizer

log = logging.getLogger(__name__)

#: factory(settings, purpose) -> a recognizer.
Factory = Callable[[Settings, Purpose], Recognizer]


def _whisper(settings: Settings, purpose: Purpose) -> Recognizer:
    return WhisperRecognizer.shared(settings, purpose=purpose)


def _azure(settings: Settings, purpose: Purpose) -> Recognizer:
    """Azure, falling back to whisper when it fails (offline, bad key) and saying so."""
    if not settings.azure.configured:
        log.warning("asr.engine = azure but no Azure key and region are set; using whisper")
        return _whisper(settings, purpose)
    return FallbackRecognizer(AzureRecognizer(settings, purpose=purpose),
                              lambda: _whisper(settings, purpose))


def _pocketsphinx(settings: Settings, purpose: Purpose) -> Recognizer:
    return PocketSphinxRecognizer()


RECOGNIZERS: dict[str, Factory] = {
    "whisper": _whisper,
    "azure": _azure,
    "pocketsphinx": _pocketsphinx,
}
"""Every engine `asr.engine` may name (config's `AsrEngine` lists the same names)."""


def make_recognizer(
    settings: Settings, *, purpose: Purpose = "instruction"
) -> Recognizer:
    """The recognizer the settings ask for.

    - `purpose="command"` with `asr.command_engine = "pocketsphinx"`: the JSGF grammar engine;
    - otherwise `asr.engine`: whisper (offline, the default), azure (falls back to whisper), or
      pocketsphinx. An Azure key alone does not switch the engine: `asr.engine = "azure"` does.
    """
    asr = settings.asr
    engine = "pocketsphinx" if purpose == "command" and asr.command_engine == "pocketsphinx" \
        else asr.engine
    return RECOGNIZERS[engine](settings, purpose)
