"""The screen tells the truth: a scripted sequence of keys and replies on the review screen,
and after each event every table cell (as stored and as painted), the frame preview and the
"now" line are checked against what the session and the dialogue hold.

The expected values are worked out here from the session's records and the manager's open
question, not through the app's own view code, so a row, a preview or a question line that
stays behind (the defects of issue 20) fails the check of the event that left it behind.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from dialogue_support import RealRecognitionExecutor, make_session, make_video
from textual.widgets import OptionList

from ites_agent.session import SegmentRecord
from ites_agent.tui.app import ItesApp
from ites_agent.tui.screens.help_screen import HelpScreen
from ites_agent.tui.screens.review_screen import ReviewScreen
from ites_agent.tui.screens.task_picker_modal import TaskPickerModal
from ites_agent.tui.widgets.frame_preview import FramePreview
from ites_agent.tui.widgets.now_line import NowLine
from ites_agent.tui.widgets.segment_table import SegmentTable

PROPOSAL = {"ignore": "ignore?", "merge_next": "merge?", "merge_previous": "merge?",
            "split": "split?"}


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    return make_video(tmp_path_factory.mktemp("video") / "demo.avi", n_frames=210)


def expected_cells(seg: SegmentRecord) -> list[str]:
    """What the row of `seg` must say, from the record itself."""
    if seg.state == "merged":
        state = f"→{seg.merged_into}"
    elif seg.state == "kept" and seg.proposal:
        state = PROPOSAL[seg.proposal]
    else:
        state = seg.state
    task = seg.task or ("?" if seg.state == "kept" else "")
    if seg.task_from_user:
        task += "*"
    text = " ".join((seg.transcript or "").split()) or "(no speech)"
    return [str(seg.index), f"{seg.start_s:5.1f}-{seg.end_s:5.1f}", text, task, state]


def painted(widget, y: int) -> str:
    """The text of line `y` as the widget paints it now."""
    return widget.render_line(y).text


async def check_screen(app: ItesApp, pilot) -> None:
    """Every cell, the preview and the now line equal the session and the dialogue."""
    await app.workers.wait_for_complete()
    await pilot.pause()
    screen = next(s for s in app.screen_stack if isinstance(s, ReviewScreen))
    table = screen.query_one(SegmentTable)
    segments = app.session.state.segments
    assert [k.value for k in table.rows] == [str(s.index) for s in segments]
    for row, seg in enumerate(segments):
        cells = expected_cells(seg)
        assert [c.plain for c in table.get_row(str(seg.index))] == cells, seg.index
        line = painted(table, table.header_height + row - table.scroll_offset.y)
        for cell in (cells[0], cells[3], cells[4]):  # short cells are painted whole
            assert cell in line, (seg.index, cell, line)
    # the preview: the highlighted row's first and last frames
    n = table.selected_segment()
    seg = app.session.segment(n)
    preview = screen.query_one(FramePreview)
    assert [c for c, _ in preview._images] == [f"{n}: first, frame {seg.start_frame}",
                                               f"{n}: last, frame {seg.end_frame}"]
    assert preview._images[0][1] is app.thumbnail(seg.start_frame) is not None
    assert preview._images[1][1] is app.thumbnail(seg.end_frame) is not None
    assert f"{n}: first, frame {seg.start_frame}" in "".join(
        painted(preview, y) for y in range(preview.size.height))
    # the now line: the open question (question first if it must be cut), painted line by line
    now = screen.query_one(NowLine)
    q = app.manager.question
    expected = q.text if q is not None else app.manager.turns[-1].text
    shown = " ".join(now.shown)
    if shown.endswith("…"):
        asking = [s for s in expected.split("? ") if s][0].split(". ")[-1]
        assert shown.startswith(asking.split(":")[0]), (shown, expected)
    else:
        assert " ".join(shown.split()) == " ".join(expected.split())
    assert [painted(now, y).strip() for y in range(len(now.shown))] == now.shown
    assert painted(now, len(now.shown)).strip() == ""  # no line left of an older text
    if q is not None:
        assert "?" in shown  # the question itself is on screen
    # the conversation panel holds the agent's last answer
    said = screen.query_one("#said")
    assert said.shown == len(app.manager.turns)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
async def test_every_cell_preview_and_now_line_follow_the_session(tmp_path, video, size):
    session = make_session(tmp_path / "session", video=video)
    app = ItesApp(session=session, output=tmp_path / "out.json", start_view="review",
                  executor=RealRecognitionExecutor(session), cursor_blink=False, warm=False)
    async with app.run_test(size=size) as pilot:
        await check_screen(app, pilot)
        table = app.screen.query_one(SegmentTable)

        async def key(*keys: str) -> None:
            await pilot.press(*keys)
            await check_screen(app, pilot)

        await key("y")  # ignore 1 -> the merge question about 3 and 4
        assert app.manager.question.kind == "merge"
        await key("down")  # the preview follows the cursor
        await key("down")
        await key("n")  # keep 3 as it is -> segment 7
        await key("y")  # ignore 7 -> tasks recognized, a question about a task
        assert app.session.segment(2).task == "GRASP"
        assert app.manager.question.kind == "task_none"  # "spam." sounds like talk
        await key("y")
        assert app.manager.question.kind == "save"
        table.move_cursor(row=1)
        await key("i")  # leave out the grasp: a sequence warning follows
        assert app.manager.question.kind == "warning", app.manager.question
        table.move_cursor(row=2)
        await key("t")  # under the warning: the task of segment 3 from the picker
        assert isinstance(app.screen, TaskPickerModal)
        picker = app.screen.query_one(OptionList)
        ids = [picker.get_option_at_index(i).id for i in range(picker.option_count)]
        picker.highlighted = ids.index("PTG12")
        await key("enter")
        assert app.session.segment(3).task == "PTG12" and app.session.segment(3).task_from_user
        table.move_cursor(row=3)
        await key("p")  # merge 4 into 3 under the warning
        assert app.session.segment(4).state == "merged"
        table.move_cursor(row=4)
        await key("e")  # a transcript edit: the task is recognized again, never "?"
        edit = app.screen.query_one("#edit")
        edit.value = ""
        await key(*"put down the spam", "enter")
        assert app.session.segment(5).transcript == "Put down the spam."
        assert app.session.segment(5).task not in (None, "UNKNOWN")
        while app.manager.question.kind != "warning":
            await key("y")
        await key("n")  # "no" at a warning: what to change, not the same warning
        assert app.manager.question.kind == "what_change"
        await key("u")
        assert app.manager.question.kind == "warning"
        await key("h")
        assert isinstance(app.screen, HelpScreen)
        await key("escape")
        assert isinstance(app.screen, ReviewScreen)
        await key("a", *"keep segment 2", "enter")
        assert app.session.segment(2).state == "kept"


# -- the pieces the screens show, one by one ----------------------------------------------------


def test_a_long_question_is_shown_question_first_and_cut_with_an_ellipsis():
    from ites_agent.tui.view import question_first
    from ites_agent.tui.widgets.now_line import fit_lines

    q = ("That makes 6 steps: 1, Move your hand here, bringing; 2, Grasp the juice, grasping; "
         "3, Pick up the juice, picking; 4, Bring the juice, bringing; 5, Release the juice, "
         "releasing; 6, We'll be at hand here, bringing. Shall I write the task model?")
    assert question_first(q).startswith("Shall I write the task model? That makes 6 steps")
    lines = fit_lines(q, 78, asking=True)
    assert len(lines) == 3 and lines[0].startswith("Shall I write the task model?")
    assert lines[-1].endswith("…") and all(len(line) <= 78 for line in lines)
    short = 'Segments 3 and 4 sound like one step: "Pick up the spam." Shall I join them?'
    assert fit_lines(short, 78, asking=True) == [short]  # as said when it fits
    which = ("Which task is segment 8 then? For example grasping, picking up, bringing or "
             "placing. Say yes to leave it as it is.")
    assert question_first(which) == which


async def test_a_new_text_of_the_same_line_count_replaces_every_line(tmp_path, video):
    session = make_session(tmp_path / "session", video=video)
    app = ItesApp(session=session, start_view="review", cursor_blink=False, warm=False,
                  executor=RealRecognitionExecutor(session))
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        now = app.screen.query_one(NowLine)
        first = ("Which task is segment 8 then? For example grasping, picking up, bringing or "
                 "placing. Say yes to leave it as it is.")
        second = ("Segment 3, \"Pick up the spam\", sounds like picking, but I am not sure. Is "
                  "that right? Say no to pick another.")
        for text in (first, second):
            now.show(text, asking=True)
            await pilot.pause()
            painted_lines = [now.render_line(y).text.strip() for y in range(len(now.shown))]
            assert len(now.shown) == 2 and painted_lines == now.shown
            assert " ".join(painted_lines) == text


def test_paths_keep_their_leading_slash_and_fit():
    from ites_agent.tui.formatting import short_path

    assert short_path("/tmp/out.json") == "/tmp/out.json"
    long = "/root/.local/share/ites/sessions/throw-20261217-084041/taskmodel.json"
    assert short_path(long) == "…/sessions/throw-20261217-084041/taskmodel.json"
    assert short_path("rel/a.json") == "rel/a.json"


def test_a_copied_session_names_its_own_task_model(tmp_path):
    import shutil

    from ites_agent.session import Session
    from ites_agent.tui.view import taskmodel_path

    original = make_session(tmp_path / "original")
    (original.root / "taskmodel.json").write_text("{}")
    original.state.taskmodel_file = str((original.root / "taskmodel.json").resolve())
    original.save()
    shutil.copytree(original.root, tmp_path / "copy")
    copy = Session.open(tmp_path / "copy")
    assert taskmodel_path(copy) == (tmp_path / "copy").resolve() / "taskmodel.json"
    assert taskmodel_path(Session.open(original.root)) == original.root.resolve() / "taskmodel.json"
    elsewhere = tmp_path / "models" / "m.json"  # an -o outside any session is that file
    copy.state.taskmodel_file = str(elsewhere)
    assert taskmodel_path(copy) == elsewhere


def test_the_title_names_a_video_from_elsewhere_but_not_the_sessions_own_recording(tmp_path):
    from types import SimpleNamespace

    from ites_agent.capture.recorder import RECORDING_DIR, VIDEO_FILE
    from ites_agent.tui.view import title_line

    outside = make_session(tmp_path / "a", video=tmp_path / "demo.webm")
    assert title_line(SimpleNamespace(session=outside)) == (
        f"ITES · demo.webm · session a · {len(outside.state.segments)} segments, "
        f"{len(outside.kept_segments())} kept")
    live = make_session(tmp_path / "live")  # before the recording starts it has no video
    assert title_line(SimpleNamespace(session=live)).startswith("ITES · session live · ")
    live.state.inputs.video = str(live.root / RECORDING_DIR / VIDEO_FILE)
    assert title_line(SimpleNamespace(session=live)).startswith("ITES · session live · ")


def test_parameter_values_read_as_words():
    from ites_agent.tui.screens.task_screen import value_text

    laban = {"left_upper": None, "left_lower": None, "right_upper": "forward-low",
             "right_lower": "right-forward-middle"}
    assert value_text(laban) == ("left upper -, left lower -, right upper forward-low, "
                                 "right lower right-forward-middle")
    assert value_text(None) == "-" and value_text(0.123456) == "0.123"
    assert value_text([[0.0, 1.0, 2.0]] * 4) == "4 points"


def test_native_log_lines_go_to_the_file_while_the_block_runs(tmp_path):
    """What C++ code writes to fd 2 lands in the log; Python's stderr still reaches the
    terminal (here: the original fd 2, a file standing in for it)."""
    import os
    import subprocess
    import sys

    code = (
        "import os, sys\n"
        "from ites_agent.native_logs import native_logs_to\n"
        f"with native_logs_to({str(tmp_path / 'native.log')!r}):\n"
        "    os.write(2, b'W0000 00:00:1.0 1 x.cc:1] noise\\n')\n"
        "    sys.__stderr__.write('drawn on the terminal\\n'); sys.__stderr__.flush()\n"
        "os.write(2, b'after the block\\n')\n"
    )
    with open(tmp_path / "terminal", "w") as terminal:
        subprocess.run([sys.executable, "-c", code], stderr=terminal, check=True, timeout=60,
                       env={**os.environ, "PYTHONPATH": str(Path(__file__).parent.parent)})
    assert (tmp_path / "native.log").read_text() == "W0000 00:00:1.0 1 x.cc:1] noise\n"
    assert (tmp_path / "terminal").read_text() == "drawn on the terminal\nafter the block\n"


async def test_the_footer_shows_the_keys_of_the_screen_in_front(tmp_path, video):
    from ites_agent.tui.widgets.key_bar import KeyBar

    session = make_session(tmp_path / "session", video=video)
    app = ItesApp(session=session, start_view="review", cursor_blink=False, warm=False,
                  executor=RealRecognitionExecutor(session))
    async with app.run_test(size=(80, 24)) as pilot:
        await app.workers.wait_for_complete()
        await pilot.pause()
        for key, has, lacks in (("ctrl+o", "^r", "y"), ("ctrl+r", "y", None),
                                ("ctrl+t", "s", "y"), ("escape", "y", None)):
            await pilot.press(key)
            await pilot.pause()
            await pilot.resize_terminal(100, 30)
            await pilot.pause()
            bar = app.screen.query_one(KeyBar)
            shown = [k for k, _ in bar._shown]
            assert has in shown and (lacks is None or lacks not in shown), (key, shown)
            footer = " ".join(bar.render_line(y).text for y in range(bar.size.height))
            assert all(f"{k} {d}" in footer for k, d in bar._shown), (key, footer)
            await pilot.resize_terminal(80, 24)


async def test_words_heard_with_a_low_probability_are_marked_until_corrected(tmp_path, video):
    """Issue 19 on the app side: the recognizer's unsure words (kept by stage 1 in the session)
    are underlined in the transcript cell; a corrected transcript has none to mark."""
    from ites_agent.tui.widgets.segment_table import UNSURE_STYLE

    session = make_session(tmp_path / "session", video=video)
    session.state.extra["heard_words"] = {"2": {"text": "Grasp the spam.", "words": [
        {"text": "Grasp", "start": 1.0, "end": 1.2, "probability": 0.9, "low": False},
        {"text": "the", "start": 1.2, "end": 1.3, "probability": 0.9, "low": False},
        {"text": "spam.", "start": 1.3, "end": 1.6, "probability": 0.3, "low": True}]}}
    session.save()
    app = ItesApp(session=session, start_view="review", cursor_blink=False, warm=False,
                  executor=RealRecognitionExecutor(session))
    async with app.run_test(size=(80, 24)) as pilot:
        await app.workers.wait_for_complete()
        await pilot.pause()
        table = app.screen.query_one(SegmentTable)
        cell = table.get_row("2")[2]
        assert [(cell.plain[s.start:s.end], str(s.style)) for s in cell.spans] == [
            ("spam.", UNSURE_STYLE)]
        line = table.render_line(table.header_height + 1)
        marked = "".join(seg.text for seg in line if seg.style and seg.style.underline)
        assert marked == "spam."
        table.move_cursor(row=1)
        await pilot.press("e")
        app.screen.query_one("#edit").value = ""
        await pilot.press(*"grasp the ham", "enter")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert table.get_row("2")[2].spans == []
