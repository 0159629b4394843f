"""Session folders: atomic saves, resume, undo, clear errors for what is not a session."""

from __future__ import annotations

import json

import pytest

from ites_agent.errors import SessionError
from ites_agent.session import Inputs, SegmentRecord, Session
from ites_agent.speech.context import HEARD_WORDS, heard_words, unsure_words


def _seg(i: int) -> SegmentRecord:
    return SegmentRecord(index=i, start_frame=i * 10, end_frame=i * 10 + 9,
                         start_s=i / 3, end_s=(i * 10 + 9) / 30)


def test_create_save_and_reopen(tmp_path):
    s = Session.create(tmp_path / "s", Inputs(video="/x/place.webm"))
    s.state.segments = [_seg(1), _seg(2)]
    s.advance("segmented")
    again = Session.open(tmp_path / "s")
    assert again.state.stage == "segmented"
    assert again.state.inputs.video == "/x/place.webm"
    assert [seg.index for seg in again.state.segments] == [1, 2]
    assert again.reached("new") and not again.reached("transcribed")
    log = [json.loads(line) for line in (tmp_path / "s" / "log.jsonl").read_text().splitlines()]
    assert [e["event"] for e in log] == ["session_created", "stage"]


def test_decision_then_undo_restores_segments(tmp_path):
    s = Session.create(tmp_path / "s")
    s.state.segments = [_seg(1), _seg(2)]
    s.save()
    s.record_decision("ignore", segment=1)
    s.segment(1).state = "ignored"
    s.save()
    assert Session.open(tmp_path / "s").segment(1).state == "ignored"
    undone = s.undo()
    assert undone.kind == "ignore"
    reopened = Session.open(tmp_path / "s")
    assert reopened.segment(1).state == "kept" and not reopened.state.decisions
    assert s.undo() is None


def test_not_a_session_and_damaged(tmp_path):
    with pytest.raises(SessionError, match="no such session folder"):
        Session.open(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SessionError, match="not a session folder"):
        Session.open(tmp_path / "empty")
    s = Session.create(tmp_path / "s")
    (s.root / "session.json").write_text('{"schema_version": 1, "stage": "flying"}')
    with pytest.raises(SessionError, match=r"session.json: damaged at stage"):
        Session.open(s.root)
    (s.root / "session.json").write_text('{"schema_ver')
    with pytest.raises(SessionError, match="session.json: damaged, not valid JSON"):
        Session.open(s.root)


def test_create_refuses_existing_session(tmp_path):
    Session.create(tmp_path / "s")
    with pytest.raises(SessionError, match="already holds a session"):
        Session.create(tmp_path / "s")


def test_save_leaves_no_temp_files(tmp_path):
    s = Session.create(tmp_path / "s")
    for _ in range(5):
        s.save()
    assert sorted(p.name for p in s.root.iterdir()) == ["log.jsonl", "session.json"]


def test_azure_key_never_reaches_session_files(tmp_path, monkeypatch):
    secret = "0123456789abcdefSECRETKEY"
    monkeypatch.setenv("AZURE_SPEECH_KEY", secret)
    s = Session.create(tmp_path / "s")
    s.log("azure_failed", reason=f"401 for key {secret}")
    s.record_decision("correct", segment=1, text="x")
    for f in s.root.rglob("*"):
        if f.is_file():
            assert secret not in f.read_text()
    assert "***" in (s.root / "log.jsonl").read_text()


def test_saved_once_writes_one_atomic_save_when_the_block_ends(tmp_path, monkeypatch):
    import threading

    from ites_agent import session as session_module

    s = Session.create(tmp_path / "s")
    s.state.segments = [_seg(1), _seg(2)]
    s.save()
    writes: list[str] = []
    real = session_module.atomic_write_text
    monkeypatch.setattr(session_module, "atomic_write_text",
                        lambda path, text: (writes.append(threading.current_thread().name),
                                            real(path, text))[1])
    with s.saved_once():
        s.record_decision("ignore", segment=1)
        s.segment(1).state = "ignored"
        with s.saved_once():  # nested: still nothing written
            s.save()
        s.save()
        assert writes == [] and Session.open(tmp_path / "s").segment(1).state == "kept"
        # another thread (a pipeline worker) saving meanwhile is not held back
        worker = threading.Thread(target=s.save, name="worker")
        worker.start()
        worker.join()
        assert writes == ["worker"]
    assert len(writes) == 2
    reopened = Session.open(tmp_path / "s")
    assert reopened.segment(1).state == "ignored" and len(reopened.state.decisions) == 1
    with s.saved_once():
        pass  # nothing changed: nothing written
    assert len(writes) == 2


def test_heard_words_survive_a_reopen_and_are_read_by_one_accessor(tmp_path):
    """Stage 1 keeps each segment's words in `extra`; `speech.context.heard_words` reads them
    back after a save and reopen, and `unsure_words` only while the transcript is unchanged."""
    s = Session.create(tmp_path / "s")
    words = [{"text": "grasp", "start": 0.1, "end": 0.4, "probability": 0.95, "low": False},
             {"text": "spam", "start": 0.5, "end": 0.8, "probability": 0.31, "low": True}]
    s.state.extra[HEARD_WORDS] = {"0": {"text": "Grasp the spam.", "words": words},
                                  "notes": {"words": []}}
    s.save()
    extra = Session.open(tmp_path / "s").state.extra
    assert heard_words(extra) == {0: words}
    assert unsure_words(extra, 0, "Grasp the spam.") == ["spam"]
    assert unsure_words(extra, 0, "Grasp the jam.") == []
    assert heard_words({}) == {}
    extra[HEARD_WORDS]["0"]["how"] = "clip"
    assert heard_words(extra, how="context") == {} and heard_words(extra, how="clip") == {0: words}
