"""Stage 1 and stage 2 as plain functions over a session: the spine the dialogue drives.

Stage 1 (before the user is asked): stops and segments, each segment's instruction clip,
transcripts, and proposals for review. Stage 2: tasks recognized in sequence, skill parameters
extracted per task, the task model written. Each step saves the session when it finishes a
unit of work (a segment transcribed, a task encoded), so a killed run resumed with
`ites encode --resume DIR` redoes nothing that was finished.

Nothing here talks to a person: proposals are written into the session and applied by
`editing.accept_proposals` (`--yes`), the terminal prompts of `ites encode`, or the dialogue.
"""

from __future__ import annotations

import atexit
import datetime as _dt
import logging
import re
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from ites_agent import media
from ites_agent.config import Settings, get_settings
from ites_agent.errors import ItesError, MediaError
from ites_agent.intrinsics import Intrinsics
from ites_agent.session import Inputs, SegmentRecord, Session, SplitPlan
from ites_agent.taskmodel import TASKS, SegmentRef, Task, TaskModel, new_task

log = logging.getLogger(__name__)

#: progress(stage, done, total): called as long steps advance.
Progress = Callable[[str, int, int], None]

AUDIO_RATE = 16000


def _no_progress(stage: str, done: int, total: int) -> None:
    return None


# ---------------------------------------------------------------------------------------------
# inputs and the session


def load_intrinsics(path: Path | None, settings: Settings) -> Intrinsics:
    """Intrinsics from a JSON file (`fx, fy, cx, cy, width, height`, as `ites record` writes
    it), else the settings'."""
    return Intrinsics.from_camera(settings.camera) if path is None else Intrinsics.from_file(path)


def load_depth(path: Path, n_frames: int) -> np.ndarray:
    """Depth frames (frames x H x W, millimetres), memory-mapped; the count must match the video."""
    try:
        depth = np.load(path, mmap_mode="r", allow_pickle=False)
    except FileNotFoundError:
        raise ItesError(f"{path}: depth file not found") from None
    except (ValueError, OSError) as exc:
        raise ItesError(f"{path}: not a numpy depth array ({exc})") from None
    if depth.ndim != 3:
        raise ItesError(f"{path}: depth must be frames x height x width, got shape {depth.shape}")
    if depth.shape[0] != n_frames:
        raise ItesError(
            f"{path}: {depth.shape[0]} depth frames, but the video has {n_frames}"
        )
    return depth


