"""The word question in the app ("Segment 1: did you say "Rasp"?"), driven by Textual's Pilot:
the question on the now line and in the conversation, the asked word marked in the table,
the answers by key and typed; and its snapshot at 80x24.

The session holds the words stage 1 heard on shelf.webm (test_dialogue_unsure.DEMO_WORDS);
the reply parser and the task recognizer are the real ones.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from dialogue_support import RealRecognitionExecutor, make_video
from test_dialogue_unsure import DEMO_WORDS, heard_session
from textual.widgets import DataTable

from ites_agent.tui.app import ItesApp
from ites_agent.tui.widgets.segment_table import ASKED_STYLE, UNSURE_STYLE


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    return make_video(tmp_path_factory.mktemp("video") / "shelf.avi", n_frames=240)


def make_app(root: Path, video: Path) -> ItesApp:
    session = heard_session(root / "shelf", DEMO_WORDS["shelf"], video=video)
    return ItesApp(session=session, output=root / "out" / "taskmodel.json",
                   start_view="review", executor=RealRecognitionExecutor(session),
                   cursor_blink=False, warm=False)


async def settle(pilot) -> None:
    await pilot.app.workers.wait_for_complete()
    await pilot.pause()


def marks(table: DataTable, n: int) -> list[tuple[str, str]]:
    """The marked words of segment `n`'s transcript cell, with their style."""
    cell = table.get_row(str(n))[2]
    return [(cell.plain[s.start:s.end], str(s.style)) for s in cell.spans]


async def test_the_word_question_is_shown_marked_and_answered_by_keys(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        question = 'Segment 1: did you say "Rasp" in "Rasp the juice"?'
        assert app.now_text().startswith(question)
        table = app.screen.query_one("#segments", DataTable)
        assert table.selected_segment() == 1
        assert marks(table, 1) == [("Rasp", UNSURE_STYLE), ("the", UNSURE_STYLE),
                                   ("Rasp", ASKED_STYLE)]
        said = app.screen.query_one("#said").query_one("#conversation-text").content
        assert question in str(said)
        marked = [(str(said)[s.start:s.end], str(s.style)) for s in said.spans]
        assert ("Rasp", UNSURE_STYLE) in marked and ('"Rasp"', ASKED_STYLE) in marked
        assert "Rasp" in str(table.render_line(table.header_height))  # row 1 is painted

        await pilot.press("n")
        assert app.manager.question.kind == "word_which"
        assert app.now_text().startswith('What did you say instead of "Rasp" in segment 1?')
        assert ("Rasp", ASKED_STYLE) in marks(table, 1)

        await pilot.press("a", *"grasp", "enter")
        await settle(pilot)
        seg = app.session.segment(1)
        assert seg.transcript == "Grasp the juice." and seg.task == "GRASP"
        row = table.get_row("1")
        assert row[2].plain == "Grasp the juice." and marks(table, 1) == []
        assert row[3].plain == "GRASP"
        assert "Segment 1 now says" in str(
            app.screen.query_one("#said").query_one("#conversation-text").content)
        assert app.manager.question.kind not in ("word", "word_which")


async def test_yes_keeps_the_word_underlined_and_asks_on(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("y")
        await settle(pilot)
        table = app.screen.query_one("#segments", DataTable)
        assert app.session.segment(1).transcript == "Rasp the juice."
        assert marks(table, 1) == [("Rasp", UNSURE_STYLE), ("the", UNSURE_STYLE)]
        assert app.manager.question.kind not in ("word", "word_which")
        assert not app.now_text().startswith('Segment 1: did you say "Rasp"')


@pytest.mark.parametrize("size", [(80, 24)])
def test_snapshot_word_question(snap_compare, video, size):
    """The question on top, "Rasp" marked in row 1 and in the conversation (the session in a
    fixed folder, so the title is the same on every run)."""
    import shutil
    import tempfile

    root = Path(tempfile.gettempdir()) / "ites-snapshot-word"
    shutil.rmtree(root, ignore_errors=True)

    async def ready(pilot):
        await settle(pilot)

    assert snap_compare(make_app(root, video), terminal_size=size, run_before=ready)


async def test_a_manager_error_shows_its_own_message_and_a_save_error_says_not_saved(
        tmp_path, video, monkeypatch):
    """A reply parser whose model is missing is no save error: the now line names the model
    file, not "not saved"; a session file that cannot be written says "not saved"."""
    from ites_agent.errors import ModelFileError, StorageError

    def broken_parser(text, **kw):
        raise ModelFileError("models/intents/intents.npz: reply-intent model not found; "
                             "run `ites train --intents` to rebuild it")

    session = heard_session(tmp_path / "shelf", DEMO_WORDS["shelf"], video=video)
    app = ItesApp(session=session, start_view="review", parse=broken_parser,
                  executor=RealRecognitionExecutor(session), cursor_blink=False, warm=False)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("a", *"grasp", "enter")
        await pilot.pause()
        assert app.status.startswith("models/intents/intents.npz: reply-intent model not")
        assert "not saved" not in app.status
        assert app.session.segment(1).transcript == "Rasp the juice."

        def full(*args, **kw):
            raise StorageError(f"{session.root}/session.json: cannot be written (No space "
                               "left on device); what was saved before is kept")

        monkeypatch.setattr(type(session), "save", full)
        await pilot.press("y")
        await pilot.pause()
        assert app.status.startswith(f"not saved: {session.root}/session.json")
        monkeypatch.undo()
        await pilot.press("y")  # saved again: the note is gone
        await settle(pilot)
        assert not app.status
