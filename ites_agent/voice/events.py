"""What the voice loop reports while it works: typed events for screens, logs and benchmarks.

Why events and not calls into a screen: the loop runs in a worker thread (the app) or alone
(headless), and knows no widget. The app shows "listening" from `Listening`, the benchmark
reads the answer latency from `Answered`, tests read `BargedIn` and `EchoIgnored`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VoiceEvent:
    """Base of every voice-loop event; `t_s` is the audio source's stream time."""

    t_s: float


@dataclass(frozen=True)
class Listening(VoiceEvent):
    """The microphone is open for the answer to `question`."""

    question: str


@dataclass(frozen=True)
class Silence(VoiceEvent):
    """Nobody spoke within `asr.listen_timeout_s` after `question` (the `count`-th in a row)."""

    question: str
    count: int


@dataclass(frozen=True)
class HeardSpeech(VoiceEvent):
    """A turn ended and was recognized."""

    text: str
    confidence: float | None
    engine: str | None
    end_of_turn_s: float
    """From the end of speech (voice activity) to the end of the turn being decided."""
    recognize_s: float
    """Wall time the recognizer took."""


@dataclass(frozen=True)
class Spoke(VoiceEvent):
    """The agent began to say `text`; `duration_s` is its first sentence's voice (the rest
    is synthesized while that plays)."""

    text: str
    duration_s: float


@dataclass(frozen=True)
class Answered(VoiceEvent):
    """The agent began its answer `latency_s` after the end of the user's speech (its first
    sample went to the player), the sum of the parts below."""

    latency_s: float
    end_of_turn_s: float = 0.0
    """Stream time from the end of speech to the end of the turn being decided."""
    recognize_s: float = 0.0
    """Wall time of hearing the turn (`Hearing.hear`)."""
    decide_s: float = 0.0
    """Wall time from the hearing to the answer being asked for (the dialogue's intent and
    decision)."""
    synthesize_s: float = 0.0
    """Wall time of synthesizing the answer's first sentence (to its first sample out)."""


@dataclass(frozen=True)
class BargedIn(VoiceEvent):
    """The user cut the agent's `said` short with the command `text`."""

    text: str
    said: str


@dataclass(frozen=True)
class NotABargeIn(VoiceEvent):
    """Speech during the agent's voice that did not interrupt it: `why` is `backchannel`,
    `no words`, `echo` (the agent's own words) or `not a command`."""

    text: str
    why: str


__all__ = ["Answered", "BargedIn", "HeardSpeech", "Listening", "NotABargeIn", "Silence",
           "Spoke", "VoiceEvent"]