def default_session_dir(video: Path, settings: Settings) -> Path:
    """A new folder under the sessions directory, named after the video and the time."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return settings.paths.sessions_dir / f"{video.stem}-{stamp}"


def open_or_create_session(
    video: Path | None = None,
    audio: Path | None = None,
    depth: Path | None = None,
    intrinsics: Path | None = None,
    session_dir: Path | None = None,
    resume: Path | None = None,
    settings: Settings | None = None,
) -> Session:
    """Check the inputs and create a session for them, or reopen `resume`.

    Inputs are checked before anything is written, so a bad file costs nothing: the video must
    decode, its audio (or `audio`) must exist, depth must have one frame per video frame.
    """
    settings = settings or get_settings()
    if resume is not None:
        return Session.open(resume)
    if video is None:
        raise ItesError("no video given (ites encode VIDEO, or --resume SESSION_DIR)")
    video = Path(video).resolve()
    info = media.probe_video(video)
    if audio is not None:
        audio = Path(audio).resolve()
        if not audio.exists():
            raise MediaError(audio, "file not found")
        if not media.has_audio(audio):
            raise MediaError(audio, "has no audio")
    elif not media.has_audio(video):
        raise MediaError(video, "has no audio track; give the instructions' audio with --audio WAV")
    if depth is not None:
        depth = Path(depth).resolve()
        load_depth(depth, info.n_frames)
    if intrinsics is not None:
        intrinsics = Path(intrinsics).resolve()
        load_intrinsics(intrinsics, settings)
    root = Path(session_dir) if session_dir else default_session_dir(video, settings)
    inputs = Inputs(
        video=str(video),
        audio=str(audio) if audio else None,
        depth=str(depth) if depth else None,
        intrinsics=str(intrinsics) if intrinsics else None,
    )
    session = Session.create(root, inputs)
    session.state.fps = info.fps
    session.state.n_frames = info.n_frames
    session.state.frame_size = (info.width, info.height)
    session.save()
    return session


def _audio_source(session: Session) -> Path:
    inputs = session.state.inputs
    return Path(inputs.audio or inputs.video)


# ---------------------------------------------------------------------------------------------
# stage 1


def segment_session(session: Session, settings: Settings) -> None:
    """Stops, segments and one instruction clip per segment (16 kHz WAV in audio/)."""
    from ites_agent.perception.segmentation import segment_video
    from ites_agent.speech.cutting import instruction_audio

    video = Path(session.state.inputs.video)
    audio_path = _audio_source(session)
    samples = media.read_audio(audio_path, AUDIO_RATE)
    duration = session.state.n_frames / session.state.fps
    if len(samples) < 0.98 * duration * AUDIO_RATE:
        message = (f"{audio_path}: audio is {len(samples) / AUDIO_RATE:.1f} s, shorter than "
                   f"the video ({duration:.1f} s); segments past its end have no instruction")
        log.warning(message)
        session.state.warnings.append(message)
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


def transcribe_session(session: Session, settings: Settings, progress: Progress) -> None:
    """Transcribe each segment's clip, in two passes, saving after each clip.

    Pass 1 hears every clip with the teaching vocabulary alone. The scene's object is then the
    one the transcripts name most often (a demonstrator names it in most steps, and a
    recognizer gets it right in some); pass 2 hears again, with that name as a hint, the clips
    whose transcript does not contain it. The recognizer's leak guard keeps a hint out of a
    transcript whose audio does not hold it.
    """
    from ites_agent.speech.recognizers import make_recognizer

    extra = session.state.extra
    clips = [s for s in session.state.segments if s.audio_file]
    todo = [s for s in clips if s.transcript is None]
    if not todo and extra.get("transcription_pass", 0) >= 3:
        return
    recognizer = make_recognizer(settings, purpose="instruction")

    def hear(seg: SegmentRecord, hints: list[str], n: int, total: int, stage: str) -> None:
        progress(stage, n, total)
        samples = media.read_audio(session.path(seg.audio_file), AUDIO_RATE)
        transcript = recognizer.transcribe(samples, AUDIO_RATE, hints=hints)
        seg.transcript = transcript.text.strip()
        seg.transcript_engine = transcript.engine
        seg.transcript_confidence = round(float(transcript.confidence), 4)
        session.save()
        session.log("transcribed", segment=seg.index, text=seg.transcript,
                    engine=transcript.engine, hints=hints)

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
        hints = scene_objects([s.transcript for s in clips])
        extra["object_hints"] = hints
        session.log("scene_objects", hints=hints)
        session.save()
    if hints and extra.get("transcription_pass", 0) < 2:
        again = [s for s in clips if _worth_hearing_again(s.transcript, hints)]
        for n, seg in enumerate(again):
            hear(seg, hints, n, len(again), f"hearing again with '{', '.join(hints)}'")
        progress(f"hearing again with '{', '.join(hints)}'", len(again), len(again))
    extra["transcription_pass"] = 2
    session.save()
    if extra.get("transcription_pass", 0) < 3:
        rehear_out_of_sequence(session, settings, recognizer, hints)
        extra["transcription_pass"] = 3
        session.save()


#: Small changes to a clip that a person would not hear but that move whisper's beam search:
#: silence before or after, a softer level. Hearing a clip in several of them is a cheap n-best.
_VARIANTS: tuple[tuple[str, float, float], ...] = (
    ("lead-in", 0.3, 1.0), ("tail", -0.3, 1.0), ("softer", 0.0, 0.7),
)


def _variant(samples: np.ndarray, pad_s: float, gain: float) -> np.ndarray:
    pad = np.zeros(int(abs(pad_s) * AUDIO_RATE), np.float32)
    x = samples * np.float32(gain)
    return np.concatenate([pad, x]) if pad_s > 0 else np.concatenate([x, pad])


def rehear_out_of_sequence(
    session: Session, settings: Settings, recognizer: Any, hints: list[str]
) -> None:
    """Hear again, in a few variants, the clips whose step the task sequence does not allow.

    Why: on accented speech whisper-base flips a verb on a hair's difference in the audio
    ("Grasp the juice" heard as "Rest the juice", a bringing before any grasp). The
    grasp-manipulation-release sequence knows such a step is unlikely; among the variants'
    transcripts the one heard most often that the sequence accepts replaces the original
    (hearing stops early once one such transcript has come twice: a third cannot outvote it).
    A step that stays out of sequence is left as heard, for the review to ask about.
    """
    from collections import Counter

    from ites_agent.language.sequence import recognize_sequence

    segs = [s for s in session.state.segments if s.state == "kept"]
    texts = [s.transcript or "" for s in segs]
    task_recognizer = _task_recognizer(settings)
    result = recognize_sequence(texts, recognizer=task_recognizer)
    flagged = sorted({w.step_index for w in result.warnings})
    for i in flagged:
        seg = segs[i]
        if not seg.audio_file or not _has_words(seg.transcript):
            continue
        samples = media.read_audio(session.path(seg.audio_file), AUDIO_RATE)

        def accepted(text: str) -> bool:
            if not _has_words(text) or text == seg.transcript:
                return False
            trial = recognize_sequence(texts[:i] + [text] + texts[i + 1:], task_recognizer)
            return not any(w.step_index == i for w in trial.warnings)

        heard: Counter[str] = Counter()
        fits: dict[str, bool] = {}
        for _, pad, gain in _VARIANTS:
            text = recognizer.transcribe(_variant(samples, pad, gain), AUDIO_RATE,
                                         hints=hints).text.strip()
            heard[text] += 1
            if text not in fits:
                fits[text] = accepted(text)
            if fits[text] and heard[text] >= 2:
                break
        best = next((text for text, _n in heard.most_common() if fits[text]), None)
        if best is not None:
            session.log("reheard", segment=seg.index, before=seg.transcript, after=best,
                        variants=dict(heard))
            seg.transcript = texts[i] = best
            session.save()


#: How many transcripts must name an object for it to be the scene's: once may be a slip.
SCENE_OBJECT_MIN_NAMED = 2


def scene_objects(texts: list[str | None]) -> list[str]:
    """The object the transcripts name most often, when at least two name it (else empty).

    Why two: a demonstrator names the object in most steps, while a recognizer's slip names a
    different word each time ("Bring the stem", "Pick up this time" for "the spam"); a hint
    from a single hearing would be heard again in every clip and give every step a wrong
    object, where no object leaves the question open for the review.
    """
    from collections import Counter

    from ites_agent.language.objects import extract_object

    counts: Counter[str] = Counter()
    for text in texts:
        if _has_words(text):
            name, _ = extract_object(text)
            if name:
                counts[name.lower()] += 1
    if not counts:
        return []
    name, n = counts.most_common(1)[0]
    return [name] if n >= SCENE_OBJECT_MIN_NAMED else []


def _worth_hearing_again(text: str | None, hints: list[str]) -> bool:
    """Whether a clip's pass-1 transcript might come out better with the object as a hint.

    Not when it already names the object, nor when it moves the demonstrator's hand and names
    nothing else ("move your hand here", the approach and the retreat): there is no object in
    such a clip for the hint to restore, and hearing it again costs a whisper pass.
    """
    from ites_agent.language.objects import extract_object

    if _mentions(text, hints):
        return False
    return not (_mentions(text, ["hand", "hands"]) and extract_object(text or "")[0] is None)


def _mentions(text: str | None, words: list[str]) -> bool:
    low = (text or "").lower()
    return any(re.search(rf"\b{re.escape(w.lower())}\b", low) for w in words)


_SENTENCE_END = re.compile(r"[.!?]\s*$")


def _has_words(text: str | None) -> bool:
    return bool(text and re.search(r"[A-Za-z]", text))


def propose(session: Session, settings: Settings) -> None:
    """Write review proposals into the segments.

    - no speech before the first or after the last instruction: ignore (a movement that is no
      step of the operation);
    - no speech between instructions, or a sentence spoken across two pauses: merge with the
      next segment;
    - two instructions in one segment: flag it as under-segmented (`split`).
    """
    segs = [s for s in session.state.segments if s.state == "kept"]
    spoken = [i for i, s in enumerate(segs) if _has_words(s.transcript)]
    for i, seg in enumerate(segs):
        seg.proposal, seg.proposal_reason = None, None
        if not _has_words(seg.transcript):
            if not spoken or i < spoken[0] or i > spoken[-1]:
                seg.proposal, seg.proposal_reason = "ignore", "no instruction was spoken"
            else:
                seg.proposal = "merge_next"
                seg.proposal_reason = "no instruction in its pause: part of the next step"
        elif i + 1 < len(segs) and _continues(seg.transcript, segs[i + 1].transcript):
            seg.proposal = "merge_next"
            seg.proposal_reason = "its sentence goes on in the next pause"
    for seg in segs:
        seg.split = None
        parts = _split_text(seg.transcript, settings) if seg.proposal is None else None
        if parts is not None:
            seg.proposal = "split"
            seg.split = plan_split(session, seg, parts)
            seg.proposal_reason = (
                "two instructions in one segment: split it at the stillest moment inside "
                f"(frame {seg.split.frame}), or redo" if seg.split else
                "two instructions in one segment, and no second stop inside it: redo it")
    session.save()


#: A second stop must be this much (log10) stiller than the segment's median motion, i.e. half.
SPLIT_STILLER_BY = 0.3
#: Nor closer than this to the segment's ends (seconds): the stops it already has.
SPLIT_MARGIN_S = 0.5


def plan_split(
    session: Session, seg: SegmentRecord, parts: tuple[str, str]
) -> SplitPlan | None:
    """Where to cut a segment whose instruction holds two steps, or None when there is no stop.

    The demonstrator said two steps in one pause and did both without a full stop between
    them; the hand still slows down where one ends. The cut is the stillest stretch of the
    motion signal inside the segment (`least_motion`, as for the stops themselves), away from
    its ends, and only when it is clearly stiller than the segment's movement. The words go
    to the parts as `parts` says (`_split_text`).
    """
    from ites_agent.perception.stops import least_motion

    signal = np.asarray(session.state.extra.get("segmentation", {}).get("signal", []), float)
    fps = float(session.state.fps or 30.0)
    margin = int(round(SPLIT_MARGIN_S * fps))
    lo, hi = seg.start_frame + margin, min(seg.end_frame - margin, len(signal) - 1)
    if hi - lo < fps:
        return None
    values = np.log10(np.maximum(signal[lo:hi + 1], 1e-9))
    at = least_motion(values, fps)
    if values[max(0, at - 2):at + 3].mean() > np.median(values) - SPLIT_STILLER_BY:
        return None
    return SplitPlan(frame=lo + at, first=parts[0], second=parts[1])


def _split_text(text: str | None, settings: Settings) -> tuple[str, str] | None:
    """The sentences before the second instruction, and the rest (None with fewer than two)."""
    if not _has_words(text):
        return None
    sentences = [s for s in re.split(r"(?<=[.!?])\s+", (text or "").strip()) if _has_words(s)]
    if len(sentences) < 2:
        return None
    results = _task_recognizer(settings).recognize_many(sentences)
    steps = [i for i, r in enumerate(results) if r.task in TASKS]
    if len(steps) < 2:
        return None
    cut = steps[1]
    return " ".join(sentences[:cut]), " ".join(sentences[cut:])


def _continues(text: str | None, following: str | None) -> bool:
    """Whether `following` completes the unfinished sentence `text`."""
    if not _has_words(text) or not _has_words(following):
        return False
    return not _SENTENCE_END.search(text.strip()) and following.strip()[:1].islower()


_recognizer_cache: dict[Path, Any] = {}


def _task_recognizer(settings: Settings):
    """The task recognizer, loaded once per process (loading takes about a second)."""
    from ites_agent.language.tasks import TaskRecognizer

    path = Path(settings.language.model_file)
    if path not in _recognizer_cache:
        _recognizer_cache[path] = TaskRecognizer.load(path)
    return _recognizer_cache[path]


class _Prefetch:
    """Stage 2's perception of one session, started in the background during stage 1.

    Why: the hands and poses at the segments' frames do not depend on what was said, and
    whisper leaves part of the two cores idle (its beam search runs mostly on one), so finding
    them while the speech is transcribed takes the larger part of stage 2 off the wall clock.
    A plain daemon thread with a stop flag, joined at exit, so a process that ends early (an
    error in stage 1, the app quitting) neither waits for it nor kills it inside MediaPipe.
    """

    def __init__(self, session: Session, settings: Settings) -> None:
        from ites_agent.perception import daemons

        self.findings = daemons.Findings()
        self.error: BaseException | None = None
        self._stop = threading.Event()
        spans = [(s.start_frame, s.end_frame) for s in session.state.segments]
        intr = load_intrinsics(
            Path(session.state.inputs.intrinsics) if session.state.inputs.intrinsics else None,
            settings,
        )

        def run() -> None:
            try:
                daemons.prefetch_findings(
                    Path(session.state.inputs.video), spans, float(session.state.fps),
                    tuple(session.state.frame_size), intr, self.findings, self._stop.is_set,
                )
            except Exception as exc:  # noqa: BLE001 - stage 2 redoes the work and reports
                self.error = exc

        self._thread = threading.Thread(target=run, name="ites-prefetch", daemon=True)
        self._thread.start()

    def result(self):
        """The findings, once the background work is done (partial if it failed)."""
        self._thread.join()
        if self.error is not None:
            log.warning("perception ahead of stage 2 failed (%s); stage 2 looks again",
                        self.error)
        return self.findings

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout)


_prefetches: dict[Path, _Prefetch] = {}


def _start_prefetch(session: Session, settings: Settings) -> None:
    if not settings.perception.prefetch or not session.state.segments:
        return
    for old in list(_prefetches):  # one session's at a time: an abandoned one is stopped
        _prefetches.pop(old).stop()
    _prefetches[session.root.resolve()] = _Prefetch(session, settings)


def _prefetched(session: Session):
    """The session's findings from `_start_prefetch`, or fresh ones when none ran."""
    from ites_agent.perception import daemons

    job = _prefetches.pop(session.root.resolve(), None)
    return job.result() if job is not None else daemons.Findings()


