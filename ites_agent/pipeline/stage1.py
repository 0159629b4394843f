"""Stage 1, before the user is asked: stops and segments, instruction clips, transcripts.

Transcripts are heard in context (the whole recording decoded, each segment given the words
timed in its instruction span; `speech.context`); the clips stay for hearing a step again and
for sessions without the recording's voice activity.

Each step saves the session when it finishes a unit of work (a segment transcribed), so a
killed run resumed with `ites encode --resume DIR` redoes nothing that was finished. Nothing
here talks to a person: the proposals (`proposals.propose`) are written into the session and
applied by `editing.accept_proposals` (`--yes`), the terminal prompts or the dialogue.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from typing import Any

from ites_agent import media
from ites_agent.config import Settings
from ites_agent.language.scene import scene_objects, worth_hearing_again
from ites_agent.language.sequence import recognize_sequence
from ites_agent.language.utterances import has_words
from ites_agent.perception import daemons
from ites_agent.perception.segmentation import segment_video
from ites_agent.pipeline.inputs import (
    AUDIO_RATE,
    Progress,
    audio_source,
    hand_detector,
    no_progress,
    task_recognizer,
)
from ites_agent.pipeline.prefetch import PREFETCHES
from ites_agent.pipeline.proposals import propose
from ites_agent.session import SegmentRecord, Session
from ites_agent.speech.context import (
    Heard,
    assign_words,
    confident_hints,
    object_probability,
    words_json,
)
from ites_agent.speech.cutting import instruction_audio, span_of
from ites_agent.speech.recognizers import make_recognizer
from ites_agent.speech.recognizers.base import Transcript, Word
from ites_agent.speech.rehearing import hear_in_variants

log = logging.getLogger(__name__)


def segment_session(session: Session, settings: Settings) -> None:
    """Stops, segments and one instruction clip per segment (16 kHz WAV in audio/)."""
    video = Path(session.state.inputs.video)
    audio_path = audio_source(session)
    samples = media.read_audio(audio_path, AUDIO_RATE)  # its length: media_checks, at the inputs
    result = segment_video(
        video, audio=Path(session.state.inputs.audio) if session.state.inputs.audio else None,
        settings=settings.segmentation,
    )
    records = []
    for number, seg in enumerate(result.segments, start=1):  # users count from 1
        clip = instruction_audio(samples, result, seg)
        record = SegmentRecord(
            index=number, start_frame=seg.start_frame, end_frame=seg.end_frame,
            start_s=seg.start_s, end_s=seg.end_s, pause=tuple(seg.pause),
        )
        if clip.size:
            rel = f"audio/segment_{number:02d}.wav"
            media.write_wav(session.path(rel), clip, AUDIO_RATE)
            record.audio_file = rel
        records.append(record)
    session.state.stops = list(result.stops)
    session.state.segments = records
    session.state.segmentation_method = result.method
    session.state.extra["segmentation"] = {
        "speech": [list(map(float, s)) for s in result.speech],
        "signal": [round(float(v), 5) for v in result.signal],
    }
    session.advance("segmented")


HEARING_THREADS = 1
"""CPU threads whisper hears a recording's instructions with, whatever `asr.whisper_threads`
says (that setting stays the replies', whose speed the user waits for).

Why one: the hearing runs beside the segmentation and the prefetch, which have work for the
other core all along; on one thread whisper spent less CPU for the same words (pass 1 alone,
load 7: shelf 5.0 s against 5.7 s, throw 1.6 s against 2.1 s, place 3.1 s against 3.2 s) and
two of its threads no longer wait on each other behind the perception's. (Its words changing
from run to run, first blamed on the thread count, came from one voice detector shared by two
threads: `sound.vad.borrowed_vad`.)"""


def instruction_recognizer(settings: Settings) -> Any:
    """The recognizer a recording's instructions are heard with (`HEARING_THREADS`)."""
    asr = settings.asr.model_copy(update={"whisper_threads": HEARING_THREADS})
    return make_recognizer(settings.model_copy(update={"asr": asr}), purpose="instruction")


