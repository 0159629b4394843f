"""Edits the user (or `--yes`) makes to a session's segments, each one undoable.

Why one module: the batch encoder accepting proposals, the dialogue manager obeying a spoken
"merge 2 and 3" and the review screen's keys must change a session in exactly the same way.
Every edit records a decision first (with the segments as they were), applies the change,
and saves once (one atomic write per decision), so undo is one `Session.undo()` and a crash
loses nothing.

Segments keep their numbers (from 1, time order) through edits; an ignored or merged segment
stays in the list with its state, so the numbers the user has heard never shift.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from ites_agent.errors import SessionError
from ites_agent.session import SegmentRecord, Session
from ites_agent.taskmodel import NON_TASK_LABELS, TASKS

_P = ParamSpec("_P")
_R = TypeVar("_R")


def _one_save(edit: Callable[_P, _R]) -> Callable[_P, _R]:
    """Run an edit inside `Session.saved_once`: its decision and its change are one write."""

    @functools.wraps(edit)
    def saved(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        session = args[0]
        assert isinstance(session, Session)
        with session.saved_once():
            return edit(*args, **kwargs)

    return saved


def _kept(session: Session, index: int) -> SegmentRecord:
    seg = session.segment(index)
    if seg.state != "kept":
        raise SessionError(f"segment {index} is already {seg.state}")
    return seg


@_one_save
def ignore(session: Session, index: int, by: str = "user") -> None:
    """Leave segment `index` out of the task model (talk, or a movement that is no step)."""
    seg = _kept(session, index)
    session.record_decision("ignore", by=by, segment=index)
    seg.state = "ignored"
    seg.proposal = None
    session.save()


@_one_save
def keep(session: Session, index: int, by: str = "user") -> None:
    """Bring an ignored segment back."""
    seg = session.segment(index)
    if seg.state != "ignored":
        raise SessionError(f"segment {index} is {seg.state}, not ignored")
    session.record_decision("keep", by=by, segment=index)
    seg.state = "kept"
    session.save()


@_one_save
def merge(session: Session, first: int, second: int, by: str = "user") -> None:
    """Join two adjacent kept segments into the earlier one.

    The earlier one takes the span of both; its instruction is the first non-empty transcript
    (a segment whose own pause had no instruction inherits the next one's), or both joined when
    both have words (one sentence spoken across two pauses).
    """
    a_idx, b_idx = sorted((first, second))
    a, b = _kept(session, a_idx), _kept(session, b_idx)
    between = [s for s in session.state.segments if a_idx < s.index < b_idx and s.state == "kept"]
    if between:
        raise SessionError(f"segments {a_idx} and {b_idx} are not adjacent")
    session.record_decision("merge", by=by, segments=[a_idx, b_idx])
    a.end_frame, a.end_s = b.end_frame, b.end_s
    texts = [t.strip() for t in (a.transcript, b.transcript) if t and t.strip()]
    a.transcript = _join_sentences(texts) if texts else None
    if a.transcript_engine is None:
        a.transcript_engine = b.transcript_engine
    a.task = None
    a.task_confidence = None
    a.proposal = None
    b.state = "merged"
    b.merged_into = a.index
    b.proposal = None
    session.save()


def _join_sentences(texts: list[str]) -> str:
    """'Grasp' + 'the juice.' -> 'Grasp the juice.' (white space folded)."""
    return " ".join(" ".join(texts).split())


def neighbour(session: Session, index: int, direction: str) -> int:
    """The kept segment before (`previous`) or after (`next`) `index`."""
    kept = [s.index for s in session.kept_segments()]
    if index not in kept:
        raise SessionError(f"segment {index} is not kept")
    pos = kept.index(index) + (-1 if direction == "previous" else 1)
    if not 0 <= pos < len(kept):
        raise SessionError(f"segment {index} has no {direction} segment to merge with")
    return kept[pos]


@_one_save
def correct(session: Session, index: int, text: str, by: str = "user") -> None:
    """Replace a segment's transcript; its task is recognized again from the new text."""
    seg = session.segment(index)
    text = text.strip()
    if not text:
        raise SessionError("the corrected text is empty")
    session.record_decision("correct", by=by, segment=index, text=text)
    seg.transcript = text
    seg.corrected = True
    seg.task = None
    seg.task_confidence = None
    seg.task_from_user = False
    seg.object = None
    seg.attribute = None
    session.save()


@_one_save
def set_task(session: Session, index: int, label: str, by: str = "user") -> None:
    """The user says which task a step is ("step 2 is grasping")."""
    if label not in TASKS and label not in NON_TASK_LABELS:
        raise SessionError(f"unknown task {label!r}")
    seg = session.segment(index)
    session.record_decision("set_task", by=by, segment=index, task=label)
    seg.task = label
    seg.task_confidence = 1.0
    seg.task_from_user = True
    session.save()


@_one_save
def split(session: Session, index: int, by: str = "user") -> int:
    """Cut segment `index` in two as its split proposal plans; returns the new segment's number.

    The first part keeps the number, the pause and the clip; the second starts at the plan's
    frame with the second instruction's words, and takes the next number: the segments after
    it move up by one (the one edit that renumbers, since a step is added; undo restores).
    """
    seg = _kept(session, index)
    plan = seg.split
    if seg.proposal != "split" or plan is None:
        raise SessionError(f"segment {index} has no second stop to split at")
    if not seg.start_frame < plan.frame < seg.end_frame:
        raise SessionError(f"segment {index}: frame {plan.frame} is not inside it")
    session.record_decision("split", by=by, segment=index, frame=plan.frame)
    fps = float(session.state.fps or 30.0)
    for other in session.state.segments:
        if other.index > index:
            other.index += 1
        if other.merged_into is not None and other.merged_into > index:
            other.merged_into += 1
    second = SegmentRecord(
        index=index + 1, start_frame=plan.frame, end_frame=seg.end_frame,
        start_s=round(plan.frame / fps, 3), end_s=seg.end_s, transcript=plan.second,
        transcript_engine=seg.transcript_engine,
        transcript_confidence=seg.transcript_confidence,
    )
    seg.end_frame, seg.end_s = plan.frame, round(plan.frame / fps, 3)
    seg.transcript = plan.first
    seg.task = seg.task_confidence = seg.object = seg.attribute = None
    seg.task_from_user = False
    seg.proposal = seg.proposal_reason = seg.split = None
    segments = session.state.segments
    segments.insert(segments.index(seg) + 1, second)
    session.save()
    return second.index


def accept_proposals(session: Session, by: str = "auto") -> list[str]:
    """Apply every open proposal (what `--yes` does); returns one line per change made."""
    done: list[str] = []
    for seg in list(session.state.segments):
        if seg.state != "kept" or not seg.proposal:
            continue
        if seg.proposal == "ignore":
            reason = seg.proposal_reason or "proposed"
            ignore(session, seg.index, by=by)
            done.append(f"ignored segment {seg.index} ({reason})")
        elif seg.proposal in ("merge_next", "merge_previous"):
            direction = "next" if seg.proposal == "merge_next" else "previous"
            try:
                other = neighbour(session, seg.index, direction)
            except SessionError:
                seg.proposal = None
                continue
            merge(session, seg.index, other, by=by)
            done.append(f"merged segments {min(seg.index, other)} and {max(seg.index, other)}")
        elif seg.proposal == "split" and seg.split is not None:
            frame = seg.split.frame
            new = split(session, seg.index, by=by)
            done.append(f"split segment {seg.index} at frame {frame} (the second part is "
                        f"segment {new}; later segments moved up by one)")
    return done


@_one_save
def dismiss_proposal(session: Session, index: int, by: str = "user") -> None:
    """The user answers "no" to a proposal (ignore, merge, split): the segment stays as it is.

    Recorded like any other decision, so undo brings the proposal (and its question) back.
    """
    seg = session.segment(index)
    if not seg.proposal:
        raise SessionError(f"segment {index} has no open proposal")
    session.record_decision("dismiss", by=by, segment=index, proposal=seg.proposal)
    seg.proposal = None
    seg.split = None
    session.save()