@atexit.register
def _stop_prefetches() -> None:
    for job in _prefetches.values():
        job.stop()


def run_stage1(
    session: Session, settings: Settings | None = None, progress: Progress | None = None
) -> None:
    """Segments, clips, transcripts and proposals; skips what the session already has."""
    settings = settings or get_settings()
    progress = progress or _no_progress
    if not session.reached("segmented"):
        progress("segmenting", 0, 1)
        segment_session(session, settings)
        progress("segmenting", 1, 1)
    if not session.reached("transcribed"):
        _start_prefetch(session, settings)
        transcribe_session(session, settings, progress)
        propose(session, settings)
        session.advance("transcribed")


# ---------------------------------------------------------------------------------------------
# stage 2


def recognize_tasks(session: Session, settings: Settings | None = None) -> list[str]:
    """Recognize the kept segments' tasks in sequence; returns the sequence warnings.

    A task the user set (`task_from_user`) is kept as it is; objects carry across steps.
    """
    from ites_agent.language.sequence import recognize_sequence

    settings = settings or get_settings()
    kept = session.kept_segments()
    texts = [s.transcript or "" for s in kept]
    fixed = {i: s.task for i, s in enumerate(kept) if s.task_from_user and s.task}
    result = recognize_sequence(texts, recognizer=_task_recognizer(settings), fixed=fixed)
    for seg, step in zip(kept, result.steps, strict=True):
        if not seg.task_from_user:
            seg.task = step.task
            seg.task_confidence = round(float(step.confidence), 4)
        seg.object, seg.attribute = step.object, step.attribute
    warnings = [f"step {w.step_index + 1}: {w.message}" for w in result.warnings]
    session.state.extra["sequence_warnings"] = warnings
    session.save()
    return warnings