class EarlyHearing:
    """Pass 1's hearing of the whole recording (no hints), started while the video is segmented.

    Why: pass 1 hears the recording's samples with no hints, which depends on nothing the
    segmentation finds, and segmenting (decoding every frame for the motion signal, the voice
    detector) leaves whisper's second core free much of the time; so the whisper model loads
    and pass 1 runs meanwhile. The result is the one pass 1 would compute (same samples, same
    recognizer settings), whenever it is taken. A daemon thread, so a run that fails while
    segmenting exits without waiting for whisper; `cancel()` when its result is not wanted.
    """

    def __init__(self, path: Path, settings: Settings) -> None:
        """Start hearing `path` (the session's `audio_source`: its audio file, else the video)."""
        self.path = Path(path).resolve()
        self._done = threading.Event()
        self._result: tuple[Any, Transcript] | None = None
        self._error: BaseException | None = None
        self._cancelled = threading.Event()
        path = self.path

        def run() -> None:
            try:
                recognizer = instruction_recognizer(settings)
                if self._cancelled.is_set():
                    return  # wanted no more: the model stays loaded for whoever hears next
                samples = media.read_audio(path, AUDIO_RATE)
                self._result = (recognizer, recognizer.transcribe(samples, AUDIO_RATE, hints=[]))
            except BaseException as exc:  # noqa: BLE001 - re-raised where the result is taken
                self._error = exc
            finally:
                self._done.set()

        threading.Thread(target=run, name="ites-early-hearing", daemon=True).start()

    def cancel(self) -> None:
        """Its result is not wanted: the hearing is not started if the model is still loading
        (a decode already running cannot be interrupted; it ends on its own, unused)."""
        self._cancelled.set()

    def result(self) -> tuple[Any, Transcript]:
        """(the recognizer it made, its transcript of the whole recording); re-raises its error."""
        assert not self._cancelled.is_set(), "a cancelled hearing has no result"
        self._done.wait()
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result


def transcribe_session(session: Session, settings: Settings, progress: Progress,
                       early: EarlyHearing | None = None) -> None:
    """Transcribe every segment in two passes, then hear again the steps out of sequence.

    In context when the session knows the recording's voice activity (`hear_in_context`: the
    whole recording decoded once per pass, each segment given the words timed inside its
    span), else clip by clip (`hear_clips`). Pass 1 hears with the teaching vocabulary alone.
    The scene's object is then the one the transcripts name most often, and it becomes a hint
    only when its words were heard confidently (`speech.context.confident_hints`): a wrong
    object fed back is heard again everywhere. Pass 2 hears again, with the hint, the segments
    whose transcript does not name it; the leak guard and the voice activity under each word
    keep a hint's words out of a transcript whose audio does not hold them.
    """
    extra = session.state.extra
    clips = [s for s in session.state.segments if s.audio_file]
    todo = [s for s in clips if s.transcript is None]
    if not todo and extra.get("transcription_pass", 0) >= 3:
        return
    if early is not None:
        recognizer, first = early.result()
    else:
        recognizer, first = instruction_recognizer(settings), None
    if extra.get("transcription_pass", 0) < 2:
        if not hear_in_context(session, settings, recognizer, progress, first):
            hear_clips(session, settings, recognizer, progress, todo)
        extra["transcription_pass"] = 2
        session.save()
    if settings.asr.domain_biasing and extra.get("transcription_pass", 0) < 3:
        rehear_out_of_sequence(session, settings, recognizer, list(extra.get("object_hints", [])))
        extra["transcription_pass"] = 3
        session.save()


def _keep_heard(session: Session, seg: SegmentRecord, heard: Heard, engine: str,
                hints: list[str], how: str, transcript: Transcript | None = None) -> None:
    """A segment's transcript, its confidence and its words (kept for the review to mark the
    low-confidence ones: `extra["heard_words"][str(index)]`, valid while the transcript is
    still `text`). With `transcript` (clip by clip) its text and confidence are the segment's,
    as an engine without word timings gives no words."""
    seg.transcript = transcript.text.strip() if transcript else heard.text
    seg.transcript_engine = engine
    confidence = transcript.confidence if transcript else heard.confidence
    seg.transcript_confidence = round(float(confidence), 4)
    session.state.extra.setdefault("heard_words", {})[str(seg.index)] = {
        "text": seg.transcript, "words": words_json(heard), "how": how}
    session.log("transcribed", segment=seg.index, text=seg.transcript, engine=engine,
                hints=hints, how=how, low=[w.text for w in heard.low_confidence()])


