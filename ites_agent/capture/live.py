"""Live stop-and-go teaching: a source's packets drive the stop detector, the voice activity
detector, the recognizer and the dialogue, while the recorder keeps everything.

The driver knows no screen. It turns what the camera shows into dialogue events (`HandStopped`,
`HandMoving`, `UtteranceHeard`, `SegmentTranscribed`), hands them to the dialogue manager (or
anything with `handle(event) -> list[Action]`), and carries out the actions that concern live
teaching: `Say` (spoken by the speaker in a worker thread), `Listen` (the next utterance is cut
from the microphone stream and recognized in a worker thread), `NoteInstruction` (kept for the
segment cut at the next stop). `Show`, `Save` and every action go to `on_action` for a screen.
Typed `LiveEvent`s (stop seen, prompted, heard, segment cut, ended) go to `on_event`, for the
app's status line, the tests and the benchmark. When the demonstration ends ("that's all", the
`finish()` key, the end of a file) the segments are in the session and the manager has moved
to review: `run()` returns the actions it answered with, for the review driver to carry on.

Why the instruction is searched from the stop on, not from the prompt: demonstrators start
speaking as soon as the hand is still, often before any prompt could be heard (in the real
demonstrations 0.2-0.6 s after the pause begins). A voice activity detector runs over the whole
stream; when a `Listen` comes, the first utterance that ends after the pause began (and began at
most `lead_s` before it) is the answer. With a loudspeaker in the room the agent would hear itself:
`gate_own_voice` (on for live devices with a speaker) ignores speech that starts while it speaks.

Frame numbers are those of the recording (0 = the first frame shown), on the source's constant
frame clock: a frame the source lost is replaced by the previous one for the detector, as the
recorder does, so a stop's frame number is the same in both.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ites_agent.capture.base import AudioChunk, FramePacket, Source

log = logging.getLogger(__name__)

VAD_RATE = 16000


# ------------------------------------------------------------------------------ audio


class Decimator:
    """Streaming integer-ratio resampler (48 kHz -> 16 kHz): one FIR low-pass with state, so
    chunk edges leave no clicks; `push` returns the output samples of each chunk."""

    def __init__(self, rate_in: int, rate_out: int = VAD_RATE, taps: int = 95) -> None:
        from scipy.signal import firwin

        if rate_in % rate_out:
            raise ValueError(f"{rate_in} Hz is not a multiple of {rate_out} Hz")
        self.factor = rate_in // rate_out
        self._b = firwin(taps, 0.9 / self.factor).astype(np.float64) if self.factor > 1 else None
        self._zi = np.zeros(taps - 1) if self._b is not None else None
        self._phase = 0

    def push(self, x: np.ndarray) -> np.ndarray:
        if self._b is None:
            return np.asarray(x, np.float32)
        from scipy.signal import lfilter

        y, self._zi = lfilter(self._b, 1.0, np.asarray(x, np.float64), zi=self._zi)
        out = y[self._phase :: self.factor]
        self._phase = (self._phase - len(x)) % self.factor
        return out.astype(np.float32)


class AudioTimeline:
    """The microphone stream at 16 kHz on the recording's clock, with the last minute kept.

    Chunks are placed by their time stamps: a gap is filled with silence and an overlap is
    trimmed, so sample `i` is at `origin + i / 16000` s and VAD times are recording times.
    """

    def __init__(self, origin_t: float, keep_s: float = 60.0) -> None:
        self.origin_t = origin_t
        self.keep = int(keep_s * VAD_RATE)
        self._parts: deque[np.ndarray] = deque()
        self._kept = 0
        self.total = 0
        """Samples placed so far (also the stream position of the next one)."""
        self._resamplers: dict[int, Any] = {}

    def _to_16k(self, chunk: AudioChunk) -> np.ndarray:
        rate = int(chunk.sample_rate)
        if rate == VAD_RATE:
            return np.asarray(chunk.samples, np.float32)
        if rate % VAD_RATE == 0:
            if rate not in self._resamplers:
                self._resamplers[rate] = Decimator(rate)
            return self._resamplers[rate].push(chunk.samples)
        from ites_agent.speech.vad import to_vad_rate

        return to_vad_rate(chunk.samples, rate)

    def push(self, chunk: AudioChunk) -> np.ndarray:
        """Place a chunk; return the 16 kHz samples appended (silence first, if it had a gap)."""
        x = self._to_16k(chunk)
        position = int(round((chunk.t - self.origin_t) * VAD_RATE))
        offset = position - self.total
        if offset > int(0.002 * VAD_RATE):
            x = np.concatenate([np.zeros(offset, np.float32), x])
        elif offset < -int(0.002 * VAD_RATE):
            x = x[min(len(x), -offset) :]
        if len(x):
            self._parts.append(x)
            self._kept += len(x)
            self.total += len(x)
            while self._kept - len(self._parts[0]) >= self.keep:
                self._kept -= len(self._parts.popleft())
        return x

    def cut(self, start_s: float, end_s: float) -> np.ndarray:
        """Samples between two recording times (what is still kept of them)."""
        first = self.total - self._kept
        a = max(first, int(round((start_s - self.origin_t) * VAD_RATE)))
        b = min(self.total, int(round((end_s - self.origin_t) * VAD_RATE)))
        if b <= a:
            return np.zeros(0, np.float32)
        kept = np.concatenate(list(self._parts)) if self._parts else np.zeros(0, np.float32)
        return kept[a - first : b - first]

    def time_s(self) -> float:
        """Recording time of the next sample."""
        return self.origin_t + self.total / VAD_RATE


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
    """The hand moves again; the pause `start`..`end` with its least-motion `stop` closed."""

    frame: int
    start: int
    end: int
    stop: int
    pause_no: int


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
class AgentSaid(LiveEvent):
    text: str
    key: str
    t_s: float


@dataclass(frozen=True)
class Heard(LiveEvent):
    """An utterance was cut and recognized: `start_s`..`end_s`, for pause `pause_no`."""

    text: str
    confidence: float
    engine: str
    start_s: float
    end_s: float
    pause_no: int
    latency_s: float
    """From the end of speech to the result reaching the dialogue (recording time)."""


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
    """A pause as the live driver knows it (frames of the recording)."""

    no: int
    start: int
    end: int | None = None
    stop: int | None = None


@dataclass
class Instruction:
    text: str
    confidence: float | None
    engine: str | None
    audio: np.ndarray | None
    start_s: float
    end_s: float


@dataclass
class _ListenRequest:
    pause_no: int
    since_s: float
    opened_s: float
    purpose: str
    hints: tuple[str, ...]
    key: str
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
    events: list[LiveEvent] = field(default_factory=list)
    n_frames: int = 0
    first_source_index: int = 0
    dropped_frames: int = 0
    """Frames the source lost (the driver or the machine was too slow to take them)."""

    def of(self, kind: type) -> list:
        """The events of one kind, in order."""
        return [e for e in self.events if isinstance(e, kind)]


# ----------------------------------------------------------------------------- driver


class LiveTeaching:
    """Drive one live demonstration from `source` into `session` (see the module docstring).

    `manager`: the dialogue (default: a live `DialogueManager` over the session). `recognizer`:
    speech to text for instructions (default: the configured one). `speaker`: something with
    `speak(text)`, or None to only report what is said. `detector`: a streaming stop detector
    with `push(frame_bgr)` (default: `perception.streaming.StreamingStopDetector`).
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
        settings=None,
        on_event: Callable[[LiveEvent], None] | None = None,
        on_action: Callable[[Any], None] | None = None,
        listen_timeout_s: float = 10.0,
        lead_s: float = 1.0,
        preroll_s: float = 0.25,
        end_of_turn_s: float = 0.6,
        max_utterance_s: float = 15.0,
        gate_own_voice: bool | None = None,
        synchronous: bool | None = None,
    ) -> None:
        from ites_agent.config import get_settings

        self.source = source
        self.session = session
        self.settings = settings or get_settings()
        self._manager = manager
        self._recognizer = recognizer
        self.speaker = speaker
        self._detector = detector
        self.record = record
        self.on_event = on_event
        self.on_action = on_action
        self.listen_timeout_s = listen_timeout_s
        self.lead_s = lead_s
        self.preroll_s = preroll_s
        self.end_of_turn_s = end_of_turn_s
        self.max_utterance_s = max_utterance_s
        self.gate_own_voice = gate_own_voice
        self.synchronous = synchronous
        self._finish = threading.Event()
        self._results: queue.Queue = queue.Queue()
        self._events: list[LiveEvent] = []
        # state of the run
        self.fps = 30.0
        self.recorder = None
        self._first_index: int | None = None
        self._next_frame = 0
        self._last_frame: np.ndarray | None = None
        self._last_frame_t = 0.0
        self._last_frame_host = 0.0
        self._moved = False
        self._pauses: list[PauseSeen] = []
        self._open_pause: PauseSeen | None = None
        self._instructions: dict[int, Instruction] = {}
        self._segments_cut = 0
        self._listen: _ListenRequest | None = None
        self._pending_recognition = 0
        self._speech: list[tuple[float, float]] = []
        self._speech_open: float | None = None
        self._speaking_until = 0.0
        self._speaking = 0
        self._timeline: AudioTimeline | None = None
        self._vad = None
        self._done_reason: str | None = None
        self._pending_actions: list = []
        self._in_review = False
        self._note_pause: int | None = None
        self._first_t = 0.0
        self._recognizers: dict[str, Any] = {}

    # -- the public surface -------------------------------------------------------------

    def finish(self) -> None:
        """End the demonstration (the app's key); safe from any thread."""
        self._finish.set()

    @property
    def manager(self):
        if self._manager is None:
            from ites_agent.dialogue.manager import DialogueManager

            self._manager = DialogueManager(self.session, live=True)
        return self._manager

    def run(self, max_s: float | None = None) -> LiveResult:
        """Teach until the demonstration ends; the source is opened if it is not yet."""
        from ites_agent.dialogue.events import Started

        source = self.source
        if not getattr(source, "_opened", True):
            source.open()
        self.fps = float(source.fps)
        width, height = source.frame_size
        if self._detector is None:
            from ites_agent.perception.streaming import StreamingStopDetector

            self._detector = StreamingStopDetector(self.fps, (height, width, 3), self.settings)
        if self.synchronous is None:
            self.synchronous = not source.live
        if self.gate_own_voice is None:
            from ites_agent.capture.files import RecordedSource

            self.gate_own_voice = self.speaker is not None and not isinstance(source, RecordedSource)
        if source.has_audio:
            from ites_agent.speech.vad import StreamingVad

            self._vad = StreamingVad(VAD_RATE, stop_s=self.end_of_turn_s, start_s=0.15)
        if self.record and self.session is not None:
            from ites_agent.capture.recorder import recorder_for_session

            self.recorder = recorder_for_session(self.session, source, settings=self.settings)
            self.recorder.start()
        self._workers = ThreadPoolExecutor(max_workers=1, thread_name_prefix="recognize")
        self._voice = ThreadPoolExecutor(max_workers=1, thread_name_prefix="speak")
        recording = None
        try:
            self._dispatch(Started(live=True))
            self._loop(max_s)
        finally:
            self._workers.shutdown(wait=True)
            self._voice.shutdown(wait=True)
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
            first_source_index=self._first_index or 0, dropped_frames=source.dropped,
        )

    # -- the loop -----------------------------------------------------------------------

    def _loop(self, max_s: float | None) -> None:
        source = self.source
        while self._done_reason is None:
            self._take_results()
            if self._done_reason is not None:
                break
            if self._finish.is_set():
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
            if max_s is not None and self._now_s() >= max_s and self._done_reason is None:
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
        """Recording time now: the last frame's time plus what has passed since it came."""
        base = self._last_frame_t - (self._first_t if self._first_index is not None else 0.0)
        if not self.source.live or self._last_frame_host == 0.0:
            return base
        return base + max(0.0, time.monotonic() - self._last_frame_host)

    # -- video ---------------------------------------------------------------------------

    def _on_frame(self, packet: FramePacket) -> None:
        if self._first_index is None:
            self._first_index = packet.index
            self._first_t = packet.t
            self._timeline = AudioTimeline(packet.t)
            self._emit(LiveStarted(self.source.name, self.fps, tuple(self.source.frame_size),
                                   self.source.has_audio, packet.index))
        slot = packet.index - self._first_index
        if slot < self._next_frame:
            return
        while self._next_frame < slot and self._last_frame is not None:
            self._push_detector(self._last_frame)
        self._last_frame = packet.color_bgr
        self._last_frame_t = packet.t
        self._last_frame_host = packet.host_t or time.monotonic()
        self._push_detector(packet.color_bgr)

    def _push_detector(self, frame: np.ndarray) -> None:
        current = self._next_frame
        self._next_frame += 1
        for event in self._detector.push(frame):
            kind = type(event).__name__
            if kind == "HandStopped":
                self._hand_stopped(event, current)
            elif kind == "HandMoving":
                self._hand_moving(event, current)

    def _hand_stopped(self, event, current: int) -> None:
        from ites_agent.dialogue.events import HandStopped

        start = int(getattr(event, "frame", None) if getattr(event, "frame", None) is not None
                    else current)
        opening = not self._pauses and start <= round(0.5 * self.fps)
        if not self._pauses and not opening:
            # The demonstrator moved from the start: an empty opening pause at frame 0 begins
            # the first segment (and holds what was said to the first-step prompt).
            self._pauses.append(PauseSeen(no=0, start=0, end=0, stop=0))
            if self._listen is not None and self._listen.pause_no == 0:
                self._listen.since_s = 0.0
        pause = PauseSeen(no=len(self._pauses), start=start)
        self._pauses.append(pause)
        self._open_pause = pause
        self._emit(StopSeen(start, current, pause.no))
        if opening:
            # Still from the start: the first-step prompt already asked; its Listen is this pause's.
            if self._listen is not None and not self._listen.captured:
                self._listen.pause_no = pause.no
            return
        self._dispatch(HandStopped(t_s=start / self.fps, frame=start), stop_frame=start)

    def _hand_moving(self, event, current: int) -> None:
        from ites_agent.dialogue.events import HandMoving

        self._moved = True
        pause = self._open_pause
        frame = int(getattr(event, "frame", None) if getattr(event, "frame", None) is not None
                    else current)
        if pause is not None:
            closed = getattr(event, "pause", None)
            pause.end = int(getattr(closed, "end", frame - 1)) if closed is not None else frame - 1
            stop = getattr(closed, "stop", None) if closed is not None else None
            pause.stop = int(stop) if stop is not None else (pause.start + pause.end) // 2
            self._open_pause = None
            self._emit(MoveSeen(frame, pause.start, pause.end, pause.stop, pause.no))
            listen = self._listen
            if listen is not None and not listen.captured and listen.pause_no == pause.no:
                if self._speech_open is None:
                    self._listen = None
                    self._emit(ListenDropped(pause.no, "the hand moved on before speaking"))
            if pause.no >= 1:
                self._cut_segment(self._pauses[pause.no - 1], pause)
        self._dispatch(HandMoving(t_s=frame / self.fps, frame=frame))

    # -- segments ------------------------------------------------------------------------

    def _cut_segment(self, opening: PauseSeen, closing: PauseSeen | None, end_frame: int | None = None) -> None:
        """Segment between the stops of two pauses; its instruction is the opening pause's."""
        from ites_agent import media
        from ites_agent.dialogue.events import SegmentTranscribed
        from ites_agent.session import SegmentRecord

        start = opening.stop if opening.stop is not None else opening.start
        if closing is not None:
            end = closing.stop if closing.stop is not None else closing.start
        else:
            end = end_frame if end_frame is not None else self._next_frame - 1
        if end <= start:
            return
        self._segments_cut += 1
        index = self._segments_cut
        heard = self._instructions.get(opening.no)
        record = SegmentRecord(
            index=index, start_frame=start, end_frame=end,
            start_s=round(start / self.fps, 3), end_s=round(end / self.fps, 3),
            pause=(opening.start, opening.end if opening.end is not None else start),
        )
        if heard is not None:
            record.transcript = heard.text
            record.transcript_engine = heard.engine
            record.transcript_confidence = (
                round(float(heard.confidence), 4) if heard.confidence is not None else None
            )
            if heard.audio is not None and len(heard.audio):
                rel = f"audio/segment_{index:02d}.wav"
                media.write_wav(self.session.path(rel), heard.audio, VAD_RATE)
                record.audio_file = rel
        if self.session is not None:
            self.session.state.segments.append(record)
            self.session.state.stops.append(end)
            self.session.save()
            self.session.log("live_segment", segment=index, start=start, end=end,
                             text=record.transcript)
        self._emit(SegmentCut(index, start, end, record.transcript))
        self._dispatch(SegmentTranscribed(index, record.transcript, record.transcript_confidence))

    def _close_demonstration(self) -> None:
        """Cut the last segment (up to the still stretch after the last movement) and mark
        the session transcribed, before the dialogue goes to review."""
        if not self._pauses:
            return
        last_closed = [p for p in self._pauses if p.end is not None]
        tail = self._open_pause
        if tail is not None and last_closed:
            tail.end = self._next_frame - 1
            tail.stop = tail.start
            self._cut_segment(last_closed[-1], tail)
        elif last_closed and self._moved:
            # ended while moving: the last segment runs to the last frame
            self._cut_segment(last_closed[-1], None, self._next_frame - 1)
        if self.session is not None and self.session.state.segments:
            try:
                from ites_agent.pipeline import propose

                propose(self.session, self.settings)
            except Exception as exc:  # proposals are advice; review works without them
                log.warning("live: no review proposals (%s)", exc)
            self.session.state.fps = self.fps
            self.session.state.segmentation_method = "live"
            self.session.advance("transcribed")

    def _end(self, reason: str) -> None:
        from ites_agent.dialogue.events import KeyPressed

        self._done_reason = reason
        self._emit(Ended(reason, max(0, self._next_frame - 1)))
        self._close_demonstration()
        self._dispatch(KeyPressed("f"))

    # -- audio ---------------------------------------------------------------------------

    def _on_audio(self, chunk: AudioChunk) -> None:
        if self._timeline is None or self._vad is None:
            return  # audio before the first frame has no place on the recording's clock
        from ites_agent.speech.vad import SpeechStarted, SpeechStopped

        x = self._timeline.push(chunk)
        origin = self._timeline.origin_t - self._first_t
        for event in self._vad.push(x):
            t = origin + event.t
            if isinstance(event, SpeechStarted):
                if self.gate_own_voice and (self._speaking or t < self._speaking_until):
                    continue
                self._speech_open = t
            elif isinstance(event, SpeechStopped) and self._speech_open is not None:
                self._speech.append((self._speech_open, t))
                self._speech = [s for s in self._speech if s[1] > t - 60.0]
                self._speech_open = None
        self._check_listen()

    def _check_listen(self) -> None:
        listen = self._listen
        if listen is None or listen.captured:
            return
        now = self._timeline.time_s() - self._first_t
        for start, end in self._speech:
            if end > listen.since_s + 0.1 and start >= listen.since_s - self.lead_s:
                self._capture(listen, start, end)
                return
        if self._speech_open is not None:
            if now - self._speech_open > self.max_utterance_s:
                self._capture(listen, self._speech_open, now)
            return
        if now - max(listen.opened_s, listen.since_s) > self.listen_timeout_s:
            self._listen = None
            self._emit(ListenDropped(listen.pause_no, "nobody spoke"))
            from ites_agent.dialogue.events import UtteranceHeard

            if self._open_pause is not None:
                self._dispatch(UtteranceHeard("", via="speech"))

    def _capture(self, listen: _ListenRequest, start: float, end: float) -> None:
        listen.captured = True
        origin = self._first_t
        samples = self._timeline.cut(origin + start - self.preroll_s, origin + end + 0.15)
        self._speech = [s for s in self._speech if s[0] > end]
        recognizer = self.recognizer_for(listen.purpose)

        def work() -> tuple:
            result = recognizer.transcribe(samples, VAD_RATE, hints=listen.hints)
            return result

        def deliver(result) -> None:
            self._pending_recognition -= 1
            self._heard(listen, result, samples, start, end)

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

    def recognizer_for(self, purpose: str):
        """The recognizer given for instructions, else the configured one for `purpose`."""
        if self._recognizer is not None:
            return self._recognizer
        if purpose not in self._recognizers:
            from ites_agent.speech.recognizers import make_recognizer

            self._recognizers[purpose] = make_recognizer(self.settings, purpose=purpose)
        return self._recognizers[purpose]

    def _heard(self, listen: _ListenRequest, result, samples: np.ndarray, start: float, end: float) -> None:
        from ites_agent.dialogue.events import UtteranceHeard

        if self._listen is listen:
            self._listen = None
        text = result.text.strip() if result is not None else ""
        confidence = float(result.confidence) if result is not None else 0.0
        engine = result.engine if result is not None else "none"
        self._emit(Heard(text, confidence, engine, start, end, listen.pause_no,
                         max(0.0, self._now_s() - end)))
        if self._done_reason is not None or self._in_review:
            return
        if text:
            self._instructions[listen.pause_no] = Instruction(text, confidence, engine, samples,
                                                              start, end)
        if _is_finish(text, self.manager):
            self._done_reason = "phrase"
            self._emit(Ended("phrase", max(0, self._next_frame - 1)))
            self._instructions.pop(listen.pause_no, None)
            self._close_demonstration()
        self._note_pause = listen.pause_no
        try:
            self._dispatch(UtteranceHeard(text, confidence=confidence, audio=samples,
                                          via="speech", engine=engine))
        finally:
            self._note_pause = None

    # -- the dialogue --------------------------------------------------------------------

    def _dispatch(self, event, stop_frame: int | None = None) -> None:
        if self._in_review:
            return
        actions = self.manager.handle(event)
        for i, action in enumerate(actions):
            name = type(action).__name__
            if name == "Show" and getattr(action, "view", "") == "review":
                self._in_review = True
                self._pending_actions = list(actions[i:])
                if self._done_reason is None:
                    self._done_reason = "phrase"
                return
            self._execute(action, stop_frame)

    def _execute(self, action, stop_frame: int | None) -> None:
        name = type(action).__name__
        if self.on_action is not None:
            self.on_action(action)
        if name == "Say":
            self._say(action, stop_frame)
        elif name == "Listen":
            self._listen_for(action)
        elif name == "NoteInstruction":
            pause_no = self._note_pause if self._note_pause is not None else (
                self._pauses[-1].no if self._pauses else 0)
            known = self._instructions.get(pause_no)
            if known is None or known.text != action.text:
                self._instructions[pause_no] = Instruction(action.text, action.confidence,
                                                           None, None, 0.0, 0.0)
        elif name == "Finish":
            self._in_review = True

    def _say(self, say, stop_frame: int | None) -> None:
        now = self._now_s()
        key = getattr(say, "key", "")
        self._emit(AgentSaid(say.text, key, now))
        if key.startswith("prompt_"):
            delay = None if stop_frame is None else now - stop_frame / self.fps
            self._emit(Prompted(say.text, key, now, stop_frame, delay))
        if self.speaker is None:
            return
        self._speaking += 1

        def speak() -> None:
            try:
                self.speaker.speak(say.text)
            except Exception as exc:  # no audio output: keep teaching by text
                log.warning("live: cannot speak (%s)", exc)
            finally:
                self._results.put(self._spoken)

        if self.synchronous:
            try:
                self.speaker.speak(say.text)
            except Exception as exc:  # no audio output: keep teaching by text
                log.warning("live: cannot speak (%s)", exc)
            self._spoken()
        else:
            self._voice.submit(speak)

    def _spoken(self) -> None:
        self._speaking -= 1
        self._speaking_until = self._now_s() + 0.2

    def _listen_for(self, listen) -> None:
        now = self._now_s()
        pause = self._open_pause
        if pause is not None:
            since = pause.start / self.fps
            pause_no = pause.no
        elif not self._moved:
            since, pause_no = 0.0, 0  # the opening stretch (its pause not seen yet)
        else:
            since, pause_no = now, len(self._pauses)
        self._listen = _ListenRequest(
            pause_no=pause_no, since_s=since, opened_s=now, purpose=listen.purpose,
            hints=tuple(getattr(listen, "hints", ()) or ()), key=getattr(listen, "key", ""),
        )
        if self._timeline is not None:
            self._check_listen()

    def _emit(self, event: LiveEvent) -> None:
        self._events.append(event)
        if self.on_event is not None:
            self.on_event(event)


def _is_finish(text: str, manager) -> bool:
    """Whether `text` is one of the phrases that end live teaching (prompts/dialogue.toml),
    compared as the dialogue manager compares them."""
    phrases = getattr(getattr(manager, "prompts", None), "finish_phrases", None) or ()
    if not text or not phrases:
        return False
    try:
        from ites_agent.dialogue.manager import _norm as norm
    except ImportError:  # a manager of another kind: plain lower-case comparison
        def norm(s: str) -> str:
            return " ".join(s.lower().strip(" .!?").split())
    return norm(text) in {norm(p) for p in phrases}