def _steps(session: Session) -> list[SegmentRecord]:
    """Kept segments that are steps (talk recognized as NONE is not)."""
    return [s for s in session.kept_segments() if s.task and s.task != "NONE"]


def _operations(steps: list[SegmentRecord]) -> list[list[int]]:
    """Group step positions into grasp-manipulation-release operations.

    An operation runs from the approach before a GRASP to the retreat after its RELEASE.
    """
    groups: list[list[int]] = []
    current: list[int] = []
    released = False
    for i, seg in enumerate(steps):
        if seg.task == "GRASP" and any(steps[j].task == "GRASP" for j in current):
            groups.append(current)
            current = []
            released = False
        elif released and seg.task != "PTG12":
            groups.append(current)
            current = []
            released = False
        current.append(i)
        if seg.task == "RELEASE":
            released = True
    if current:
        groups.append(current)
    return groups


def _skill_parameters(
    session: Session, settings: Settings, progress: Progress
) -> dict[int, dict[str, Any]]:
    """Per step (segment index): {parameter: ParamValue}; cached in the session for resume."""
    from ites_agent.perception import daemons

    steps = _steps(session)
    cache: dict[str, Any] = session.state.extra.setdefault("skills", {})
    video = Path(session.state.inputs.video)
    fps = float(session.state.fps)
    size = tuple(session.state.frame_size)
    intr = load_intrinsics(
        Path(session.state.inputs.intrinsics) if session.state.inputs.intrinsics else None,
        settings,
    )
    depth = (load_depth(Path(session.state.inputs.depth), session.state.n_frames)
             if session.state.inputs.depth else None)
    world = daemons.find_world_frame(video, [s.start_frame for s in steps[:3]], settings.camera,
                                     intrinsics=intr)

    findings = _prefetched(session)
    laterality: dict[int, Any] = {}
    for group in _operations(steps):
        grasp_ends = [steps[i].end_frame for i in group if steps[i].task == "GRASP"]
        span = (steps[group[0]].start_frame, steps[group[-1]].end_frame)
        value = daemons.determine_laterality(video, grasp_ends, span,
                                             known_hands=findings.hands)
        for i in group:
            laterality[steps[i].index] = value

    def key(seg: SegmentRecord) -> str:
        return f"{seg.index}:{seg.task}:{seg.start_frame}-{seg.end_frame}"

    def work(seg: SegmentRecord) -> tuple[SegmentRecord, dict[str, Any]]:
        lat = laterality.get(seg.index)
        ctx = daemons.SegmentContext(
            video=video, task=seg.task, start_frame=seg.start_frame, end_frame=seg.end_frame,
            fps=fps, frame_size=size, text=seg.transcript or "", object_name=seg.object,
            object_attribute=seg.attribute,
            laterality=lat.value if lat is not None else None,
            depth=depth, intrinsics=intr, world=world,
        )
        params = daemons.extract_skill_parameters(ctx, findings=findings)
        if lat is not None:
            params["hand_laterality"] = lat
        return seg, {name: _param_json(v) for name, v in params.items()}

    todo = [s for s in steps if key(s) not in cache and s.task in TASKS]
    done = 0
    progress("extracting skill parameters", 0, len(todo))
    workers = max(1, min(settings.perception.workers, len(todo) or 1))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for seg, params in pool.map(work, todo):
            cache[key(seg)] = params
            session.save()
            done += 1
            progress("extracting skill parameters", done, len(todo))
    return {s.index: cache.get(key(s), {}) for s in steps}