def hear_in_context(
    session: Session, settings: Settings, recognizer: Any, progress: Progress,
    first: Transcript | None = None,
) -> bool:
    """Passes 1 and 2 over the whole recording (`speech.context`); False when the session
    lacks what they need (the recording's voice activity, a recognizer that times its words),
    for the caller to hear clip by clip instead. `first`: pass 1's transcript of the whole
    recording when it was heard already (`EarlyHearing`)."""
    extra = session.state.extra
    speech = [(float(a), float(b)) for a, b in extra.get("segmentation", {}).get("speech", [])]
    segs = session.state.segments
    if not speech or not segs or any(s.pause is None for s in segs):
        return False
    samples = media.read_audio(audio_source(session), AUDIO_RATE)
    duration = len(samples) / AUDIO_RATE
    fps = float(session.state.fps or 30.0)
    spans = [span_of(tuple(s.pause), speech, fps, duration) for s in segs]

    def whole(hints: list[str], stage: str, known: Any = None) -> tuple[Any, list[Heard]]:
        progress(stage, 0, 1)
        heard_all = known if known is not None else recognizer.transcribe(
            samples, AUDIO_RATE, hints=hints)
        heard, left = assign_words(heard_all.words, spans, speech)
        if left:
            session.log("words_in_no_segment", words=[w.text for w in left], hints=hints)
        progress(stage, 1, 1)
        return heard_all, heard

    kept = extra.get("heard_words", {})
    if extra.get("transcription_pass", 0) >= 1 and all(str(s.index) in kept for s in segs):
        # resumed after pass 1: its words are in the session, nothing to hear again
        heard = [Heard([Word(w["text"], w["start"], w["end"], w["probability"])
                        for w in kept[str(s.index)]["words"]]) for s in segs]
    else:
        first, heard = whole([], "transcribing the whole recording", first)
        if first.text.strip() and not first.words:
            return False  # an engine without word timings: its words cannot be placed
        for seg, h in zip(segs, heard, strict=True):
            _keep_heard(session, seg, h, first.engine, [], "context")
        for i, seg in enumerate(segs):
            spoken = any(e > spans[i][0] and s < spans[i][1] for s, e in speech)
            if spoken and not heard[i].words and seg.audio_file:
                # the whole decode skipped speech (whisper's long form can drop a sentence
                # like the one before it): this segment's clip alone is heard instead
                alone = recognizer.transcribe(
                    media.read_audio(session.path(seg.audio_file), AUDIO_RATE), AUDIO_RATE)
                heard[i] = Heard(list(alone.words))
                _keep_heard(session, seg, heard[i], alone.engine, [], "clip", alone)
        extra["transcription_pass"] = 1
        session.save()
    if not settings.asr.domain_biasing:
        return True
    named = scene_objects([s.transcript for s in segs])
    hints = confident_hints(heard, named)
    extra["object_hints"] = hints
    session.log("scene_objects", hints=hints, named=named,
                probability={n: round(object_probability(heard, n), 3) for n in named})
    session.save()
    again = [i for i, s in enumerate(segs) if hints and worth_hearing_again(s.transcript, hints)]
    if again:
        stage = f"hearing again with '{', '.join(hints)}'"
        if duration <= WHOLE_REHEARING_S:
            second, heard2 = whole(hints, stage)
            engine = second.engine
        else:
            heard2, engine = _hear_windows(recognizer, samples, spans, speech, again, hints,
                                           progress, stage)
        for i in again:
            if has_words(heard2[i].text):
                _keep_heard(session, segs[i], heard2[i], engine, hints, "context")
        session.save()
    return True


WHOLE_REHEARING_S = 60.0
"""A recording up to this long (two of whisper's 30 s windows) is heard again whole, in
context, as pass 1 heard it; a longer one in windows around the segments heard again."""
REHEARING_WINDOW_S = 30.0
"""A window heard again holds consecutive instruction spans while it stays this long (one of
whisper's windows)."""
WINDOW_PAD_S = 1.0
"""Audio kept either side of a window's first and last span, inside the recording."""


