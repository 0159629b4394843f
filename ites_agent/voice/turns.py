"""The voice loop's ear: one audio stream, pushed chunk by chunk, cut into the user's turns
with the agent's own voice gated out. The one turn-taking of every driver.

Why a push-mode core: the app's loop reads its microphone itself (`VoiceLoop.listen` pulls
chunks and feeds them here), but the live driver's audio comes with its camera's frames, in
the driver's thread, and its stop detector needs to know continuously whether the user is
speaking. Both feed the same `Ear`, so resampling, voice activity, the end of a turn, echo
gating and the barge-in listener exist once:

- `push(samples, rate, t_s)`: a chunk at any rate, through one streaming resampler per rate
  (`sound.audio.StreamResampler`: block edges leave no clicks), placed by its time stamp on
  the stream clock: a gap (audio the device lost) is filled with silence and counted in
  `padded`, an overlap is trimmed, so stream time `t` is sample `t * 16000`. `feed(samples)`
  takes 16 kHz audio that is contiguous (a microphone's or a recording's).
- The turns: one `speech.listening.TurnListener` listened to without end (`stream`), so a
  turn may begin before anyone asked for it; each turn goes to `on_turn`, each start and stop
  of the user's speech to `on_speech(active, t_s)`, times on the stream clock.
- Echo gating: from `begin_speaking()` to `end_speaking()` plus `asr.echo_tail_s`, no audio
  reaches the turn listener (the agent never hears itself as the user); a turn open when the
  agent begins is cut there. When the gate opens the listener starts afresh. Callbacks
  (`on_turn`, `on_speech`) come from the thread that feeds, never from the speaking one.
- Barge-in: while the agent speaks, a second listener (speech for `BARGE_START_S` opens a
  turn: longer than a reply's, so a click or a cough does not) hears the room; its turns wait
  in `next_barge()` for the voice loop to decide whether they are commands.

Thread-safe: the live driver pushes from its capture thread while the voice loop speaks from
another; `wait` lets the speaking thread follow the pushed stream's clock.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ites_agent.config import Settings
from ites_agent.speech.audio import RATE, StreamResampler
from ites_agent.speech.listening import TurnListener, Utterance

#: Speech must last this long during the agent's voice before it is heard as a barge-in
#: (longer than a reply's 0.15 s: a cough or a click is shorter).
BARGE_START_S = 0.3
#: A chunk this far (seconds) from where the stream expects it is placed by its time stamp.
PLACE_TOLERANCE_S = 0.002


def _shifted(turn: Utterance | None, offset_s: float) -> Utterance | None:
    """A turn with its times on the stream clock (a listener counts from its reset)."""
    if turn is None:
        return None
    return replace(turn, start_s=turn.start_s + offset_s, end_s=turn.end_s + offset_s,
                   detected_s=turn.detected_s + offset_s)


class Ear:
    """Cut the user's turns out of one stream, the agent's voice gated out (see the module
    docstring)."""

    def __init__(
        self,
        settings: Settings,
        *,
        on_speech: Callable[[bool, float], None] | None = None,
        on_turn: Callable[[Utterance], None] | None = None,
    ) -> None:
        asr = settings.asr
        self.listener = TurnListener.from_settings(settings, on_speech=self._speech)
        self.barge = TurnListener(end_of_turn_s=asr.end_of_turn_s, start_s=BARGE_START_S,
                                  max_turn_s=asr.max_turn_s)
        """The listener of the room while the agent speaks (its own voice detector: a
        detector's state is one stream's)."""
        self.echo_tail_s = float(asr.echo_tail_s)
        self.on_speech = on_speech
        self.on_turn = on_turn
        self.samples = 0
        """Samples of the stream so far (stream time = samples / 16 kHz)."""
        self.padded = 0
        """Samples of silence put into gaps: audio that never came (lost)."""
        self.ended = False
        self.speech_open: float | None = None
        """When the user's speech now going on began (stream seconds), else None."""
        self.waiting = False
        """Whether a voice waits for the pushed stream to go on (`wait`)."""
        self.pusher: int | None = None
        """The thread that pushes (push mode): a voice must not wait for its own thread."""
        self._resamplers: dict[int, StreamResampler] = {}
        self._opened = 0.0  # stream time of the turn listener's last reset
        self._barge_opened = 0.0
        self._speaking = 0
        self._barge_on = False
        self._gate_until: float | None = None
        self._gate_pending = False
        self._barges: deque[Utterance] = deque()
        self._changed = threading.Condition(threading.RLock())

    # -- the clock ---------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Stream time of the next sample."""
        return self.samples / RATE

    @property
    def gated(self) -> bool:
        """Whether the agent's voice (or its echo tail) keeps the room from the listener."""
        return self._speaking > 0 or (self._gate_until is not None
                                      and self.time_s < self._gate_until)

    # -- audio in ----------------------------------------------------------------------------

    def prepare(self, rate: int) -> None:
        """Make the resampler of `rate` now: its first making imports scipy (5.8 s measured
        on a loaded machine), which must not happen in a live driver's frame loop."""
        rate = int(rate)
        if rate != RATE and rate not in self._resamplers:
            self._resamplers[rate] = StreamResampler(rate)

    def push(self, samples: np.ndarray, rate: int, t_s: float | None = None) -> list[Utterance]:
        """A chunk at any rate, at stream time `t_s` (None: right after the last one); the
        turns it completed."""
        self.pusher = threading.get_ident()
        x = self.place(samples, rate, t_s)
        return self.feed(x) if len(x) else []

    def place(self, samples: np.ndarray, rate: int, t_s: float | None = None) -> np.ndarray:
        """A chunk at 16 kHz where it belongs on the stream (what `push` feeds): resampled,
        after silence for a gap since the last chunk, or trimmed where it overlaps it."""
        rate = int(rate)
        if rate == RATE:
            x = np.asarray(samples, np.float32).reshape(-1)
        else:
            self.prepare(rate)
            x = self._resamplers[rate].process(samples)
        if t_s is not None:
            offset = int(round(t_s * RATE)) - self.samples
            if offset > int(PLACE_TOLERANCE_S * RATE):
                x = np.concatenate([np.zeros(offset, np.float32), x])
                self.padded += offset
            elif offset < -int(PLACE_TOLERANCE_S * RATE):
                x = x[min(len(x), -offset):]
        return x

    def feed(self, samples: np.ndarray) -> list[Utterance]:
        """16 kHz audio right after the last: the turns it completed (also told to
        `on_turn`). Gated while the agent speaks: then only the barge-in listener hears it."""
        with self._changed:
            start = self.time_s
            gated = self.gated
            self.samples += len(samples)
            turns: list[Utterance] = []
            if gated and self._gate_pending:  # the agent's voice began: the turn open ends
                self._gate_pending = False
                if self.listener.started_s is not None:
                    turns.append(_shifted(self.listener.finish(), self._opened))
                self._restart(start)
            if gated:
                if self._speaking and self._barge_on:
                    for turn in self.barge.stream(samples):
                        self._barges.append(_shifted(turn, self._barge_opened))
            else:
                if self._gate_until is not None:  # the gate has just opened: start afresh
                    self._gate_until = None
                    self._restart(start)
                turns = [_shifted(t, self._opened) for t in self.listener.stream(samples)]
            self.waiting = False
            self._changed.notify_all()
        for turn in turns:
            if self.on_turn is not None:
                self.on_turn(turn)
        return turns

    def close(self) -> None:
        """The stream has ended (a voice waiting for its audio stops waiting)."""
        with self._changed:
            self.ended = True
            self._changed.notify_all()

    # -- the turn listener -------------------------------------------------------------------

    def _speech(self, active: bool, t: float) -> None:
        """The listener's voice activity, on the stream clock, to `on_speech` (at a stop,
        `speech_open` still says when it began)."""
        t += self._opened
        if active:
            self.speech_open = t
        elif self.speech_open is None:
            return
        if self.on_speech is not None:
            self.on_speech(active, t)
        if not active:
            self.speech_open = None

    def _restart(self, at_s: float) -> None:
        self.listener.reset()
        self._opened = at_s
        if self.speech_open is not None:  # reset mid-speech: that speech has ended here
            self._speech(False, at_s - self._opened)

    def restart(self) -> None:
        """Listen afresh from now (a reply asked for now: what came before is not its)."""
        with self._changed:
            self._restart(self.time_s)

    def pending(self) -> Utterance | None:
        """The turn as it will be if the silence just begun lasts (`TurnListener.pending`)."""
        return _shifted(self.listener.pending(), self._opened)

    @property
    def started_s(self) -> float | None:
        """When the turn being heard started (stream seconds), None before anyone spoke."""
        start = self.listener.started_s
        return None if start is None else start + self._opened

    def finish(self) -> Utterance | None:
        """The stream ended: the speech so far, if a turn had started."""
        return _shifted(self.listener.finish(), self._opened)

    # -- the agent's voice -------------------------------------------------------------------

    def begin_speaking(self, *, barge_in: bool = True) -> None:
        """The agent's voice starts playing into the room: gate the listener (a turn open
        now is cut where the next chunk begins: turns and speech stops are told from the
        pushing thread only); with `barge_in`, hear the room for commands meanwhile."""
        with self._changed:
            self._speaking += 1
            if self._speaking > 1:
                return
            self._gate_pending = True
            self.barge.reset()
            self._barge_opened = self.time_s
            self._barge_on = barge_in
            self._barges.clear()

    def end_speaking(self) -> None:
        """The agent's voice has ended: the gate stays shut for `asr.echo_tail_s` more."""
        with self._changed:
            self._speaking = max(0, self._speaking - 1)
            if not self._speaking:
                self._gate_until = self.time_s + self.echo_tail_s
                self._barges.clear()
            self._changed.notify_all()

    def next_barge(self) -> Utterance | None:
        """The next turn heard over the agent's voice (stream times), or None."""
        with self._changed:
            return self._barges.popleft() if self._barges else None

    def wait(self, until_s: float, timeout_s: float) -> None:
        """Wait (pushed stream) until stream time `until_s`, a barge-in turn, the end of the
        stream, or `timeout_s` of wall time. Meanwhile `waiting` is set (until the next
        chunk comes): a pusher that must keep in step with the voice (a test) pushes then."""
        def ready() -> bool:
            return bool(self.ended or self._barges or self.time_s >= until_s)

        with self._changed:
            if ready():
                return
            self.waiting = True
            self._changed.notify_all()
            self._changed.wait_for(ready, timeout_s)
            self.waiting = False


__all__ = ["BARGE_START_S", "Ear"]