def _param_json(value: Any) -> dict[str, Any]:
    """A ParamValue as plain JSON for the session cache."""
    out = {"value": _plain(value.value), "reason": value.reason,
           "coordinate_system": value.coordinate_system}
    extra = getattr(value, "extra", None)
    if extra:
        out["extra"] = _plain(extra)
    return out


def _plain(value: Any) -> Any:
    """numpy scalars and arrays to JSON-ready Python values."""
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def build_task_model(session: Session, skills: dict[int, dict[str, Any]]) -> TaskModel:
    """The task model of the session's steps, with inheritable parameters filled.

    A GRASP's prepre_grasp_position comes from the approach before it; a task's start_position,
    when its own daemon found none, from the previous task's end_position.
    """
    fps = float(session.state.fps)
    tasks: list[Task] = []
    for seg in _steps(session):
        if seg.task not in TASKS:
            continue
        task = new_task(
            seg.task,
            segment=SegmentRef(start_frame=seg.start_frame, end_frame=seg.end_frame,
                               start_s=round(seg.start_frame / fps, 3),
                               end_s=round(seg.end_frame / fps, 3)),
            verbal_input=seg.transcript,
            recognition={"confidence": seg.task_confidence,
                         "engine": "user" if seg.task_from_user else "minilm",
                         "transcript_engine": seg.transcript_engine},
        )
        found = skills.get(seg.index, {})
        for name, param in task.parameters.items():
            got = found.get(name)
            if name == "target_object_name":
                param.value, param.source = seg.object, "verbal"
                param.reason = None if seg.object else "the instruction names no object"
                continue
            if name == "target_object_attribute":
                param.value, param.source = seg.attribute, "verbal"
                param.reason = None if seg.attribute else "the instruction gives no attribute"
                continue
            if got is None:
                param.reason = "no daemon extracts this parameter yet"
                continue
            param.value = got["value"]
            param.reason = got.get("reason") if got["value"] is None else None
            param.filled_by_daemon = got["value"] is not None
            param.source = "demonstration"
            if got.get("coordinate_system"):
                param.coordinate_system = got["coordinate_system"]
            for k, v in (got.get("extra") or {}).items():
                setattr(param, k, v)
        tasks.append(task)
    _inherit(tasks)
    return TaskModel(rawdata_path=session.state.inputs.video, tasks=tasks)


