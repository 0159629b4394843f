"""The hands-free voice driver: the agent speaks each question and hears each answer.

The turn-taking itself is the speech package's (`ites_agent.speech.listening`): `HalfDuplex`
speaks with the microphone gated (closed while the agent's voice plays and for
`asr.echo_tail_s` after it, so the agent never hears itself as the user) and then listens for
one turn, which voice activity ends after `asr.end_of_turn_s` of silence. This module adds what
the dialogue decides:
- `Recognizers`: which recognizer hears a reply (the question's purpose; a command grammar
  with a fallback to the free-reply recognizer, whisper's quick reply pass, for free-text
  corrections);
- `VoiceDriver`: the manager run with `script.drive`, every `Say` spoken, every `Listen`
  answered by voice, jobs inline; it records how long each answer took to start;
- `RecordedMicrophone`: a recording played as the microphone (tests, benchmarks, replaying a
  session's replies), and `cut_reply` for the scripted runner's WAV replies.

Typed answers work beside it in the app; this driver is for teaching with the hands busy.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ites_agent.config import Settings, get_settings
from ites_agent.dialogue.actions import Action, Listen, Say
from ites_agent.dialogue.events import Event, UtteranceHeard
from ites_agent.dialogue.manager import DialogueManager
from ites_agent.dialogue.script import RunResult, drive

RATE = 16000

#: Reply intents a command grammar can say in full: no free text follows them.
_CLOSED_INTENTS = frozenset({"CONFIRM", "REJECT", "IGNORE", "MERGE", "UNDO", "HELP", "REDO"})


class RecordedMicrophone:
    """A recording played as a microphone: `chunks()` goes on where the last turn stopped.

    Like `speech.microphone.Microphone` it has a `gate` (set by `HalfDuplex`), `drain()` and
    16 kHz `chunks()`; while the gate is closed the recording does not advance, as a live
    microphone's audio is dropped while the agent speaks.
    """

    def __init__(self, samples: np.ndarray, sample_rate: int = RATE, chunk_s: float = 0.032,
                 realtime: bool = False) -> None:
        from ites_agent.speech.vad import to_vad_rate

        self.samples = to_vad_rate(np.asarray(samples, dtype=np.float32), sample_rate)
        self.rate = RATE
        self.chunk = max(1, int(chunk_s * RATE))
        self.realtime = realtime
        self.position = 0
        self.gate = None

    def chunks(self, timeout_s: float = 1.0) -> Iterator[np.ndarray]:
        """The rest of the recording, chunk by chunk (ends with the recording)."""
        while self.position < len(self.samples):
            chunk = self.samples[self.position:self.position + self.chunk]
            self.position += len(chunk)
            if self.realtime:
                time.sleep(len(chunk) / RATE)
            yield chunk

    def drain(self) -> None:
        """A recording holds no echo of the agent: nothing to drop."""


def cut_reply(samples: np.ndarray, settings: Settings | None = None) -> np.ndarray:
    """The spoken part of a recorded reply, cut as live listening cuts a turn (so a recording
    with silence around it is heard as the microphone would hear it)."""
    from ites_agent.speech.listening import TurnListener, chunked, listen

    turn = listen(chunked(np.asarray(samples, dtype=np.float32)), timeout_s=None,
                  listener=TurnListener.from_settings(settings))
    return turn.samples if turn is not None else np.zeros(0, np.float32)


class Recognizers:
    """Which recognizer hears a reply: the configured one for the question's purpose.

    When replies go to a command grammar (`asr.command_engine = "pocketsphinx"`), a reply the
    grammar hears as a closed command (yes, no, ignore segment 2, merge 2 and 3, undo...) is
    taken at once (tens of milliseconds); one it hears as a correction or not at all is heard
    again by the free-reply recognizer (`free_reply`), because a correction carries free text
    ("segment 3 says close the fridge") that no grammar holds, and a grammar forces any speech
    onto its nearest phrase.
    """

    def __init__(self, settings: Settings | None = None, made: dict[str, Any] | None = None,
                 parse: Callable[[str], Any] | None = None):
        self.settings = settings or get_settings()
        self._made: dict[str, Any] = dict(made or {})
        self._parse = parse

    def get(self, purpose: str) -> Any:
        """The recognizer for `purpose` ("command" or "instruction")."""
        if purpose not in self._made:
            from ites_agent.speech.recognizers import make_recognizer

            self._made[purpose] = make_recognizer(self.settings, purpose=purpose)
        return self._made[purpose]

    def free_reply(self) -> Any:
        """The recognizer of a reply the grammar cannot hold: the configured engine heard as
        for a short reply (whisper's one quick pass with the command prompt, Azure with the
        command phrases), not as an instruction of the demonstration (the guard's passes over
        30 s windows cost seconds while the user waits)."""
        if "free" not in self._made:
            from ites_agent.speech.recognizers import make_recognizer

            free = self.settings.model_copy(deep=True)
            free.asr.command_engine = "same"
            self._made["free"] = make_recognizer(free, purpose="command")
        return self._made["free"]

    def _closed(self, text: str) -> bool:
        if self._parse is None:
            from ites_agent.language.intents import parse_intent

            self._parse = parse_intent
        return getattr(self._parse(text), "intent", "UNKNOWN") in _CLOSED_INTENTS

    def hear(self, samples: np.ndarray, listen: Listen) -> UtteranceHeard:
        """Transcribe one reply for the question `listen` asks."""
        result = self.get(listen.purpose).transcribe(samples, RATE, hints=listen.hints)
        grammar = listen.purpose == "command" and result.engine == "pocketsphinx"
        if grammar and not self._closed(result.text):
            result = self.free_reply().transcribe(samples, RATE, hints=listen.hints)
        return UtteranceHeard(result.text, confidence=result.confidence, audio=samples,
                              via="speech", engine=result.engine)


class VoiceDriver:
    """Speak every `Say`, answer every `Listen` by voice, run jobs inline.

    `duplex` is a `speech.listening.HalfDuplex` (or anything with `say(text)` and `hear()`
    returning an utterance with `samples`, `end_s` and `detected_s`).
    """

    def __init__(
        self,
        manager: DialogueManager,
        duplex: Any,
        recognizers: Recognizers,
        execute: Callable[[Action], Event],
        max_silences: int = 3,
        on_turn: Callable[[str, str], None] | None = None,
    ) -> None:
        self.manager = manager
        self.duplex = duplex
        self.recognizers = recognizers
        self.execute = execute
        self.max_silences = max_silences
        self.on_turn = on_turn
        self.latencies: list[float] = []
        """Seconds from the end of each reply's speech to the agent starting its answer: the
        end-of-turn wait (stream time) plus the time to recognize and decide, up to the
        moment the answer is handed to the speaker. The end of speech is where voice activity
        saw it, about 0.1 s after the sound stops; benchmarks/dialogue.py measures from the
        sound itself and adds the synthesis of the answer's first sentence."""
        self._pending: tuple[float, float] | None = None
        self._silences = 0

    def _say(self, say: Say) -> None:
        if self.on_turn:
            self.on_turn("agent", say.text)
        if self._pending is not None:
            wait, heard_at = self._pending
            self._pending = None
            self.latencies.append(wait + (time.perf_counter() - heard_at))
        self.duplex.say(say.text)

    def _answer(self, listen: Listen) -> UtteranceHeard | None:
        turn = self.duplex.hear()
        if turn is None or not len(turn.samples):
            self._silences += 1
            if self._silences >= self.max_silences:
                return None
            return UtteranceHeard("", via="speech")
        self._silences = 0
        heard_at = time.perf_counter()
        event = self.recognizers.hear(turn.samples, listen)
        self._pending = (max(0.0, turn.detected_s - turn.end_s), heard_at)
        if self.on_turn:
            self.on_turn("user", event.text)
        return event

    def run(self) -> RunResult:
        """Hold the whole conversation; returns how it ended."""
        return drive(self.manager, self._answer, self.execute, on_say=self._say)


def make_speaker_or_none(settings: Settings | None = None) -> Any:
    """The configured speaker, or None when the engine is `none`."""
    settings = settings or get_settings()
    if settings.tts.engine == "none":
        return None
    from ites_agent.speech.speakers import make_speaker

    return make_speaker(settings)
