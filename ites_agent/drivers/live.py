"""Live stop-and-go teaching: a source's packets drive the stop detector, the voice activity
detector, the recognizer and the dialogue, while the recorder keeps everything.

The driver knows no screen. It turns what the camera shows into dialogue events (`HandStopped`,
`HandMoving`, `UtteranceHeard`, `SegmentTranscribed`), hands them to the dialogue manager (or
anything with `handle(event) -> list[Action]`), and carries out the actions that concern live
teaching: `Say` (spoken through the voice loop, `voice.loop.VoiceLoop`, in a worker thread),
`Listen` (the next utterance is cut from the microphone stream and heard by the voice loop's
`Hearing` in a worker thread). Every action also goes to
`on_action` (a screen shows `Say`, `Show`, `Save`), and typed `LiveEvent`s (stop seen,
prompted, heard, segment cut, ended) with the voice loop's own events (`voice.events.Spoke`:
what the agent said; `Heard` is its `HeardSpeech` placed on the recording) go to `on_event`,
for the app's status line, the tests and the benchmark. When the demonstration ends ("that's
all", the `finish()` key, the end of a file) the segments are in the session and the manager
has moved to review: `run()` returns the actions it answered with (`LiveResult.pending`), for
the review driver to carry on.

Segments are cut as `perception.segmentation` cuts a recording: between the stops of the pauses
the streaming detector judges instruction pauses. A segment's instruction is the utterance
heard in the pause that begins it, matched by time, so a recognizer slower than the teaching
(whisper on a busy CPU) fills the segment in when it answers. When the demonstration ends, its
recording is heard again as batch encoding hears one (`_hear_again`), before the review: the
live transcripts serve the conversation while teaching, the whole recording the task model.

The microphone goes to the one voice loop (`voice.loop.VoiceLoop` in push mode, its ear
`voice.turns.Ear`): the driver pushes each chunk with its time on the recording's clock, the
loop resamples it, cuts the user's turns (voice activity, end of turn, the longest turn) and
tells the driver each turn and each start and stop of speech (which go on to the stop
detector). Why the instruction is searched from the stop on, not from the prompt:
demonstrators start speaking as soon as the hand is still, often before any prompt could be
heard (in the real demonstrations 0.2-0.6 s after the pause begins). The loop listens to the
whole stream; when a `Listen` comes, the first turn that ends after the pause began (and
began at most `lead_s` before it) is the answer. With a loudspeaker in the room the agent
would hear itself: with `gate_own_voice` (on for live devices with a speaker) the loop gates
its ear while it speaks and for `asr.echo_tail_s` after, and hears barge-ins meanwhile, as it
does in the app. A stop right after an unanswered prompt (the hand twitched) does not prompt
again.

Frame numbers are those of the recording (0 = the first frame shown), on the source's constant
frame clock: across frames the source lost, the motion is shared out over the gap, so a stop's
frame number is the same in the detector and in the recording (which repeats the last frame).
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np

from ites_agent import media
from ites_agent.capture.base import AudioChunk, FramePacket, Source
from ites_agent.capture.files import RecordedSource
from ites_agent.capture.recorder import recorder_for_session
from ites_agent.config import Settings
from ites_agent.dialogue.actions import Emit, Finish, Listen, NoteInstruction, Run, Save, Say, Show
from ites_agent.dialogue.events import (
    HandMoving,
    HandStopped,
    KeyPressed,
    SegmentTranscribed,
    Started,
    UtteranceHeard,
)
from ites_agent.dialogue.manager import DialogueManager
from ites_agent.dialogue.manager import norm
from ites_agent.perception.streaming import StreamingStopDetector
from ites_agent.session import SegmentRecord
from ites_agent.sound.vad import VAD_RATE, speech_intervals
from ites_agent.speech.audio import RATE
from ites_agent.speech.context import user_speech
from ites_agent.speech.listening import Utterance
from ites_agent.voice.dispatch import Dispatcher, ignore
from ites_agent.voice.events import HeardSpeech, Spoke, VoiceEvent
from ites_agent.voice.hearing import Hearing
from ites_agent.voice.loop import VoiceLoop
from ites_agent.voice.output import make_player

log = logging.getLogger(__name__)

# ----------------------------------------------------------------------------- events


@dataclass(frozen=True)
class LiveEvent:
    """Base of what the live driver reports to `on_event` (times in recording seconds)."""


@dataclass(frozen=True)
class LiveStarted(LiveEvent):
    source: str
    fps: float
    frame_size: tuple[int, int]
    has_audio: bool
    first_source_index: int


@dataclass(frozen=True)
class StopSeen(LiveEvent):
    """The detector decided that the hand stopped at `frame` (decided at `decided_frame`)."""

    frame: int
    decided_frame: int
    pause_no: int


@dataclass(frozen=True)
class MoveSeen(LiveEvent):
    """The hand moves again from `frame`, ending the still stretch `start`..`end`."""

    frame: int
    start: int
    end: int
    pause_no: int


@dataclass(frozen=True)
class PauseJudged(LiveEvent):
    """The detector's final word on a still stretch: `instruction` when it begins a segment
    (its least-motion frame `stop` is then a segment boundary)."""

    start: int
    end: int
    stop: int
    instruction: bool


@dataclass(frozen=True)
class Prompted(LiveEvent):
    """The agent began a prompt (`key` from prompts/dialogue.toml) at recording time `t_s`;
    `delay_s` is from the start of the pause the detector saw."""

    text: str
    key: str
    t_s: float
    stop_frame: int | None
    delay_s: float | None


@dataclass(frozen=True)
class Heard(HeardSpeech, LiveEvent):
    """The voice loop's `HeardSpeech` (one definition of a turn heard), placed on the
    recording: the utterance lay at `start_s`..`end_s` and answers pause `pause_no`; `t_s` is
    when its words reached the dialogue. What the agent says is the voice loop's `Spoke`."""

    start_s: float
    end_s: float
    pause_no: int

    @property
    def latency_s(self) -> float:
        """From the end of speech to the result reaching the dialogue (recording time)."""
        return max(0.0, self.t_s - self.end_s)