def _inherit(tasks: list[Task]) -> None:
    """Fill parameters that follow from neighbouring tasks."""
    for prev, task in zip(tasks, tasks[1:]):
        start, end = task.parameters["start_position"], prev.parameters["end_position"]
        if start.value is None and end.value is not None:
            start.value, start.coordinate_system = end.value, end.coordinate_system
            start.source, start.reason = "inherited", None
        if task.task == "GRASP" and prev.task == "PTG12":
            pre, src = task.parameters["prepre_grasp_position"], prev.parameters["start_position"]
            if pre.value is None and src.value is not None:
                pre.value, pre.coordinate_system = src.value, src.coordinate_system
                pre.source, pre.reason = "inherited", None


def run_stage2(
    session: Session,
    settings: Settings | None = None,
    output: Path | None = None,
    progress: Progress | None = None,
) -> Path:
    """Recognize tasks, extract skill parameters, write the task model; returns its path."""
    settings = settings or get_settings()
    progress = progress or _no_progress
    recognize_tasks(session, settings)
    session.advance("recognized")
    skills = _skill_parameters(session, settings, progress)
    model = build_task_model(session, skills)
    out = Path(output) if output else session.path("taskmodel.json")
    model.write(out)
    if out.resolve() != session.path("taskmodel.json").resolve():
        model.write(session.path("taskmodel.json"))
    session.state.taskmodel_file = str(out.resolve())
    session.advance("encoded")
    session.log("emitted", path=str(out))
    return out


