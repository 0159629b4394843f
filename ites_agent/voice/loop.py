"""The one voice loop: audio in -> voice activity -> end of turn -> recognizer -> the dialogue
-> the agent's voice, with echo gating and barge-in.

Why one loop: the app (hands-free review, push-to-talk), the headless runner (a script's WAV
replies) and the live driver all speak and listen, and each used to do its own turn-taking.
`VoiceLoop` does it once, over any `AudioSource`:

- `listen()` cuts one turn: speech for 0.15 s opens it, voice activity below 0.5 for
  `asr.end_of_turn_s` ends it (`speech.listening.TurnListener`); None after
  `asr.listen_timeout_s` with nobody speaking.
- `say(text)` is half-duplex: while the agent's voice plays, and for `asr.echo_tail_s` after,
  no audio reaches the reply listener, so the agent never hears itself as the user (echo
  gating, on the stream clock of the source: a room recording's audio of that time is
  skipped, a microphone's is read and dropped).
- Barge-in (`asr.barge_in`, on unless set off): meanwhile a second listener hears the room.
  A turn of at least `voice.turns.BARGE_START_S` of speech is recognized in the current question's
  context; it cuts the read-back short only when it is a command (ignore, merge, undo, help,
  a correction...). A backchannel ("mhm", "ok", "yeah"), a cough or noise (no words, or words
  the parser does not understand), or the agent's own words coming back through the room
  (echo) do not interrupt. The command then answers the question the read-back led to.
- `hear(listen)` is `listen` + `Hearing.hear` (the recognizer in context), and `run` holds a
  whole dialogue with `dispatch.drive`. The hearing starts ahead, in a second thread, as soon
  as the turn's audio is all in (`TurnListener.pending`: 0.1 s into the silence), while the
  rest of `asr.end_of_turn_s` is waited for; if the user speaks on, it is dropped and the
  longer turn heard. The same samples are heard either way, so only the time differs. (The
  gain is at most the wait's last 0.15 s, and pocketsphinx holds the GIL while it decodes,
  which can delay the voice detector meanwhile: at load 15 on 2 cores no gain was
  measurable, median 2.99 s against 3.04 s over 12 pairs, not yet re-measured quietly;
  `hear_ahead=False` turns it off, `benchmarks/voice.py --no-hear-ahead` compares.)

Two ways in, one ear (`voice.turns.Ear`: resampling, voice activity, end of turn, echo gate,
barge-in listener):
- pull mode, `VoiceLoop(source, ...)`: `listen`, `hear` and `say` read the source (a
  microphone, a recording) and feed the ear (the app, the script runner, the benchmark);
- push mode, `VoiceLoop(None, ..., room=...)`: another thread pushes the audio
  (`push(samples, rate, t_s)`: the live driver, whose microphone comes with its camera), the
  ear tells `on_speech` and `on_turn` as it cuts turns, and `say` (from a third thread)
  gates the ear while the voice plays and hears barge-ins from the pushed stream exactly as
  in pull mode.

Events (`voice.events`) go to `on_event` for screens, logs and the benchmark.
"""

from __future__ import annotations

import logging
import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from ites_agent.config import Settings
from ites_agent.dialogue.actions import Listen, Say
from ites_agent.dialogue.events import UtteranceHeard
from ites_agent.dialogue.prompts import Prompts, default_file
from ites_agent.errors import ItesError
from ites_agent.speech.audio import RATE, resample
from ites_agent.speech.listening import Utterance
from ites_agent.speech.speakers.base import first_clause, sentences, stream
from ites_agent.voice.dispatch import Executor, RunResult, drive
from ites_agent.voice.events import (
    Answered,
    BargedIn,
    HeardSpeech,
    Listening,
    NotABargeIn,
    Silence,
    Spoke,
    VoiceEvent,
)
from ites_agent.voice.hearing import Hearing
from ites_agent.voice.output import Player, SilentPlayer
from ites_agent.voice.sources import AudioSource, is_room
from ites_agent.voice.turns import Ear

log = logging.getLogger(__name__)

#: What the agent says to itself to warm its engines (`VoiceLoop.warm`; never played).
WARM_WORD = "yes"
#: A first piece of at most this many words is kept once synthesized (`FirstPieces`).
FIRST_PIECE_WORDS = 4
#: How many first pieces are kept per speaker (the least recently used goes first).
FIRST_PIECES_KEPT = 64


