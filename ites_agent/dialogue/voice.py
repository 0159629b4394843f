"""The hands-free voice driver: the agent speaks each question and hears each answer.

Pieces, each small and replaceable:
- `TurnListener` cuts one reply out of a stream of microphone chunks with the streaming voice
  activity detector (speech must start within `start_timeout_s`; the turn ends after
  `stop_s` of silence). The app's push-to-talk key uses it too.
- `MicrophoneSource` reads 16 kHz chunks from the speech package's microphone; `drain()`
  drops what was captured while the agent was speaking. That is the gate that keeps the
  agent's own voice from being heard as the user: speaking and listening take turns, and the
  audio captured during speech is thrown away before listening starts.
- `VoiceDriver` runs the manager with `script.drive`: a `Say` is spoken by the configured
  speaker, a `Listen` is answered by the listener and the configured recognizer for its
  purpose (`command` for replies, `instruction` for steps), jobs run inline.

Typed answers work beside it in the app; this driver is for teaching with the hands busy.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ites_agent.config import Settings, get_settings
from ites_agent.dialogue.actions import Action, Listen, Say
from ites_agent.dialogue.events import Event, UtteranceHeard
from ites_agent.dialogue.manager import DialogueManager
from ites_agent.dialogue.script import RunResult, drive

RATE = 16000


class ChunkSource(Protocol):
    """Something that yields audio chunks (a microphone, or a recording played back)."""

    sample_rate: int

    def read(self) -> np.ndarray | None:
        """The next chunk (mono float32); None when the stream has ended."""

    def drain(self) -> None:
        """Drop everything captured so far (called after the agent has spoken)."""


@dataclass
class ArraySource:
    """A recording played as a stream of chunks, optionally in real time (tests, benchmarks)."""

    samples: np.ndarray
    sample_rate: int = RATE
    chunk_s: float = 0.032
    realtime: bool = False
    position: int = 0

    def read(self) -> np.ndarray | None:
        """The next chunk, or None at the end."""
        if self.position >= len(self.samples):
            return None
        n = int(self.chunk_s * self.sample_rate)
        chunk = self.samples[self.position:self.position + n]
        self.position += n
        if self.realtime:
            time.sleep(len(chunk) / self.sample_rate)
        return np.asarray(chunk, dtype=np.float32)

    def drain(self) -> None:
        """A recording holds no echo of the agent: nothing to drop."""


class MicrophoneSource:
    """The configured microphone (`ites_agent.speech.microphone`) as a chunk source at 16 kHz.

    Opening it raises a one-line `DeviceNotFound` / `EngineUnavailable` when there is none.
    """

    sample_rate = RATE

    def __init__(self, settings: Settings | None = None) -> None:
        from ites_agent.speech.microphone import Microphone

        self._mic = Microphone.from_settings(settings or get_settings())
        self._mic.__enter__()
        self._chunks = self._mic.chunks()

    def read(self) -> np.ndarray | None:
        """The next 16 kHz chunk (blocks until it arrives)."""
        return next(self._chunks, None)

    def drain(self) -> None:
        """Drop what was captured while the agent spoke."""
        self._mic.drain()

    def close(self) -> None:
        """Stop the input stream."""
        self._mic.__exit__(None, None, None)


@dataclass
class Heard:
    """One reply cut from the stream: 16 kHz samples and when speech stopped (stream time)."""

    samples: np.ndarray
    speech_end_s: float
    detected_s: float = 0.0
    """Stream time when the end of the turn was detected (speech end + the stop duration)."""
    detected_at: float = field(default_factory=time.perf_counter)
    """perf_counter() when the end of the turn was detected."""


class TurnListener:
    """Cut one utterance from a chunk stream: from speech start to `stop_s` of silence."""

    def __init__(self, source: ChunkSource, stop_s: float = 0.6, start_timeout_s: float = 10.0,
                 max_s: float = 20.0, preroll_s: float = 0.3, vad: Any = None) -> None:
        self.source = source
        self.stop_s = stop_s
        self.start_timeout_s = start_timeout_s
        self.max_s = max_s
        self.preroll_s = preroll_s
        self._vad = vad

    def _make_vad(self):
        from ites_agent.speech.vad import StreamingVad

        if self._vad is None:
            self._vad = StreamingVad(RATE, stop_s=self.stop_s)
        self._vad.reset()
        return self._vad

    def listen(self) -> Heard | None:
        """The next reply, or None when nobody spoke in time (or the stream ended)."""
        from ites_agent.speech.vad import SpeechStarted, SpeechStopped, to_vad_rate

        vad = self._make_vad()
        audio: list[np.ndarray] = []
        total = 0
        start: float | None = None
        while True:
            chunk = self.source.read()
            if chunk is None:
                break
            x = to_vad_rate(chunk, self.source.sample_rate)
            audio.append(x)
            total += len(x)
            for event in vad.push(x):
                if isinstance(event, SpeechStarted) and start is None:
                    start = event.t
                elif isinstance(event, SpeechStopped) and start is not None:
                    return Heard(self._cut(audio, start, event.t), event.t, total / RATE)
            now = total / RATE
            if start is None and now > self.start_timeout_s:
                return None
            if start is not None and now - start > self.max_s:
                return Heard(self._cut(audio, start, now), now, now)
        if start is not None:
            return Heard(self._cut(audio, start, total / RATE), total / RATE, total / RATE)
        return None

    def _cut(self, audio: list[np.ndarray], start: float, end: float) -> np.ndarray:
        x = np.concatenate(audio)
        a = max(0, int((start - self.preroll_s) * RATE))
        b = min(len(x), int((end + 0.15) * RATE))
        return x[a:b]


#: Reply intents a command grammar can say in full: no free text follows them.
_CLOSED_INTENTS = frozenset({"CONFIRM", "REJECT", "IGNORE", "MERGE", "UNDO", "HELP", "REDO"})


class Recognizers:
    """Which recognizer hears a reply: the configured one for the question's purpose.

    When replies go to a command grammar (`asr.command_engine = "pocketsphinx"`), a reply the
    grammar hears as a closed command (yes, no, ignore segment 2, merge 2 and 3, undo...) is
    taken at once (tens of milliseconds); one it hears as a correction or not at all is heard
    again by the instruction recognizer, because a correction carries free text ("segment 3
    says close the fridge") that no grammar holds, and a grammar forces any speech onto its
    nearest phrase.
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
            result = self.get("instruction").transcribe(samples, RATE, hints=listen.hints)
        return UtteranceHeard(result.text, confidence=result.confidence, audio=samples,
                              via="speech", engine=result.engine)


def cut_reply(samples: np.ndarray, sample_rate: int = RATE) -> np.ndarray:
    """The spoken part of a recorded reply, cut by the same voice activity detector as live
    listening (a recording with silence around it is heard as the microphone would hear it)."""
    source = ArraySource(np.asarray(samples, dtype=np.float32), sample_rate)
    heard = TurnListener(source, start_timeout_s=1e9).listen()
    return heard.samples if heard is not None else np.zeros(0, np.float32)


class VoiceDriver:
    """Speak every `Say`, answer every `Listen` from the microphone, run jobs inline."""

    def __init__(
        self,
        manager: DialogueManager,
        speaker: Any,
        listener: TurnListener,
        recognizers: Recognizers,
        execute: Callable[[Action], Event],
        max_silences: int = 3,
        on_turn: Callable[[str, str], None] | None = None,
    ) -> None:
        self.manager = manager
        self.speaker = speaker
        self.listener = listener
        self.recognizers = recognizers
        self.execute = execute
        self.max_silences = max_silences
        self.on_turn = on_turn
        self.latencies: list[float] = []
        """Seconds from detecting the end of each reply to the agent starting to answer."""
        self._heard_at: float | None = None
        self._silences = 0

    def _say(self, say: Say) -> None:
        if self._heard_at is not None:
            self.latencies.append(time.perf_counter() - self._heard_at)
            self._heard_at = None
        if self.on_turn:
            self.on_turn("agent", say.text)
        if self.speaker is not None:
            self.speaker.speak(say.text)
        # the gate: what the microphone caught while the agent spoke is not the user
        self.listener.source.drain()

    def _answer(self, listen: Listen) -> UtteranceHeard | None:
        heard = self.listener.listen()
        if heard is None:
            self._silences += 1
            if self._silences >= self.max_silences:
                return None
            return UtteranceHeard("", via="speech")
        self._silences = 0
        event = self.recognizers.hear(heard.samples, listen)
        self._heard_at = heard.detected_at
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