# ---------------------------------------------------------------------------------------------
# the summary a person reads


def summary_lines(session: Session, model: TaskModel | None = None) -> list[str]:
    """One line per step: span, transcript, task, object, parameters that stayed empty and why."""
    lines = []
    tasks = iter(model.tasks) if model else iter(())
    for seg in session.state.segments:
        span = f"{seg.start_s:6.2f}-{seg.end_s:6.2f}s"
        said = f'"{seg.transcript}"' if seg.transcript else "(no speech)"
        if seg.state != "kept":
            lines.append(f"{seg.index:2d} {span} {said} -> {seg.state}")
            continue
        if seg.task not in TASKS:
            lines.append(f"{seg.index:2d} {span} {said} -> not encoded ({seg.task or 'no task'})")
            continue
        task = next(tasks, None)
        empty = []
        if task is not None:
            empty = [f"{n} ({p.reason})" for n, p in task.parameters.items()
                     if p.value is None and n != "target_object_attribute"]
        obj = seg.object or "-"
        conf = f"{seg.task_confidence:.2f}" if seg.task_confidence is not None else "?"
        line = f"{seg.index:2d} {span} {said} -> {seg.task} ({conf}) object={obj}"
        if empty:
            line += "; empty: " + "; ".join(empty)
        lines.append(line)
    return lines