def rehearing_windows(spans: list[tuple[float, float]], duration_s: float,
                      ) -> list[tuple[float, float, list[int]]]:
    """(start s, end s, indices into `spans`) of the windows that hear `spans` (sorted) again:
    consecutive spans share one while it stays within `REHEARING_WINDOW_S`; each is padded by
    `WINDOW_PAD_S` within the recording."""
    windows: list[tuple[float, float, list[int]]] = []
    for k, (a, b) in enumerate(spans):
        if windows and b - windows[-1][0] <= REHEARING_WINDOW_S:
            start, _, members = windows[-1]
            windows[-1] = (start, max(b, windows[-1][1]), members + [k])
        else:
            windows.append((a, b, [k]))
    return [(max(0.0, a - WINDOW_PAD_S), min(duration_s, b + WINDOW_PAD_S), m)
            for a, b, m in windows]


def _hear_windows(recognizer: Any, samples: Any, spans: list[tuple[float, float]],
                  speech: list[tuple[float, float]], again: list[int], hints: list[str],
                  progress: Progress, stage: str) -> tuple[list[Heard], str]:
    """Pass 2 of a long recording: the windows around the segments `again` (indices into
    `spans`) heard with `hints`; returns every segment's words (empty outside `again`) and the
    engine.

    Why windows: hearing the whole recording again costs its whole length however few
    segments need it, and on the demos joined (176 s) whisper's prompted long-form decode of
    it took minutes; a window's words are placed by the same rule as the whole recording's
    (`assign_words`, against every segment's span), so a neighbour's words stay its own.
    """
    heard: list[Heard] = [Heard() for _ in spans]
    engine = ""
    windows = rehearing_windows([spans[i] for i in again], len(samples) / AUDIO_RATE)
    for n, (a, b, members) in enumerate(windows):
        progress(stage, n, len(windows))
        clip = samples[int(a * AUDIO_RATE):int(b * AUDIO_RATE)]
        got = recognizer.transcribe(clip, AUDIO_RATE, hints=hints)
        engine = got.engine
        words = [Word(w.text, w.start_s + a, w.end_s + a, w.probability) for w in got.words]
        placed, _ = assign_words(words, spans, speech)
        for k in members:
            heard[again[k]] = placed[again[k]]
    progress(stage, len(windows), len(windows))
    return heard, engine


def hear_clips(
    session: Session, settings: Settings, recognizer: Any, progress: Progress,
    todo: list[SegmentRecord],
) -> None:
    """Passes 1 and 2 clip by clip (each segment's instruction clip alone), saving after each."""
    extra = session.state.extra
    clips = [s for s in session.state.segments if s.audio_file]
    heard: dict[int, Heard] = {}

    def hear(seg: SegmentRecord, hints: list[str], n: int, total: int, stage: str) -> None:
        progress(stage, n, total)
        samples = media.read_audio(session.path(seg.audio_file), AUDIO_RATE)
        transcript = recognizer.transcribe(samples, AUDIO_RATE, hints=hints)
        heard[seg.index] = Heard(list(transcript.words))
        _keep_heard(session, seg, heard[seg.index], transcript.engine, hints, "clip", transcript)
        session.save()

    hints = list(extra.get("object_hints", []))
    for n, seg in enumerate(todo):
        hear(seg, hints, n, len(todo), "transcribing")
    progress("transcribing", len(todo), len(todo))
    if extra.get("transcription_pass", 0) < 1:
        extra["transcription_pass"] = 1
        session.save()
    if not settings.asr.domain_biasing:
        return
    if not hints:
        named = scene_objects([s.transcript for s in clips])
        hints = confident_hints(list(heard.values()), named) if heard else named
        extra["object_hints"] = hints
        session.log("scene_objects", hints=hints, named=named)
        session.save()
    if hints:
        again = [s for s in clips if worth_hearing_again(s.transcript, hints)]
        for n, seg in enumerate(again):
            hear(seg, hints, n, len(again), f"hearing again with '{', '.join(hints)}'")
        progress(f"hearing again with '{', '.join(hints)}'", len(again), len(again))


