"""Segment edits: ignore, merge, correct, set task, accept proposals, each undoable."""

from __future__ import annotations

import pytest

from ites_agent import editing
from ites_agent.errors import SessionError
from ites_agent.session import SegmentRecord, Session


def _session(tmp_path, texts):
    s = Session.create(tmp_path / "s")
    s.state.segments = [
        SegmentRecord(index=i, start_frame=100 * (i - 1), end_frame=100 * i,
                      start_s=(100 * (i - 1)) / 30, end_s=100 * i / 30, transcript=t)
        for i, t in enumerate(texts, start=1)
    ]
    s.save()
    return s


def test_ignore_and_undo(tmp_path):
    s = _session(tmp_path, [None, "Grasp the cup."])
    editing.ignore(s, 1)
    assert [x.index for x in s.kept_segments()] == [2]
    with pytest.raises(SessionError, match="already ignored"):
        editing.ignore(s, 1)
    s.undo()
    assert [x.index for x in s.kept_segments()] == [1, 2]


def test_merge_joins_span_and_text_and_undo_restores(tmp_path):
    s = _session(tmp_path, ["Move your hand here. Grasp", "the juice.", "Pick it up."])
    editing.merge(s, 2, 1)
    a = s.segment(1)
    assert (a.start_frame, a.end_frame) == (0, 200)
    assert a.transcript == "Move your hand here. Grasp the juice."
    assert s.segment(2).state == "merged" and s.segment(2).merged_into == 1
    assert editing.neighbour(s, 1, "next") == 3
    reopened = Session.open(s.root)
    assert reopened.segment(2).state == "merged"
    s.undo()
    assert s.segment(1).end_frame == 100 and s.segment(2).state == "kept"


def test_merge_refuses_non_adjacent(tmp_path):
    s = _session(tmp_path, ["a.", "b.", "c."])
    with pytest.raises(SessionError, match="not adjacent"):
        editing.merge(s, 1, 3)
    editing.ignore(s, 2)
    editing.merge(s, 1, 3)  # adjacent once 2 is ignored
    assert s.segment(1).end_frame == 300


def test_correct_and_set_task(tmp_path):
    s = _session(tmp_path, ["Grass the cup."])
    s.segment(1).task = "NONE"
    editing.correct(s, 1, "grasp the cup")
    seg = s.segment(1)
    assert seg.transcript == "grasp the cup" and seg.corrected and seg.task is None
    editing.set_task(s, 1, "GRASP")
    assert s.segment(1).task_from_user and s.segment(1).task == "GRASP"
    with pytest.raises(SessionError, match="unknown task"):
        editing.set_task(s, 1, "FLY")
    assert [d.kind for d in s.state.decisions] == ["correct", "set_task"]


def test_accept_proposals(tmp_path):
    s = _session(tmp_path, [None, "Grasp the cup.", None, "Place it.", None])
    s.segment(1).proposal = "ignore"
    s.segment(3).proposal = "merge_next"
    s.segment(5).proposal = "ignore"
    done = editing.accept_proposals(s)
    assert done == ["ignored segment 1 (proposed)", "merged segments 3 and 4",
                    "ignored segment 5 (proposed)"]
    assert [x.index for x in s.kept_segments()] == [2, 3]
    assert s.segment(3).transcript == "Place it." and s.segment(3).end_frame == 400
