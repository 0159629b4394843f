"""Listening for one live turn: wait for speech, take it, end the turn soon after it stops.

Why a turn ends on silence and not on a button: the demonstrator's hands are busy. The end of a
turn is voice activity (`vad.StreamingVad`) staying below 0.5 for `asr.end_of_turn_s` (0.25 s).
Silero's probability stays high for about 0.2 s after the last phoneme of the real recordings,
so that gives a decision 0.47 s after the annotated end of speech on average and 0.60 s at
worst over the 21 instructions (`benchmarks/speech.py`), 0.35-0.45 s on synthesized speech (a
test checks <= 0.6 s). Longer silences would be safer for speakers who pause mid-sentence;
none of the 21 instructions was split at 0.25 s. A start
needs 0.15 s of speech, so a click or a cough does not open a turn; 0.5 s of audio from before
the start is kept, so the first syllable is not cut.

Turn-taking around the agent's own voice (echo gating, barge-in) is the voice loop's
(`ites_agent.voice.loop`); this module only cuts turns out of a stream.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from ites_agent.speech.vad import VAD_RATE, SpeechStarted, SpeechStopped, StreamingVad, VadState

if TYPE_CHECKING:
    from ites_agent.config import Settings

#: Speech must last this long before a turn starts.
START_S = 0.15
#: Audio kept from before the detected start.
PREROLL_S = 0.5
#: Audio kept after the end of speech (a turn is cut this long after voice activity fell).
TAIL_S = 0.1


@dataclass
class Utterance:
    """One turn's speech (16 kHz mono) and where in the stream it lay."""

    samples: np.ndarray
    sample_rate: int
    start_s: float
    """When speech started, in stream seconds."""
    end_s: float
    """When speech ended, as voice activity saw it."""
    detected_s: float
    """When the end of the turn was decided (stream seconds): `detected_s - end_s` is the
    end-of-turn delay."""
    ended_by: Literal["silence", "max_length", "end_of_stream"]


def turn_vad(end_of_turn_s: float, *, start_s: float = START_S, threshold: float = 0.5,
             release: float | None = None) -> StreamingVad:
    """The end-of-turn detector every listener here uses (replies, push-to-talk, the live
    teacher's instructions): speech for `start_s` opens a turn, voice activity below `release`
    for `end_of_turn_s` ends it. Release at the start threshold (not silero's usual 0.15
    lower): ends a turn ~20 ms sooner on the real recordings and split none of them."""
    vad = StreamingVad(VAD_RATE, threshold=threshold, start_s=start_s, stop_s=end_of_turn_s)
    vad.release = release if release is not None else threshold
    return vad


