"""Stage 1, before the user is asked: stops and segments, instruction clips, transcripts.

Each step saves the session when it finishes a unit of work (a segment transcribed), so a
killed run resumed with `ites encode --resume DIR` redoes nothing that was finished. Nothing
here talks to a person: the proposals (`proposals.propose`) are written into the session and
applied by `editing.accept_proposals` (`--yes`), the terminal prompts or the dialogue.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from ites_agent import media
from ites_agent.config import Settings, get_settings
from ites_agent.language.scene import scene_objects, worth_hearing_again
from ites_agent.language.sequence import recognize_sequence
from ites_agent.language.utterances import has_words
from ites_agent.perception.segmentation import segment_video
from ites_agent.pipeline.inputs import (
    AUDIO_RATE,
    Progress,
    audio_source,
    no_progress,
    task_recognizer,
)
from ites_agent.pipeline.prefetch import PREFETCHES
from ites_agent.pipeline.proposals import propose
from ites_agent.session import SegmentRecord, Session
from ites_agent.speech.cutting import instruction_audio
from ites_agent.speech.recognizers import make_recognizer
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


def transcribe_session(session: Session, settings: Settings, progress: Progress) -> None:
    """Transcribe each segment's clip, in two passes, saving after each clip.

    Pass 1 hears every clip with the teaching vocabulary alone. The scene's object is then the
    one the transcripts name most often (a demonstrator names it in most steps, and a
    recognizer gets it right in some); pass 2 hears again, with that name as a hint, the clips
    whose transcript does not contain it. The recognizer's leak guard keeps a hint out of a
    transcript whose audio does not hold it.
    """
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
        again = [s for s in clips if worth_hearing_again(s.transcript, hints)]
        for n, seg in enumerate(again):
            hear(seg, hints, n, len(again), f"hearing again with '{', '.join(hints)}'")
        progress(f"hearing again with '{', '.join(hints)}'", len(again), len(again))
    extra["transcription_pass"] = 2
    session.save()
    if extra.get("transcription_pass", 0) < 3:
        rehear_out_of_sequence(session, settings, recognizer, hints)
        extra["transcription_pass"] = 3
        session.save()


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


def run_stage1(
    session: Session, settings: Settings | None = None, progress: Progress | None = None
) -> None:
    """Segments, clips, transcripts and proposals; skips what the session already has."""
    settings = settings or get_settings()
    progress = progress or no_progress
    if not session.reached("segmented"):
        progress("segmenting", 0, 1)
        segment_session(session, settings)
        progress("segmenting", 1, 1)
    if not session.reached("transcribed"):
        PREFETCHES.start(session, settings)
        transcribe_session(session, settings, progress)
        propose(session, settings)
        session.advance("transcribed")