def rehear_out_of_sequence(
    session: Session, settings: Settings, recognizer: Any, hints: list[str]
) -> None:
    """Hear again, in a few variants, the clips whose step the task sequence does not allow.

    Why: on accented speech whisper-base flips a verb on a hair's difference in the audio
    ("Grasp the juice" heard as "Rest the juice", a bringing before any grasp). The
    grasp-manipulation-release sequence knows such a step is unlikely; among the variants'
    transcripts (`speech.rehearing`) the one heard most often that the sequence accepts
    replaces the original. A step that stays out of sequence is left as heard, for the review
    to ask about.
    """
    segs = [s for s in session.state.segments if s.state == "kept"]
    texts = [s.transcript or "" for s in segs]
    tasks = task_recognizer(settings)
    below = settings.language.abstain_below
    result = recognize_sequence(texts, recognizer=tasks, abstain_below=below)
    flagged = sorted({w.step_index for w in result.warnings})
    for i in flagged:
        seg = segs[i]
        if not seg.audio_file or not has_words(seg.transcript):
            continue
        samples = media.read_audio(session.path(seg.audio_file), AUDIO_RATE)

        def accepted(text: str, i: int = i, seg: SegmentRecord = seg) -> bool:
            if not has_words(text) or text == seg.transcript:
                return False
            trial = recognize_sequence(texts[:i] + [text] + texts[i + 1:], tasks,
                                       abstain_below=below)
            return not any(w.step_index == i for w in trial.warnings)

        best, heard = hear_in_variants(recognizer, samples, AUDIO_RATE, hints, accepted)
        if best is not None:
            session.log("reheard", segment=seg.index, before=seg.transcript, after=best,
                        variants=dict(heard))
            seg.transcript = texts[i] = best
            session.save()


def start_early_work(audio: Path, settings: Settings) -> EarlyHearing:
    """Whisper's pass 1 on `audio`, and MediaPipe's loading, started on background threads.

    Why a function of its own: `encode_recording` calls it before the inputs are checked
    (reading the video's frames and the audio, on one core), so the models load meanwhile;
    `run_stage1` calls it when nobody did. Neither changes a result (see `EarlyHearing`,
    `daemons.warm_up`).
    """
    early = EarlyHearing(audio, settings)
    if settings.perception.prefetch:
        daemons.warm_up(hand_detector(settings))
    return early


def load_language(settings: Settings) -> None:
    """Load spaCy and the task recognizer (MiniLM), which the scene's objects and the
    proposals need once pass 1 is heard.

    Why here and now: `run_stage1` calls it while pass 1 is still being heard on its own
    thread (`EarlyHearing`), when the main thread has nothing else to do but wait; loading
    them after it (about 1.5 s of CPU, mostly Python) kept the main thread busy with the
    second core running only the prefetch. Not at start-up: their imports would compete for
    the interpreter with the input checks and the segmentation, which everything waits for.
    Loaded models answer the same whenever they were loaded, so this changes no result.
    """
    recognize_sequence(["Grasp the cup."], recognizer=task_recognizer(settings),
                       abstain_below=settings.language.abstain_below)


def run_stage1(
    session: Session, settings: Settings, progress: Progress | None = None,
    early: EarlyHearing | None = None,
) -> None:
    """Segments, clips, transcripts and proposals; skips what the session already has.

    `early`: `start_early_work`'s, when the caller started it (on this session's
    `audio_source`; another file's is cancelled). It is used while pass 1 is still to be
    heard (a session resumed after segmenting but before pass 1 was kept too) and cancelled
    when the session has pass 1's words already."""
    progress = progress or no_progress
    if early is not None and early.path != audio_source(session).resolve():
        early.cancel()
        early = None
    if not session.reached("segmented"):
        early = early or start_early_work(audio_source(session), settings)
        progress("segmenting", 0, 1)
        segment_session(session, settings)
        progress("segmenting", 1, 1)
    if early is not None and (session.reached("transcribed")
                              or session.state.extra.get("transcription_pass", 0) >= 1):
        early.cancel()  # pass 1's words are in the session: its hearing is not needed
        early = None
    if not session.reached("transcribed"):
        PREFETCHES.start(session, settings)
        load_language(settings)  # while pass 1 is heard on its thread
        transcribe_session(session, settings, progress, early)
        propose(session, settings)
        session.advance("transcribed")