@dataclass(frozen=True)
class ListenDropped(LiveEvent):
    """A `Listen` was given up: the hand moved on, or nobody spoke within the time."""

    pause_no: int
    reason: str


@dataclass(frozen=True)
class SegmentCut(LiveEvent):
    index: int
    start_frame: int
    end_frame: int
    text: str | None


@dataclass(frozen=True)
class Ended(LiveEvent):
    """The demonstration is over: `reason` is `phrase`, `key`, `source ended` or `time limit`."""

    reason: str
    frame: int


@dataclass
class PauseSeen:
    """A still stretch as the live driver saw it begin (frames of the recording)."""

    no: int
    start: int
    end: int | None = None


@dataclass
class Instruction:
    """An utterance heard and recognized, with its time in the recording."""

    text: str
    confidence: float | None
    engine: str | None
    audio: np.ndarray | None
    start_s: float
    end_s: float
    used: bool = False


@dataclass
class _ListenRequest:
    pause_no: int
    since_s: float
    opened_s: float
    purpose: str
    hints: tuple[str, ...]
    key: str
    action: Any = None
    """The dialogue's `Listen`: what the reply is heard in the context of."""
    captured: bool = False


@dataclass
class LiveResult:
    """How a live demonstration ended and what it produced."""

    reason: str
    session: Any
    manager: Any
    recording: Any | None
    pending: list = field(default_factory=list)
    """The manager's actions after the demonstration (review starts): for the review driver."""
    events: list[LiveEvent | VoiceEvent] = field(default_factory=list)
    n_frames: int = 0
    first_source_index: int = 0
    dropped_frames: int = 0
    """Frames the source lost (the driver or the machine was too slow to take them)."""
    dropped_audio_s: float = 0.0
    """Microphone audio that never reached the driver (gaps filled with silence), seconds."""
    spent: list = field(default_factory=list)
    """The scheduled replies (`schedule`) given to the dialogue during the demonstration."""
    gap_frames: int = 0
    """Frame slots the stop detector got no picture for (lost before the driver took them:
    its motion is shared out over the gap). 0 when nothing was lost."""
    lags_s: list[float] = field(default_factory=list)
    """Per frame the driver took: how late it took it after a camera would have delivered
    it (recording seconds). A replay paced by its reader loses nothing; this says what it
    cost."""

    def of(self, kind: type) -> list:
        """The events of one kind, in order."""
        return [e for e in self.events if isinstance(e, kind)]


# ----------------------------------------------------------------------------- driver


