"""Review proposals: what the agent suggests doing with each segment before the user decides.

Written into the session (`SegmentRecord.proposal`, `.proposal_reason`, `.split`) and applied
by `editing.accept_proposals` (`--yes`), the terminal prompts of `ites encode`, or the
dialogue; nothing here asks anyone.
"""

from __future__ import annotations

import numpy as np

from ites_agent.config import Settings
from ites_agent.language.utterances import continues, has_words, sentences
from ites_agent.perception.stops import inner_stop
from ites_agent.pipeline.inputs import task_recognizer
from ites_agent.session import SegmentRecord, Session, SplitPlan
from ites_agent.taskmodel import TASKS


def propose(session: Session, settings: Settings) -> None:
    """Write review proposals into the segments.

    - no speech before the first or after the last instruction: ignore (a movement that is no
      step of the operation);
    - no speech between instructions, or a sentence spoken across two pauses: merge with the
      next segment;
    - two instructions in one segment: flag it as under-segmented (`split`).
    """
    segs = [s for s in session.state.segments if s.state == "kept"]
    spoken = [i for i, s in enumerate(segs) if has_words(s.transcript)]
    for i, seg in enumerate(segs):
        seg.proposal, seg.proposal_reason = None, None
        if not has_words(seg.transcript):
            if not spoken or i < spoken[0] or i > spoken[-1]:
                seg.proposal, seg.proposal_reason = "ignore", "no instruction was spoken"
            else:
                seg.proposal = "merge_next"
                seg.proposal_reason = "no instruction in its pause: part of the next step"
        elif (i + 1 < len(segs) and continues(seg.transcript, segs[i + 1].transcript)
              and not both_steps(seg.transcript, segs[i + 1].transcript, settings)):
            seg.proposal = "merge_next"
            seg.proposal_reason = "its sentence goes on in the next pause"
    for seg in segs:
        seg.split = None
        parts = split_text(seg.transcript, settings) if seg.proposal is None else None
        if parts is not None:
            seg.proposal = "split"
            seg.split = plan_split(session, seg, parts)
            seg.proposal_reason = (
                "two instructions in one segment: split it at the stillest moment inside "
                f"(frame {seg.split.frame}), or redo" if seg.split else
                "two instructions in one segment, and no second stop inside it: redo it")
    session.save()


def both_steps(text: str, following: str, settings: Settings) -> bool:
    """Whether two transcripts are each an instruction of their own (a task of the catalogue).

    Why: whisper, hearing a long recording whole, writes consecutive instructions as one
    run-on sentence ("Rasp the juice," | "pick up the juice,"), which reads as a sentence
    spoken across two pauses; merging them lost 14 of 42 steps on the demonstrations played
    back to back. A sentence really cut by a pause leaves a part that is no step ("the
    juice.")."""
    results = task_recognizer(settings).recognize_many(
        [text.strip().rstrip(",;:-"), following.strip()])
    return all(r.task in TASKS for r in results)


def plan_split(
    session: Session, seg: SegmentRecord, parts: tuple[str, str]
) -> SplitPlan | None:
    """Where to cut a segment whose instruction holds two steps, or None when there is no stop.

    The demonstrator said two steps in one pause and did both without a full stop between
    them; the cut is the stop inside the segment (`perception.stops.inner_stop`). The words go
    to the parts as `parts` says (`split_text`).
    """
    signal = np.asarray(session.state.extra.get("segmentation", {}).get("signal", []), float)
    fps = float(session.state.fps or 30.0)
    frame = inner_stop(signal, fps, seg.start_frame, seg.end_frame)
    if frame is None:
        return None
    return SplitPlan(frame=frame, first=parts[0], second=parts[1])


def split_text(text: str | None, settings: Settings) -> tuple[str, str] | None:
    """The sentences before the second instruction, and the rest (None with fewer than two)."""
    if not has_words(text):
        return None
    said = sentences(text)
    if len(said) < 2:
        return None
    results = task_recognizer(settings).recognize_many(said)
    steps = [i for i, r in enumerate(results) if r.task in TASKS]
    if len(steps) < 2:
        return None
    cut = steps[1]
    return " ".join(said[:cut]), " ".join(said[cut:])