class TurnListener:
    """Feeds 16 kHz chunks to a streaming VAD and cuts out the first complete utterance."""

    @classmethod
    def from_settings(cls, settings: Settings, **options) -> TurnListener:
        """The listener the settings ask for (`asr.end_of_turn_s`, `asr.max_turn_s`)."""
        asr = settings.asr
        return cls(end_of_turn_s=asr.end_of_turn_s, max_turn_s=asr.max_turn_s, **options)

    def __init__(
        self,
        *,
        end_of_turn_s: float = 0.25,
        start_s: float = START_S,
        max_turn_s: float = 20.0,
        preroll_s: float = PREROLL_S,
        threshold: float = 0.5,
        release: float | None = None,
        vad: StreamingVad | None = None,
        on_speech: Callable[[bool, float], None] | None = None,
    ) -> None:
        if vad is None:
            vad = turn_vad(end_of_turn_s, start_s=start_s, threshold=threshold, release=release)
        else:
            vad.start_s, vad.stop_s = start_s, end_of_turn_s
            vad.release = release if release is not None else vad.threshold
        self.vad = vad
        self.max_turn_s = max_turn_s
        self.preroll = int(preroll_s * VAD_RATE)
        self.on_speech = on_speech
        """Told each start (True) and stop (False) of voice activity, at its time since the
        last `reset` (the stop detector of live teaching needs speech on/off)."""
        self.reset()

    def reset(self) -> None:
        """Start listening afresh (after the agent spoke, or for the next turn)."""
        self.vad.reset()
        self._base = 0  # stream samples before this turn's first sample kept
        self._buffer: deque[np.ndarray] = deque()
        self._buffered = 0
        self._start: float | None = None
        self._consumed = 0

    def _keep(self, chunk: np.ndarray) -> None:
        self._buffer.append(chunk)
        self._buffered += len(chunk)
        if self._start is None:
            self._trim()

    def _trim(self) -> None:
        """Before speech: keep only the pre-roll."""
        while self._buffer and self._buffered - len(self._buffer[0]) >= self.preroll:
            dropped = self._buffer.popleft()
            self._buffered -= len(dropped)
            self._base += len(dropped)

    def _cut(self, start: float, end: float, detected: float, why) -> Utterance:
        audio = np.concatenate(list(self._buffer)) if self._buffer else np.zeros(0, np.float32)
        lo = max(0, int(start * VAD_RATE) - self.preroll - self._base)
        hi = max(lo, int(end * VAD_RATE) - self._base + int(TAIL_S * VAD_RATE))
        return Utterance(audio[lo:hi].astype(np.float32), VAD_RATE, start, end, detected, why)

    def feed(self, chunk: np.ndarray) -> Utterance | None:
        """Process one 16 kHz chunk; the utterance when this chunk completed a turn (then
        `reset` before the next turn)."""
        turns = self._push(chunk, continuous=False)
        return turns[0] if turns else None

    def stream(self, chunk: np.ndarray) -> list[Utterance]:
        """Process one 16 kHz chunk of a stream listened to without end: the turns this
        chunk completed; after each the listener listens on (its detector's state kept), so
        a turn may begin before anyone asked for it (live teaching: demonstrators speak
        before the prompt)."""
        return self._push(chunk, continuous=True)

    def _push(self, chunk: np.ndarray, *, continuous: bool) -> list[Utterance]:
        chunk = np.asarray(chunk, dtype=np.float32).reshape(-1)
        self._keep(chunk)
        self._consumed += len(chunk)
        now = self._consumed / VAD_RATE
        turns: list[Utterance] = []
        for event in self.vad.push(chunk):
            if isinstance(event, SpeechStarted) and self._start is None:
                self._start = event.t
                if self.on_speech is not None:
                    self.on_speech(True, event.t)
            elif isinstance(event, SpeechStopped):
                if self.on_speech is not None:
                    self.on_speech(False, event.t)
                if self._start is None:
                    continue  # the end of a turn already cut at its longest
                turns.append(self._cut(self._start, event.t, now, "silence"))
                if not continuous:
                    return turns
                self._next_turn()
        if self._start is not None and now - self._start >= self.max_turn_s:
            turns.append(self._cut(self._start, now, now, "max_length"))
            if continuous:
                self._next_turn()
        return turns

    def _next_turn(self) -> None:
        """A turn was cut: listen on for the next one."""
        self._start = None
        self._trim()

    def pending(self) -> Utterance | None:
        """The turn as it will be cut if the silence that has begun lasts `end_of_turn_s`:
        all its audio is in once `TAIL_S` of the silence is, and the turn then cut holds the
        same samples. None while speech goes on (or before that). Why: the recognizer can
        start on it while the end of the turn is still being waited for."""
        if self._start is None or self.vad.state is not VadState.STOPPING:
            return None
        since = self.vad._since  # when the silence began (StreamingVad keeps it privately)
        now = self._consumed / VAD_RATE
        if now < since + TAIL_S:
            return None
        return self._cut(self._start, since, now, "silence")

    @property
    def started_s(self) -> float | None:
        """When the turn being heard started (stream seconds), None before anyone spoke."""
        return self._start

    def finish(self) -> Utterance | None:
        """The stream ended: the speech so far, if a turn had started."""
        if self._start is None:
            return None
        now = self._consumed / VAD_RATE
        return self._cut(self._start, now, now, "end_of_stream")


def listen(
    chunks: Iterable[np.ndarray],
    *,
    end_of_turn_s: float = 0.25,
    timeout_s: float | None = 10.0,
    max_turn_s: float = 20.0,
    listener: TurnListener | None = None,
) -> Utterance | None:
    """The first utterance in a stream of 16 kHz chunks; None when no speech began in time."""
    turn = listener or TurnListener(end_of_turn_s=end_of_turn_s, max_turn_s=max_turn_s)
    turn.reset()
    for chunk in chunks:
        utterance = turn.feed(chunk)
        if utterance is not None:
            return utterance
        waited = turn._consumed / VAD_RATE
        if timeout_s is not None and turn.started_s is None and waited >= timeout_s:
            return None
    return turn.finish()


def chunked(samples: np.ndarray, chunk_s: float = 0.032) -> Iterator[np.ndarray]:
    """A recording as the chunks a microphone would deliver (for files and tests)."""
    n = max(1, int(chunk_s * VAD_RATE))
    for i in range(0, len(samples), n):
        yield samples[i : i + n]