class FirstPieces:
    """The voice of short first pieces of answers ("Did you mean:", "All right,"), kept per
    speaker and text once synthesized, the least recently used dropped beyond `kept`.

    Why: the answer's latency ends with its first piece, and the same few words open many
    answers; kept, they play at once. Why per speaker and not per loop: a driver (the
    benchmark, a script runner) may build a loop per reply with one speaker. Keyed by the
    speaker object (weakly: a speaker gone takes its pieces along) and its current name (a
    fallback speaker that switched voices gets new pieces). The same text gives the same
    words whether kept or made now; the samples are read-only. Thread-safe."""

    def __init__(self, kept: int = FIRST_PIECES_KEPT) -> None:
        self.kept = kept
        self._by_speaker: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()

    def _table(self, speaker: Any) -> OrderedDict:
        table = self._by_speaker.get(speaker)
        if table is None:
            table = self._by_speaker[speaker] = OrderedDict()
        return table

    def get(self, speaker: Any, text: str) -> list[tuple[np.ndarray, int]] | None:
        """The kept pieces of `text` in `speaker`'s voice, or None."""
        key = (str(getattr(speaker, "name", "")), text)
        with self._lock:
            table = self._table(speaker)
            pieces = table.get(key)
            if pieces is not None:
                table.move_to_end(key)
            return pieces

    def pieces(self, speaker: Any, text: str) -> list[tuple[np.ndarray, int]]:
        """`text` in `speaker`'s voice, kept or synthesized now (and kept)."""
        kept = self.get(speaker, text)
        if kept is not None:
            return kept
        key = (str(getattr(speaker, "name", "")), text)  # before: a fallback renames itself
        made = []
        for samples, rate in sentences(speaker, text):
            samples = np.array(samples, np.float32)
            samples.setflags(write=False)
            made.append((samples, rate))
        with self._lock:
            table = self._table(speaker)
            table[key] = made
            table.move_to_end(key)
            while len(table) > self.kept:
                table.popitem(last=False)
        return made


#: The first pieces of every loop's answers (`FirstPieces`).
FIRST_PIECES = FirstPieces()


def constant_heads(prompts: Prompts) -> list[str]:
    """The first pieces the agent's prompts open with whatever their fields hold ("Did you
    mean:" of "Did you mean: {what}?"): short enough to keep (`FIRST_PIECE_WORDS`), known
    before any reply is heard, so `VoiceLoop.warm` synthesizes them ahead."""
    heads: dict[str, None] = {}
    for variants in prompts.say_table.values():
        for template in variants:
            head = first_clause(template)[0]
            if "{" not in head and "}" not in head and len(head.split()) <= FIRST_PIECE_WORDS:
                heads[head] = None
    return list(heads)


#: Intents that cut a read-back short; yes/no and what the parser does not understand don't.
BARGE_INTENTS = frozenset({"IGNORE", "KEEP", "MERGE", "CORRECT", "UNDO", "REDO", "HELP",
                           "SPLIT", "SAVE", "REPEAT", "FINISH"})
#: Backchannels: a listener's "I follow", never a command.
BACKCHANNELS = frozenset({"mhm", "mm", "hmm", "hm", "uh huh", "uh-huh", "ok", "okay", "yeah",
                          "yes", "yep", "right", "sure", "uh", "um", "ah", "oh", "i see",
                          "alright", "all right", "good", "fine"})


def _words(text: str) -> list[str]:
    return "".join(c if c.isalnum() or c in " '" else " " for c in text.lower()).split()


def is_echo(heard: str, said: str) -> bool:
    """Whether `heard` is the agent's own `said` coming back (most of its words are said's)."""
    words = _words(heard)
    if not words:
        return False
    own = set(_words(said))
    return sum(w in own for w in words) / len(words) >= 0.8