class LiveTeaching:
    """Drive one live demonstration from `source` into `session` (see the module docstring).

    `manager`: the dialogue (default: a live `DialogueManager` over the session). `recognizer`:
    speech to text for instructions (default: the configured one, with one thread on a 2-core
    machine so that the camera loop keeps its core). `speaker`: something with `speak(text)`
    (`voice.loop.make_speaker_or_none(settings)`), or None to only report what is said.
    `detector`: a streaming stop detector (default: `perception.streaming.StreamingStopDetector`).
    `record`: write the source into `<session>/recording/` and point the session's inputs at it
    (for a FILE played from its start, `record=False` keeps the session on the file itself:
    the frame numbers are the same).

    Segments follow `perception.segmentation.segments_from_pauses`: the parts between the stops
    of the pauses the detector judges instruction pauses, the first from frame 0, the last to
    the end; a segment's instruction is what was heard in the pause that begins it.
    """

    def __init__(
        self,
        source: Source,
        session,
        *,
        manager=None,
        recognizer=None,
        speaker=None,
        detector=None,
        record: bool = True,
        settings: Settings,
        on_event: Callable[[LiveEvent | VoiceEvent], None] | None = None,
        on_action: Callable[[Any], None] | None = None,
        listen_timeout_s: float | None = None,
        lead_s: float = 1.0,
        gate_own_voice: bool | None = None,
        synchronous: bool | None = None,
        reprompt_after_s: float = 2.0,
        asr_threads: int | None = None,
    ) -> None:
        self.source = source
        self.session = session
        self.settings = settings
        self._manager = manager
        self._recognizer = recognizer
        self.speaker = speaker
        self._detector = detector
        self.record = record
        self.on_event = on_event
        self.on_action = on_action
        asr = self.settings.asr
        # how long a Listen waits for a turn; the turns themselves are the voice loop's
        self.listen_timeout_s = asr.listen_timeout_s if listen_timeout_s is None \
            else listen_timeout_s
        self.lead_s = lead_s
        self.gate_own_voice = gate_own_voice
        self.synchronous = synchronous
        self.reprompt_after_s = reprompt_after_s
        self.asr_threads = asr_threads
        self.recorder = None
        self.fps = 30.0
        self._finish = threading.Event()
        self._results: queue.Queue = queue.Queue()
        self._events: list[LiveEvent | VoiceEvent] = []
        self._hearing = None
        # the picture
        self._first_index: int | None = None
        self._first_t = 0.0
        self._next_frame = 0
        self._last_frame: np.ndarray | None = None
        self._last_frame_t = 0.0
        self._last_frame_host = 0.0
        self._pauses: list[PauseSeen] = []
        self._open_pause: PauseSeen | None = None
        # segments
        self._judged: list = []
        self._bound = 0
        self._span: tuple[int, int] = (0, 0)
        self._segments_cut = 0
        self._cut: list[tuple[Any, tuple[int, int], int]] = []
        """Segments cut so far, with their pause span and the frame their words must precede."""
        # the voice
        self._turns: list[Utterance] = []
        """The user's turns of the last minute not yet taken (recording seconds)."""
        self._speech_all: list[tuple[float, float]] = []
        """Every stretch of the user's speech (recording seconds), for the second hearing."""
        self._audio_on = False
        """Whether the microphone reaches the voice loop (from the first frame on)."""
        self._heard_list: list[Instruction] = []
        self._listen: _ListenRequest | None = None
        self._pending_recognition = 0
        self._speaking = 0
        self._last_prompt_s: float | None = None
        self._prompted_pause = 0
        """The pause the last prompt asked about (`_open_pause_no` when it was said)."""
        self._last_listen = None
        self._heard_since_prompt = False
        # the dialogue
        self._done_reason: str | None = None
        self._closed = False
        self._in_review = False
        self._pending_actions: list = []
        self._scheduled: list[tuple[float, Callable[[], Any], Any]] = []
        self._stop_frame: int | None = None
        self._voice_loop = None
        self._dropped_at_end: int | None = None
        self._lags: list[float] = []
        """Per frame taken: how long after a camera would have delivered it (recording s)."""
        self._gap_frames = 0
        # NoteInstruction: the utterance is already kept with its time (`_utterance`); Show
        # and Save concern a screen (`on_action`); jobs are the review's (after the demo)
        self._actions = Dispatcher({
            Say: lambda action: self._say(action, self._stop_frame),
            Listen: self._listen_for,
            Finish: self._finished,
            Show: ignore, Save: ignore, NoteInstruction: ignore, Run: ignore, Emit: ignore,
        })
        self._spent: list[tuple[float, Callable[[], Any], Any]] = []

    # -- the public surface -------------------------------------------------------------

    def finish(self) -> None:
        """End the demonstration (the app's key); safe from any thread."""
        self._finish.set()

    def schedule(self, t_s: float, make_event: Callable[[], Any], tag: Any = None) -> None:
        """At recording time `t_s`, hand the dialogue the event `make_event()` returns (a timed
        reply of a headless rehearsal: typed text, or a WAV heard by the recognizer). An
        `UtteranceHeard` goes the way a spoken one goes: kept with its time for the segment
        of the pause it falls in. Call before `run()`; `LiveResult.spent` lists the tags of
        those given before the demonstration ended."""
        self._scheduled.append((float(t_s), make_event, tag))
        self._scheduled.sort(key=lambda item: item[0])

    def _take_scheduled(self) -> None:
        now = self._now_s()
        while self._scheduled and self._scheduled[0][0] <= now and self._done_reason is None:
            item = self._scheduled.pop(0)
            self._spent.append(item)
            event = item[1]()
            if type(event).__name__ == "UtteranceHeard":
                self._utterance(event.text, event.confidence, event.engine or event.via,
                                event.audio, item[0], item[0], self._open_pause_no(), 0.0,
                                via=event.via)
            elif event is not None:
                self._dispatch(event)

    @property
    def speaking(self) -> bool:
        """Whether the agent's voice is playing now."""
        return self._speaking > 0

    @property
    def last_listen(self):
        """The dialogue's last `Listen` (what a reply given now answers), or None."""
        return self._last_listen

    @property
    def manager(self):
        if self._manager is None:
            self._manager = DialogueManager(self.session, live=True, settings=self.settings)
        return self._manager

    def run(self, max_s: float | None = None) -> LiveResult:
        """Teach until the demonstration ends (or `max_s` seconds of it); the source is opened
        if it is not yet. The recording is closed before returning."""
        source = self.source
        if not getattr(source, "_opened", True):
            source.open()
        self.fps = float(source.fps)
        width, height = source.frame_size
        if self._detector is None:
            self._detector = StreamingStopDetector(self.fps, (height, width, 3),
                                                   self.settings.segmentation)
        if self.synchronous is None:
            self.synchronous = not source.live
        if self.gate_own_voice is None:
            self.gate_own_voice = (self.speaker is not None
                                   and not isinstance(source, RecordedSource))
        self._workers = ThreadPoolExecutor(max_workers=1, thread_name_prefix="recognize",
                                           initializer=_yield_to_the_camera)
        if source.has_audio:
            # loaded in the recognizer's thread: the engine's own threads inherit its priority
            self._workers.submit(self._warm_up).result()
            self.voice_loop().ear.prepare(int(source.sample_rate))
        if self.record and self.session is not None:
            self.recorder = recorder_for_session(self.session, source, settings=self.settings)
            self.recorder.start()
        dropped_before = source.dropped  # a camera opened earlier lost frames while models loaded
        self._voice = ThreadPoolExecutor(max_workers=1, thread_name_prefix="speak")
        recording = None
        try:
            self._dispatch(Started(live=True))
            self._loop(max_s)
        finally:
            self._workers.shutdown(wait=True)
            if self._voice_loop is not None:
                self._voice_loop.close()  # a voice still playing stops waiting for the room
            self._voice.shutdown(wait=True)
            self._take_results()  # the voices that ended meanwhile
            if self.recorder is not None:
                recording = self.recorder.close()
        n_frames = recording.n_frames if recording is not None else self._next_frame
        if self.session is not None:
            self.session.state.n_frames = n_frames
            self.session.save()
            self.session.log("live_ended", reason=self._done_reason, frames=n_frames,
                             segments=self._segments_cut)
        return LiveResult(
            reason=self._done_reason or "source ended", session=self.session,
            manager=self._manager, recording=recording, pending=self._pending_actions,
            events=list(self._events), n_frames=n_frames,
            first_source_index=self._first_index or 0,
            dropped_frames=(source.dropped if self._dropped_at_end is None
                            else self._dropped_at_end) - dropped_before,
            dropped_audio_s=(self._voice_loop.ear.padded / RATE
                             if self._voice_loop is not None else 0.0),
            spent=[tag for _, _, tag in self._spent],
            gap_frames=self._gap_frames, lags_s=list(self._lags),
        )

    # -- the loop -----------------------------------------------------------------------

    def _loop(self, max_s: float | None) -> None:
        source = self.source
        while self._done_reason is None:
            self._take_results()
            if self._done_reason is not None:
                break
            if self._finish.is_set():
                self._wait_for_recognition(timeout_s=15.0)  # the words said just before the key
                if self._done_reason is None:
                    self._end("key")
                break
            packet = source.read(timeout=0.05)
            if packet is None:
                if source.ended or not source.live:
                    self._wait_for_recognition()
                    if self._done_reason is None:
                        self._end("source ended")
                    break
                continue
            if self.recorder is not None:
                self.recorder.write(packet)
            if isinstance(packet, FramePacket):
                self._on_frame(packet)
            else:
                self._on_audio(packet)
            if self._scheduled:
                self._take_scheduled()
            if max_s is not None and self._done_reason is None and self._now_s() >= max_s:
                self._wait_for_recognition()
                if self._done_reason is None:
                    self._end("time limit")

    def _wait_for_recognition(self, timeout_s: float = 60.0) -> None:
        """Let a recognition still running finish (the last instruction before the end)."""
        deadline = time.monotonic() + timeout_s
        while self._pending_recognition > 0 and time.monotonic() < deadline:
            try:
                self._results.get(timeout=0.1)()
            except queue.Empty:
                continue
        self._take_results()

    def _take_results(self) -> None:
        while True:
            try:
                callback = self._results.get_nowait()
            except queue.Empty:
                return
            callback()

    def _now_s(self) -> float:
        """Recording time now: the last frame's, plus what has passed since it came (live)."""
        base = self._last_frame_t - self._first_t
        if not self.source.live or self._last_frame_host == 0.0:
            return base
        speed = float(getattr(self.source, "speed", 1.0) or 1.0)  # a replay played faster
        return base + max(0.0, time.monotonic() - self._last_frame_host) * speed

    # -- video ---------------------------------------------------------------------------

    def _on_frame(self, packet: FramePacket) -> None:
        if self._first_index is None:
            self._first_index = packet.index
            self._first_t = packet.t
            self._audio_on = self._voice_loop is not None
            self._emit(LiveStarted(self.source.name, self.fps, tuple(self.source.frame_size),
                                   self.source.has_audio, packet.index))
        slot = packet.index - self._first_index
        if slot < self._next_frame:
            return
        missing = slot - self._next_frame if self._last_frame is not None else 0
        self._last_frame = packet.color_bgr
        self._last_frame_t = packet.t
        self._last_frame_host = packet.host_t or time.monotonic()
        speed = float(getattr(self.source, "speed", 1.0) or 1.0)
        self._lags.append(max(0.0, time.monotonic() - self._last_frame_host) * speed)
        if missing:
            self._gap_frames += missing
            self._push_gap(packet.color_bgr, missing)
        else:
            current = self._next_frame
            self._next_frame += 1
            self._detector_events(self._detector.push(packet.color_bgr), current)

    def _push_gap(self, frame: np.ndarray, missing: int) -> None:
        """A frame after `missing` lost ones: its motion is spread evenly over the gap.

        Repeating the previous frame would show the detector a still hand (zero motion) in the
        middle of a movement; the change across the gap, shared over its frames, does not.
        """
        meter = getattr(self._detector, "meter", None)
        push_value = getattr(self._detector, "push_value", None)
        if meter is None or push_value is None:
            for _ in range(missing + 1):
                current = self._next_frame
                self._next_frame += 1
                self._detector_events(self._detector.push(frame), current)
            return
        value = meter.push(frame) / (missing + 1)
        for _ in range(missing + 1):
            current = self._next_frame
            self._next_frame += 1
            self._detector_events(push_value(value), current)

    def _detector_events(self, events, current: int) -> None:
        for event in events:
            kind = type(event).__name__
            if kind == "HandStopped":
                self._hand_stopped(int(event.frame), current)
            elif kind == "HandMoving":
                self._hand_moving(event, current)
            elif kind == "PauseFound":
                self._pause_found(event.pause)

    def _hand_stopped(self, start: int, current: int) -> None:
        opening = not self._pauses and start <= round(0.5 * self.fps)
        pause = PauseSeen(no=len(self._pauses), start=start)
        self._pauses.append(pause)
        self._open_pause = pause
        self._emit(StopSeen(start, current, pause.no))
        if opening:
            # Still from the start: the first-step prompt already asked for this pause's words.
            return
        if (self._last_prompt_s is not None and self._last_listen is not None
                and not self._heard_since_prompt
                and self._now_s() - self._last_prompt_s < self.reprompt_after_s):
            # A stop right after a prompt nobody has answered yet (the hand twitched): do not
            # ask again, listen on from this pause.
            self._listen_for(self._last_listen)
            return
        self._dispatch(HandStopped(t_s=start / self.fps, frame=start), stop_frame=start)

    def _hand_moving(self, event, current: int) -> None:
        frame = int(event.frame)
        pause = self._open_pause
        if pause is not None:
            span = getattr(event, "pause", None) or (pause.start, frame - 1)
            pause.end = int(span[1])
            self._open_pause = None
            self._emit(MoveSeen(frame, pause.start, pause.end, pause.no))
            listen = self._listen
            if (listen is not None and not listen.captured and listen.pause_no == pause.no
                    and self._speech_open() is None):
                self._listen = None
                self._emit(ListenDropped(pause.no, "the hand moved on before speaking"))
        self._dispatch(HandMoving(t_s=frame / self.fps, frame=frame))

    # -- segments ------------------------------------------------------------------------

    def _pause_found(self, pause) -> None:
        """A still stretch judged: an instruction pause ends the segment before it."""
        self._emit(PauseJudged(int(pause.start), int(pause.end), int(pause.stop),
                               bool(pause.instruction)))
        if not pause.instruction:
            return
        if not self._judged and pause.start == 0:
            self._span = (int(pause.start), int(pause.end))  # the opening stretch
        else:
            self._cut_segment(self._bound, int(pause.stop), self._span, int(pause.start))
            self._bound = int(pause.stop)
            self._span = (int(pause.start), int(pause.end))
        self._judged.append(pause)

    def _window(self, span: tuple[int, int], before: int) -> tuple[float, float]:
        """Seconds in which a segment's instruction is spoken: its pause (half a second either
        side), or, for the (0, 0) of a video that opens moving, before frame `before`."""
        if span == (0, 0):
            return 0.0, before / self.fps
        return span[0] / self.fps - 0.5, (span[1] + 1) / self.fps + 0.5

    def _unused_in(self, span: tuple[int, int], before: int) -> list[Instruction]:
        """The utterances heard in the pause `span` (see `_window`) no segment has taken."""
        a, b = self._window(span, before)
        return [h for h in self._heard_list if not h.used and h.end_s > a and h.start_s < b]

    def _instruction_for(self, span: tuple[int, int], before: int) -> Instruction | None:
        """What was heard in the pause `span` (see `_window`); each utterance belongs to one
        segment."""
        found = self._unused_in(span, before)
        if not found:
            return None
        for h in found:
            h.used = True
        if len(found) == 1:
            return found[0]
        audio = [h.audio for h in found if h.audio is not None]
        return Instruction(
            text=" ".join(h.text for h in found),
            confidence=min((h.confidence or 0.0) for h in found),
            engine=found[0].engine,
            audio=np.concatenate(audio) if audio else None,
            start_s=found[0].start_s, end_s=found[-1].end_s, used=True,
        )

    def _cut_segment(self, start: int, end: int, span: tuple[int, int], before: int) -> None:
        if end <= start:
            return
        self._segments_cut += 1
        index = self._segments_cut
        heard = self._instruction_for(span, before)
        record = SegmentRecord(
            index=index, start_frame=start, end_frame=end,
            start_s=round(start / self.fps, 3), end_s=round(end / self.fps, 3), pause=span,
        )
        if heard is not None:
            self._fill(record, heard)
        self._cut.append((record, span, before))
        if self.session is not None:
            self.session.state.segments.append(record)
            if end < self._next_frame - 1:
                self.session.state.stops.append(end)
            self.session.save()
            self.session.log("live_segment", segment=index, start=start, end=end,
                             text=record.transcript)
        self._emit(SegmentCut(index, start, end, record.transcript))
        self._dispatch(SegmentTranscribed(index, record.transcript, record.transcript_confidence))

    def _fill(self, record, heard: Instruction) -> None:
        """Put an utterance into a segment record (its transcript and its clip)."""
        record.transcript = heard.text
        record.transcript_engine = heard.engine
        if heard.confidence is not None:
            record.transcript_confidence = round(float(heard.confidence), 4)
        if heard.audio is not None and len(heard.audio) and self.session is not None:
            rel = f"audio/segment_{record.index:02d}.wav"
            media.write_wav(self.session.path(rel), heard.audio, RATE)
            record.audio_file = rel

    def _fill_late(self, heard: Instruction) -> bool:
        """A recognition that came after its segment was cut (a slow recognizer): fill it in
        and tell the dialogue again. Returns whether a segment took it."""
        for record, span, before in self._cut:
            a, b = self._window(span, before)
            if record.transcript is None and heard.end_s > a and heard.start_s < b:
                heard.used = True
                self._fill(record, heard)
                if self.session is not None:
                    self.session.save()
                    self.session.log("live_segment_heard", segment=record.index,
                                     text=record.transcript)
                self._emit(SegmentCut(record.index, record.start_frame, record.end_frame,
                                      record.transcript))
                self._dispatch(SegmentTranscribed(record.index, record.transcript,
                                                  record.transcript_confidence))
                return True
        return False

    def _close_demonstration(self) -> None:
        """The detector's last decisions, the last segment (to the end), the session marked
        transcribed with review proposals: before the dialogue goes to review."""
        if self._closed:
            return
        self._closed = True
        finish = getattr(self._detector, "finish", None)
        last = self._next_frame - 1
        if finish is not None:
            self._detector_events([self._spoken_tail(event, last) for event in finish()], last)
        if last > self._bound:
            self._cut_segment(self._bound, last, self._span, last)
        if self.session is None or not self.session.state.segments:
            return
        if self.recorder is not None:
            self.recorder.close()  # the demonstration is over: its recording is complete
        self._hear_again()
        try:
            # deferred: the pipeline loads the perception and language stages (0.3 s+),
            # which only the end of a demonstration needs
            from ites_agent.pipeline import propose

            propose(self.session, self.settings)
        except Exception as exc:  # proposals are advice; review works without them
            log.warning("live: no review proposals (%s)", exc)
        self.session.state.fps = self.fps
        self.session.state.segmentation_method = "live"
        self.session.advance("transcribed")

    def _spoken_tail(self, event, last: int):
        """The still stretch open when the demonstration ended (its tail: never a stop to the
        detector, no movement followed it) is an instruction pause when an instruction heard
        in it is still unused. Why: the agent said "Got it" to that instruction; ended there
        (ctrl+f while the hand rests), it would vanish from the review without a word. Cut at
        its stop, it is a last segment the review shows, to keep, redo or ignore."""
        pause = getattr(event, "pause", None)
        if (pause is None or pause.instruction or pause.end < last - 1 or pause.start <= 0
                or last - self._bound < 2):
            return event
        if not self._unused_in((int(pause.start), int(pause.end)), last):
            return event
        stop = min(max(int(pause.stop), self._bound + 1), last - 1)
        return replace(event, pause=replace(pause, stop=stop, instruction=True))

    def _hear_again(self) -> None:
        """The demonstration heard again as batch encoding hears a recording
        (`pipeline.transcribe_session`): the whole recording decoded once per pass, each
        segment given the words timed in its pause, the scene's object learnt from all the
        steps and heard again where a step does not name it, the steps the task sequence does
        not allow heard in variants. Why: each instruction was heard alone while teaching,
        before the scene was known ("Move the shoes" for "Move the juice", "Rest the juice"
        for "Grasp the juice"); the whole demonstration knows better. The segments stay the
        live ones; the speech stretches are those the live voice detector found, widened to
        the recording's own voice activity around them (`speech.context.user_speech`: a soft
        first word is confirmed late live, and whisper's word would fall outside them). Without
        the recording's audio (no recorder and no input files) the live transcripts stand."""
        # deferred: see `_close_demonstration`
        from ites_agent.pipeline import transcribe_session

        extra = self.session.state.extra
        extra.setdefault("segmentation", {})["speech"] = [
            [round(a, 3), round(b, 3)] for a, b in user_speech(self._speech_all,
                                                               self._recorded_speech())]
        extra["transcription_pass"] = 0
        self.session.state.fps = self.fps
        try:
            transcribe_session(self.session, self.settings, lambda *_: None)
        except Exception as exc:  # the live transcripts stand; the review can correct them
            log.warning("live: no second hearing (%s)", exc)
        self.session.save()

    def _recorded_speech(self) -> list[tuple[float, float]]:
        """The voice activity of the finished recording (the offline detector, as `ites encode`
        finds it); none without the recording's audio."""
        inputs = self.session.state.inputs
        source = inputs.audio or inputs.video
        if not source:
            return []
        try:
            return speech_intervals(media.read_audio(source, VAD_RATE), VAD_RATE)
        except Exception as exc:  # the live stretches alone place the words
            log.warning("live: no voice activity of the recording (%s)", exc)
            return []

    def _end(self, reason: str) -> None:
        self._done_reason = reason
        self._emit(Ended(reason, max(0, self._next_frame - 1)))
        self._close_demonstration()
        self._dispatch(KeyPressed("f"))

    # -- audio ---------------------------------------------------------------------------

    def _on_audio(self, chunk: AudioChunk) -> None:
        if not self._audio_on:
            return  # audio before the first frame has no place on the recording's clock
        # the loop's stream starts at frame 0: its times are recording times
        self._voice_loop.push(chunk.samples, chunk.sample_rate, chunk.t - self._first_t)
        self._check_listen()

    def _speech_open(self) -> float | None:
        """When the user's speech going on now began (recording seconds), else None."""
        return self._voice_loop.ear.speech_open if self._voice_loop is not None else None

    def _on_speech(self, active: bool, t: float) -> None:
        """The voice loop heard the user's speech start or stop (not the agent's voice)."""
        if not active and self._speech_open() is not None:
            self._speech_all.append((self._speech_open(), t))
        push = getattr(self._detector, "push_speech", None)
        if push is not None:
            push(active, t)

    def _on_turn(self, turn: Utterance) -> None:
        """A turn the voice loop cut: kept a minute for the `Listen` it may answer."""
        self._turns = [u for u in self._turns if u.end_s > turn.end_s - 60.0] + [turn]

    def _check_listen(self) -> None:
        listen = self._listen
        if listen is None or listen.captured or self._voice_loop is None:
            return
        for turn in self._turns:
            if (turn.end_s > listen.since_s + 0.1
                    and turn.start_s >= listen.since_s - self.lead_s):
                self._capture(listen, turn)
                return
        if self._speech_open() is not None:
            return  # a turn is being heard (the loop cuts it at its longest)
        now = self._voice_loop.time_s
        if now - max(listen.opened_s, listen.since_s) > self.listen_timeout_s:
            self._listen = None
            self._emit(ListenDropped(listen.pause_no, "nobody spoke"))
            if self._open_pause is not None:
                self._dispatch(UtteranceHeard("", via="speech"))

    def _capture(self, listen: _ListenRequest, turn: Utterance) -> None:
        listen.captured = True
        samples, start, end = turn.samples, turn.start_s, turn.end_s
        detected = self._voice_loop.time_s  # the turn taken: recognition starts
        self._turns = [u for u in self._turns if u.start_s > end]
        hearing = self.hearing_for(listen.purpose)

        def work():
            return hearing.hear(samples, listen.action)

        def deliver(result) -> None:
            self._pending_recognition -= 1
            self._heard(listen, result, samples, start, end, detected)

        self._pending_recognition += 1
        if self.synchronous:
            deliver(work())
            return
        future: Future = self._workers.submit(work)

        def done(f: Future) -> None:
            try:
                result = f.result()
            except Exception as exc:  # an engine failure: the turn is heard as silence
                log.warning("live: recognition failed (%s)", exc)
                result = None
            self._results.put(lambda: deliver(result))

        future.add_done_callback(done)

    def _warm_up(self) -> None:
        """Load now every model the demonstration will need: the recognizers of instructions
        and of commands (with whisper's reply pass) and the reply parser's classifier. Each
        takes seconds to load, and loaded on first use in the frame loop it stalled the loop
        (measured: 5.4 s for the command recognizer, 4.1 s for the parser's first reply on a
        loaded 2-core machine), during which a camera loses its frames and a replay falls
        behind. The clock of a replay starts at its first frame, after this."""
        hearing = self.hearing_for("instruction")
        hearing.get("command")
        hearing.free_reply()
        hearing.parse("ignore segment one")

    def hearing_for(self, purpose: str):
        """The voice loop's `Hearing` (one recognizer per purpose, in the question's context),
        with the recognizer given for instructions, or on a 2-core machine whisper on one
        thread, so that the camera loop keeps its core."""
        if self._hearing is None:
            settings = self.settings
            threads = self.asr_threads
            if threads is None and self.source.live and (os.cpu_count() or 1) <= 2:
                threads = 1  # leave a core to the camera loop, or it drops frames
            if threads is not None and hasattr(settings.asr, "whisper_threads"):
                settings = settings.model_copy(deep=True)
                settings.asr.whisper_threads = threads
            made = {"instruction": self._recognizer} if self._recognizer is not None else {}
            self._hearing = Hearing(settings, made=made)
        self._hearing.get(purpose)  # load it now: a model takes seconds the loop cannot spare
        return self._hearing

    def _heard(self, listen: _ListenRequest, result, samples: np.ndarray, start: float,
               end: float, detected: float) -> None:
        if self._listen is listen:
            self._listen = None
        text = result.text.strip() if result is not None else ""
        confidence = float(result.confidence) if result is not None else 0.0
        engine = result.engine if result is not None else "none"
        self._utterance(text, confidence, engine, samples, start, end, listen.pause_no,
                        max(0.0, self._now_s() - end), heard=result,
                        end_of_turn_s=detected - end)

    def _open_pause_no(self) -> int:
        return self._open_pause.no if self._open_pause is not None else len(self._pauses)

    def _utterance(self, text: str, confidence: float | None, engine: str | None, samples,
                   start: float, end: float, pause_no: int, latency_s: float,
                   via: str = "speech", heard=None, end_of_turn_s: float = 0.0) -> None:
        """What the user said (heard, or a scripted reply) from `start` to `end`: the end of
        the demonstration when it is a finish phrase, else an instruction kept with its time
        (for the segment of its pause), and in any case the dialogue's next event."""
        self._heard_since_prompt = True
        text = (text or "").strip()
        waited = min(max(0.0, end_of_turn_s), max(0.0, latency_s))
        self._emit(Heard(t_s=end + latency_s, text=text, confidence=float(confidence or 0.0),
                         engine=engine or "none", end_of_turn_s=waited,
                         recognize_s=max(0.0, latency_s - waited), start_s=start, end_s=end,
                         pause_no=pause_no))
        if self._done_reason is not None or self._in_review:
            return
        instruction = None
        if _is_finish(text, self.manager):
            self._done_reason = "phrase"
            self._emit(Ended("phrase", max(0, self._next_frame - 1)))
            self._close_demonstration()
        elif text:
            instruction = Instruction(text, confidence, engine, samples, start, end)
            self._heard_list.append(instruction)
        if heard is None or (heard.text or "").strip() != text:
            heard = UtteranceHeard(text, confidence=confidence, audio=samples, via=via,
                                   engine=engine)
        if pause_no < self._prompted_pause:  # answered after the next stop was prompted
            heard = replace(heard, earlier=True)
        self._dispatch(heard)  # as the hearing gave it: alternatives kept for "did you mean"
        if instruction is not None:
            # after the dialogue's "Got it": a segment already cut takes it without a second
            # read-back of the same words
            self._fill_late(instruction)

    # -- the dialogue --------------------------------------------------------------------

    def _dispatch(self, event, stop_frame: int | None = None) -> None:
        if self._in_review:
            return
        actions = self.manager.handle(event)
        for i, action in enumerate(actions):
            if isinstance(action, Show) and action.view == "review":
                # the demonstration is over: the rest is the review driver's
                self._in_review = True
                self._pending_actions = list(actions[i:])
                if self._done_reason is None:
                    self._done_reason = "dialogue"
                return
            self._execute(action, stop_frame)

    def _execute(self, action, stop_frame: int | None) -> None:
        if self.on_action is not None:
            self.on_action(action)
        self._stop_frame = stop_frame
        self._actions(action)

    def _finished(self, _action) -> None:
        self._in_review = True

    def _say(self, say, stop_frame: int | None) -> None:
        now = self._now_s()
        key = getattr(say, "key", "")
        if self.speaker is None:  # shown, not voiced (with a voice, the loop reports `Spoke`)
            self._emit(Spoke(t_s=now, text=say.text, duration_s=0.0))
        if key.startswith("prompt_"):
            delay = None if stop_frame is None else now - stop_frame / self.fps
            self._emit(Prompted(say.text, key, now, stop_frame, delay))
            self._last_prompt_s = now
            self._prompted_pause = self._open_pause_no()
            self._heard_since_prompt = False
        if self.speaker is None:
            return
        self._speaking += 1
        voice = self.voice_loop()

        def speak():
            try:
                return voice.say(say.text)
            except Exception as exc:  # no audio output: keep teaching by text
                log.warning("live: cannot speak (%s)", exc)
                return None

        if self.synchronous:
            self._spoken(speak())
        else:
            try:
                self._voice.submit(lambda: self._results.put(partial(self._spoken, speak())))
            except RuntimeError:  # said as the run ends (its voice closed): shown, not voiced
                self._speaking -= 1

    def voice_loop(self):
        """The one voice loop (`voice.loop.VoiceLoop`), its audio pushed by this driver: it
        cuts the user's turns out of the microphone stream and speaks (synthesis, the
        player). With a loudspeaker in the room (`gate_own_voice`) its ear is gated while it
        speaks, and it hears barge-ins meanwhile."""
        if self._voice_loop is None:
            self._voice_loop = VoiceLoop(
                None, self.hearing_for("command"), settings=self.settings,
                speaker=self.speaker, player=(make_player(self.settings.tts.output_device)
                        if self.speaker is not None else None),
                on_event=self._from_voice, room=bool(self.gate_own_voice),
                on_speech=self._on_speech, on_turn=self._on_turn)
        return self._voice_loop

    def _from_voice(self, event: VoiceEvent) -> None:
        """What the voice loop reports (its thread), passed on from the driver's thread with
        its time on the recording's clock (the loop's is its room's stream)."""
        self._results.put(lambda: self._emit(replace(event, t_s=self._now_s())))

    def _spoken(self, barged=None) -> None:
        """The agent has finished saying something; `barged`: the user's command that cut it
        short (the voice loop heard it over the agent's voice), carried out as heard."""
        self._speaking -= 1
        if barged is not None:
            now = self._now_s()
            self._utterance(barged.text, barged.confidence, barged.engine, barged.audio, now,
                            now, self._open_pause_no(), 0.0, heard=barged)

    def _listen_for(self, listen) -> None:
        self._last_listen = listen
        now = self._now_s()
        pause = self._open_pause
        if pause is not None:
            since, pause_no = pause.start / self.fps, pause.no
        elif not self._pauses:
            since, pause_no = 0.0, 0  # the opening stretch, before its pause is seen
        else:
            since, pause_no = now, len(self._pauses)
        self._listen = _ListenRequest(
            pause_no=pause_no, since_s=since, opened_s=now, purpose=listen.purpose,
            hints=tuple(getattr(listen, "hints", ()) or ()), key=getattr(listen, "key", ""),
            action=listen,
        )
        self._check_listen()

    def _emit(self, event: LiveEvent | VoiceEvent) -> None:
        if isinstance(event, Ended):  # what a camera lost after the end does not count
            self._dropped_at_end = self.source.dropped
        self._events.append(event)
        if self.on_event is not None:
            self.on_event(event)


#: How much lower the recognizer's threads run than the frame loop (nice steps).
RECOGNIZER_NICENESS = 5


def _yield_to_the_camera() -> None:
    """Lower the priority of the calling thread (the recognizer's worker), and so of the
    threads an engine starts from it (CTranslate2 starts whisper's when its model loads).

    Why: on a 2-core machine whisper decoding an instruction competes with the frame loop,
    and every frame the loop takes late delays the next stop prompt (measured: 1 s behind the
    camera at a load of 10). An instruction's words may come a little later; the prompt at a
    stop may not. Linux sets niceness per thread; elsewhere nothing changes."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid,
                       min(19, os.getpriority(os.PRIO_PROCESS, tid) + RECOGNIZER_NICENESS))
    except (AttributeError, OSError):  # not Linux, or not allowed: equal priorities
        pass


def _is_finish(text: str, manager) -> bool:
    """Whether `text` is one of the phrases that end live teaching (prompts/dialogue.toml),
    compared as the dialogue manager compares them."""
    phrases = getattr(getattr(manager, "prompts", None), "finish_phrases", None) or ()
    if not text or not phrases:
        return False
    return norm(text) in {norm(p) for p in phrases}