class VoiceLoop:
    """Speak and listen over one audio source (see the module docstring).

    `source`: what it reads (pull mode), or None when the audio is pushed (`push`; then
    `room` says whether the agent's voice is heard in it: a live microphone beside a
    loudspeaker; a replay's audio does not hold it). `speaker`: a `speech.speakers` Speaker
    (None: the agent's words are only shown); `player`: where its samples play
    (`voice.output.make_player()`; default silent). `on_speech`, `on_turn`: see `voice.turns`.
    """

    def __init__(
        self,
        source: AudioSource | None,
        hearing: Hearing | None = None,
        *,
        settings: Settings,
        speaker: Any = None,
        player: Player | None = None,
        on_event: Callable[[VoiceEvent], None] | None = None,
        barge_in: bool | None = None,
        hear_ahead: bool = True,
        room: bool | None = None,
        on_speech: Callable[[bool, float], None] | None = None,
        on_turn: Callable[[Utterance], None] | None = None,
    ) -> None:
        self.settings = settings
        self.source = source
        self.room = (is_room(source) if source is not None else True) if room is None else room
        """Whether the audio goes on while the agent speaks (`voice.sources.is_room`)."""
        self.hearing = hearing or Hearing(self.settings)
        self.speaker = speaker
        self.player = player or SilentPlayer()
        self.on_event = on_event
        asr = self.settings.asr
        self.barge_in = bool(getattr(asr, "barge_in", True)) if barge_in is None else barge_in
        self.hear_ahead = hear_ahead
        """Start hearing a turn during its end-of-turn wait (see the module docstring)."""
        self.ear = Ear(self.settings, on_speech=on_speech, on_turn=on_turn)
        self.ended = False
        self.context = Listen("command", "")
        """The question being answered: the context a barge-in is heard in."""
        self.latencies: list[float] = []
        """Seconds from the end of each reply's speech to the agent's answer starting to
        play: the end-of-turn wait (stream time) plus recognizing, deciding and synthesizing
        the answer's first piece (`Answered` has the parts)."""
        self._pending: tuple[float, float, float] | None = None  # wait, heard from, until
        self._chunks: Iterator[np.ndarray] | None = None
        self._pool: ThreadPoolExecutor | None = None

    # -- the stream ------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Stream time: seconds of the audio read (or pushed) so far."""
        return self.ear.time_s

    @property
    def samples_seen(self) -> int:
        """Samples of the audio read (or pushed) so far."""
        return self.ear.samples

    @property
    def pushed(self) -> bool:
        """Whether the audio is pushed (push mode) rather than read from a source."""
        return self.source is None

    def push(self, samples: np.ndarray, sample_rate: int,
             t_s: float | None = None) -> list[Utterance]:
        """Push mode: one chunk of the room at any rate, at stream time `t_s` (None: right
        after the last); the turns it completed (also told to `on_turn`)."""
        return self.ear.push(samples, sample_rate, t_s)

    def close(self) -> None:
        """Push mode: the stream has ended (a voice still playing stops waiting for it)."""
        self.ended = True
        self.ear.close()

    def _next_chunk(self) -> np.ndarray | None:
        """Pull mode: the source's next chunk, fed to the ear by the caller."""
        if self.ended or self.source is None:
            return None
        if self._chunks is None:
            self._chunks = iter(self.source.chunks())
        try:
            return next(self._chunks)
        except StopIteration:
            self.ended = True
            return None

    def _emit(self, event: VoiceEvent) -> None:
        if self.on_event is not None:
            self.on_event(event)

    # -- listening -------------------------------------------------------------------------

    def listen(self, timeout_s: float | None = None,
               stop: Callable[[], bool] | None = None,
               on_pending: Callable[[Utterance], None] | None = None) -> Utterance | None:
        """The user's next turn (times on the stream clock); None after `timeout_s`
        (`asr.listen_timeout_s`) of no speech, when the source has ended, or when `stop()`
        says the answer is no longer wanted (the user typed it) before anyone spoke.
        `on_pending(turn)` is told each turn as it will be if the silence just begun lasts
        (`TurnListener.pending`), once per silence."""
        if self.pushed:
            raise TypeError("a loop whose audio is pushed tells its turns to on_turn")
        timeout = self.settings.asr.listen_timeout_s if timeout_s is None else timeout_s
        self.ear.restart()
        opened = self.time_s
        told: float | None = None
        while True:
            chunk = self._next_chunk()
            if chunk is None:
                return self.ear.finish()
            turns = self.ear.feed(chunk)
            if turns:
                return turns[0]
            if on_pending is not None:
                ahead = self.ear.pending()
                if ahead is not None and ahead.end_s != told:
                    told = ahead.end_s
                    on_pending(ahead)
            if self.ear.started_s is None and (
                    self.time_s - opened >= timeout or (stop is not None and stop())):
                return None

    def hear(self, listen: Listen,
             stop: Callable[[], bool] | None = None) -> UtteranceHeard | None:
        """One reply to `listen`, recognized in its context; None when nobody spoke."""
        self.context = listen
        self._emit(Listening(self.time_s, listen.question))
        ahead: list[tuple[np.ndarray, Future]] = []

        def hear_ahead(turn: Utterance) -> None:
            ahead[:] = [(turn.samples, self._ahead().submit(self.hearing.hear, turn.samples,
                                                            listen))]

        turn = self.listen(stop=stop, on_pending=hear_ahead if self.hear_ahead else None)
        if turn is None or not len(turn.samples):
            return None
        return self._recognize(turn, listen, ahead[0] if ahead else None)

    def _ahead(self) -> ThreadPoolExecutor:
        """The thread that hears a turn while its end is still being waited for."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hear-ahead")
        return self._pool

    def _recognize(self, turn: Utterance, listen: Listen,
                   ahead: tuple[np.ndarray, Future] | None = None) -> UtteranceHeard:
        """The turn heard in context: the hearing begun ahead when it was of these very
        samples (the same samples give the same hearing), else a hearing now."""
        started = time.perf_counter()
        if ahead is not None and np.array_equal(ahead[0], turn.samples):
            event = ahead[1].result()
        else:
            event = self.hearing.hear(turn.samples, listen)
        wait = max(0.0, turn.detected_s - turn.end_s)
        recognized = time.perf_counter()
        self._pending = (wait, started, recognized)
        self._emit(HeardSpeech(self.time_s, event.text, event.confidence, event.engine, wait,
                               recognized - started))
        return event

    # -- speaking --------------------------------------------------------------------------

    def say(self, text: str) -> UtteranceHeard | None:
        """Say `text` half-duplex; returns the user's command when it barged in.

        The first sentence plays as soon as it is synthesized (the answer's latency ends
        there); each next one is synthesized while the one before plays."""
        asked = time.perf_counter()
        pieces = self._pieces(text)
        first = next(pieces, None)
        self._answered(asked)
        if first is None:
            self._emit(Spoke(self.time_s, text, 0.0))
            return None
        samples, rate = first
        room = self.room  # a recording of replies waits for the question
        if room:
            self.ear.begin_speaking(barge_in=self.barge_in)
        self.player.start(samples, rate)
        self._emit(Spoke(self.time_s, text, len(samples) / rate))
        played_until = self.time_s  # stream time the voice queued so far ends at
        try:
            while True:
                following = next(pieces, None)  # synthesized while `samples` plays
                if following is not None:
                    self.player.then(*following)
                if room:
                    played_until = max(played_until, self.time_s) + len(samples) / rate
                    barged = self._play(text, played_until)
                    if barged is not None:
                        self.player.stop()
                        return barged
                if following is None:
                    break
                samples, rate = following
        finally:
            if room:
                self.ear.end_speaking()
        if room:
            self._tail()
        return None

    def _pieces(self, text: str) -> Iterator[tuple[np.ndarray, int]]:
        """The answer's voice a sentence at a time (nothing without a speaker). A short
        first part ("Did you mean:", "Okay.") is synthesized once and kept (`FIRST_PIECES`):
        the same words open many answers, and the answer's latency ends with its first
        piece."""
        if self.speaker is None:
            return iter(())
        parts = first_clause(text)
        head = parts[0]
        if len(head.split()) > FIRST_PIECE_WORDS:
            return (piece for piece in stream(self.speaker, text) if len(piece[0]))

        def pieces() -> Iterator[tuple[np.ndarray, int]]:
            yield from FIRST_PIECES.pieces(self.speaker, head)
            for part in parts[1:]:
                yield from sentences(self.speaker, part)

        return pieces()

    def _answered(self, asked: float) -> None:
        """The answer to the last turn heard starts now: its latency and where it went."""
        if self._pending is None:
            return
        wait, started, recognized = self._pending
        self._pending = None
        now = time.perf_counter()
        latency = wait + (now - started)
        self.latencies.append(latency)
        self._emit(Answered(self.time_s, latency, end_of_turn_s=wait,
                            recognize_s=recognized - started,
                            decide_s=max(0.0, asked - recognized),
                            synthesize_s=now - max(asked, recognized)))

    def _play(self, text: str, end: float) -> UtteranceHeard | None:
        """Follow the room until stream time `end` while the voice plays (the ear gated, its
        barge-in listener on): read from the source, or wait for the pushed stream; a
        command heard over the voice is returned."""
        while True:
            # the time before the barge-ins are taken: audio pushed meanwhile is looked at on
            # the next round, so a pushed stream is judged as a read one, whatever the timing
            now = self.time_s
            while (turn := self.ear.next_barge()) is not None:
                event = self._barge_in(turn, text)
                if event is not None:
                    return event
            if now >= end or self.ear.ended:
                return None
            if self.pushed:
                if self.ear.pusher == threading.get_ident():
                    return None  # spoken from the pushing thread: no room can come meanwhile
                self.ear.wait(end, 0.05)
            else:
                chunk = self._next_chunk()
                if chunk is None:
                    return None
                self.ear.feed(chunk)

    def _barge_in(self, turn: Utterance, said: str) -> UtteranceHeard | None:
        """The turn heard during the agent's voice, when it is a command (else None)."""
        heard_from = time.perf_counter()
        event = self.hearing.hear(turn.samples, self.context)
        text = event.text.strip()
        words = " ".join(_words(text))
        if not words:
            why = "no words"
        elif words in BACKCHANNELS or all(w in BACKCHANNELS for w in words.split()):
            why = "backchannel"
        elif is_echo(text, said):
            why = "echo"
        elif getattr(self.hearing.parse(text), "intent", "UNKNOWN") not in BARGE_INTENTS:
            why = "not a command"
        else:
            now = time.perf_counter()
            self._pending = (max(0.0, turn.detected_s - turn.end_s), heard_from, now)
            self._emit(BargedIn(self.time_s, text, said))
            return event
        self._emit(NotABargeIn(self.time_s, text, why))
        return None

    def _tail(self) -> None:
        """Pull mode: read the room through the echo tail after the agent's voice (gated,
        so dropped); a pushed stream passes its tail by itself."""
        while not self.pushed and self.ear.gated:
            chunk = self._next_chunk()
            if chunk is None:
                return
            self.ear.feed(chunk)

    # -- warming up ------------------------------------------------------------------------

    def warm(self, *, background: bool = True) -> threading.Thread | None:
        """Load and run every engine once now: the speaker (saying "yes"), and with its
        voice as the audio the grammar engine, whisper and the reply parser
        (`Hearing.warm`); then synthesize the prompts' constant first pieces
        (`constant_heads`: "Did you mean:" plays at once). Why: a cold first hearing took
        12.5 s (models load, their first run allocates), against about 1 s for the next ones.
        In a background thread by default (returned: `join()` waits); a reply heard
        meanwhile waits for it."""
        def run() -> None:
            samples = None
            if self.speaker is not None:
                voiced = [resample(x, rate) for x, rate in self._pieces(WARM_WORD)]
                samples = np.concatenate([np.zeros(RATE // 4, np.float32), *voiced,
                                          np.zeros(RATE // 4, np.float32)]) if voiced else None
            try:
                self.hearing.warm(samples, self.context.expect)
            except ItesError as exc:  # an engine that cannot run says so when it is used
                log.warning("voice warm-up: %s", exc)
            if self.speaker is not None:  # after the hearing: the first reply waits for it
                for head in self._heads():
                    FIRST_PIECES.pieces(self.speaker, head)

        if not background:
            run()
            return None
        thread = threading.Thread(target=run, name="voice-warm", daemon=True)
        thread.start()
        return thread

    def _heads(self) -> list[str]:
        """The constant first pieces of this session's prompts (`constant_heads`); none when
        the prompts file cannot be read (the dialogue says so itself)."""
        try:
            return constant_heads(Prompts.load(default_file(self.settings.paths.prompts_dir)))
        except ItesError as exc:
            log.warning("voice warm-up: %s", exc)
            return []

    # -- a whole dialogue ------------------------------------------------------------------

    def run(self, manager: Any, execute: Executor, *, max_silences: int = 3,
            after_each: Callable[[], None] | None = None) -> RunResult:
        """Hold the whole conversation by voice; jobs run inline. After `max_silences`
        questions in a row that nobody answered (or the source ended) it stops, the session
        saved, naming the unanswered question."""
        silences = 0

        def answer(listen: Listen) -> UtteranceHeard | None:
            nonlocal silences
            event = self.hear(listen)
            if event is None or not event.text.strip():
                silences += 1
                self._emit(Silence(self.time_s, listen.question, silences))
                if silences >= max_silences or self.ended:
                    return None
                return UtteranceHeard("", via="speech")
            silences = 0
            return event

        def on_say(action: Say) -> UtteranceHeard | None:
            return self.say(action.text)

        return drive(manager, answer, execute, on_say=on_say, after_each=after_each)


def make_speaker_or_none(settings: Settings) -> Any:
    """The configured speaker, or None when the engine is `none`."""
    if settings.tts.engine == "none":
        return None
    # deferred: the speakers' registry imports every engine's module (0.4-1 s), which a
    # loop without a voice never needs
    from ites_agent.speech.speakers import make_speaker

    return make_speaker(settings)


__all__ = ["BACKCHANNELS", "BARGE_INTENTS", "FIRST_PIECES", "FirstPieces", "VoiceLoop",
           "constant_heads", "is_echo", "make_speaker_or_none"]
