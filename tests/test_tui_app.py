"""The Textual app driven by Textual's Pilot: each screen, each key command, the modals, and
snapshots of the screens at 80x24 and 120x40 (cursor blink off, so the pictures are stable).

The sessions are small ones built in code over a tiny generated video (so the frame preview has
real frames to draw); the task recognizer and the reply parser are the real ones.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from dialogue_support import RealRecognitionExecutor, make_session, make_video
from textual.widgets import DataTable, Input, OptionList

from ites_agent.taskmodel import read
from ites_agent.tui.app import ItesApp
from ites_agent.tui.screens.confirm_modal import ConfirmModal
from ites_agent.tui.screens.help_screen import HelpScreen
from ites_agent.tui.screens.review_screen import ReviewScreen
from ites_agent.tui.screens.task_picker_modal import TaskPickerModal
from ites_agent.tui.screens.task_screen import TaskScreen
from ites_agent.tui.screens.teach_screen import TeachScreen
from ites_agent.tui.widgets.frame_preview import FramePreview, fit, half_block_lines


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    return make_video(tmp_path_factory.mktemp("video") / "demo.avi", n_frames=210)


def make_app(root: Path, video: Path, view: str = "review") -> ItesApp:
    session = make_session(root / "session", video=video)
    return ItesApp(session=session, output=root / "out" / "taskmodel.json", start_view=view,
                   executor=RealRecognitionExecutor(session), cursor_blink=False, warm=False)


async def settle(pilot) -> None:
    await pilot.app.workers.wait_for_complete()
    await pilot.pause()


def state_of(app: ItesApp, n: int) -> str:
    return app.session.segment(n).state


async def test_review_screen_shows_segments_question_and_preview(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        assert isinstance(app.screen, ReviewScreen)
        table = app.screen.query_one("#segments", DataTable)
        assert table.row_count == 7
        assert "Segment 1: no instruction was spoken" in app.now_text()
        assert table.get_row_at(1)[2].plain == "Grasp the spam."
        preview = app.screen.query_one(FramePreview)
        assert [caption for caption, _ in preview._images] == ["1: first, frame 0",
                                                            "1: last, frame 29"]
        assert all(img is not None for _, img in preview._images)


async def test_yes_no_and_undo_keys(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("y")
        assert state_of(app, 1) == "ignored"
        assert app.manager.question.kind == "merge"
        await pilot.press("n")
        assert app.session.segment(3).proposal is None and state_of(app, 4) == "kept"
        await pilot.press("u")
        assert app.session.segment(3).proposal == "merge_next"
        await pilot.press("u")
        assert state_of(app, 1) == "kept"


async def test_segment_keys_act_on_the_highlighted_row(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        table = app.screen.query_one("#segments", DataTable)
        table.move_cursor(row=1)
        await pilot.press("i")
        assert state_of(app, 2) == "ignored"
        table.move_cursor(row=1)
        await pilot.press("k")
        assert state_of(app, 2) == "kept"
        table.move_cursor(row=4)
        await pilot.press("m")
        assert state_of(app, 6) == "merged" and app.session.segment(6).merged_into == 5
        table.move_cursor(row=5)
        await pilot.press("u", "h")
        assert state_of(app, 6) == "kept"
        assert app.manager.turns[-2].text.startswith("You can say yes or no")
        assert isinstance(app.screen, HelpScreen)  # shown, not only said
        await pilot.press("escape")
        assert isinstance(app.screen, ReviewScreen)
        table.move_cursor(row=3)
        await pilot.press("p")
        assert state_of(app, 4) == "merged" and app.session.segment(4).merged_into == 3
        table.move_cursor(row=1)
        await pilot.press("r")
        assert "can't watch segment 2 again" in app.manager.turns[-2].text


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
async def test_inline_transcript_edit(tmp_path, video, size):
    app = make_app(tmp_path, video)
    async with app.run_test(size=size) as pilot:
        await settle(pilot)
        table = app.screen.query_one("#segments", DataTable)
        table.move_cursor(row=4)
        await pilot.press("e")
        await pilot.pause()
        edit = app.screen.query_one("#edit", Input)
        assert app.focused is edit and edit.value == "Place the spam."
        # the edit line lies over the row's transcript cell, not somewhere else on the screen
        header = table.header_height
        row_y = table.content_region.y + header + 4 - table.scroll_offset.y
        assert edit.region.y == row_y
        cells = [c.get_render_width(table) for c in table.ordered_columns]
        assert edit.region.x == table.content_region.x + cells[0] + cells[1]
        assert edit.region.width == cells[2]
        edit.value = ""
        await pilot.press(*"put down the spam", "enter")
        assert app.session.segment(5).transcript == "Put down the spam."
        assert app.session.segment(5).corrected
        await pilot.press("e", "escape")
        assert app.session.segment(5).transcript == "Put down the spam."
        assert not app.screen.query_one("#edit").display


async def test_an_answer_repaints_only_the_rows_it_changed(tmp_path, video):
    """Answering "no" to segment 1 changes its row (and moves the cursor to segment 3): the
    other rows' cells are not rendered again, and the table shows the new state."""
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        table = app.screen.query_one("#segments", DataTable)
        before = set(table._cell_render_cache.keys())
        await pilot.press("n")
        await pilot.pause()
        assert app.manager.question.segment == 3
        rendered = {key[0].value for key in set(table._cell_render_cache.keys()) - before}
        assert rendered and rendered <= {"1", "3"}, rendered
        assert table.get_row("1")[4].plain == "kept"
        assert "kept" in str(app.screen.query_one("#segments").render_line(1))


async def test_task_picker(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        app.screen.query_one("#segments", DataTable).move_cursor(row=1)
        await pilot.press("t")
        assert isinstance(app.screen, TaskPickerModal)
        picker = app.screen.query_one(OptionList)
        labels = [picker.get_option_at_index(i).id for i in range(picker.option_count)]
        picker.highlighted = labels.index("STG6")
        await pilot.press("enter")
        assert isinstance(app.screen, ReviewScreen)
        assert app.session.segment(2).task == "STG6" and app.session.segment(2).task_from_user
        await pilot.press("t", "escape")
        assert isinstance(app.screen, ReviewScreen)


async def test_typed_answers_and_numbered_commands(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("a", *"ignore segment 2", "enter")
        assert state_of(app, 2) == "ignored"
        assert app.focused is app.screen.query_one("#segments")
        await pilot.press("a", *"merge 5 and 6", "enter")
        assert app.session.segment(6).merged_into == 5


async def test_save_confirms_runs_stage_2_and_shows_the_task_screen(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        for _ in range(3):
            await pilot.press("y")
        await settle(pilot)
        assert app.manager.question.kind == "save"
        await pilot.press("s")
        assert isinstance(app.screen, ConfirmModal)
        await pilot.press("n")
        assert isinstance(app.screen, ReviewScreen) and app.manager.job is None
        await pilot.press("s", "y")
        await settle(pilot)
        assert isinstance(app.screen, TaskScreen)
        model = read(tmp_path / "out" / "taskmodel.json")
        assert [t.task for t in model.tasks] == ["GRASP", "PTG11", "PTG13", "RELEASE"]
        tasks = app.screen.query_one("#tasks", DataTable)
        assert tasks.row_count == 4
        params = app.screen.query_one("#params", DataTable)
        names = [params.get_row_at(i)[0] for i in range(params.row_count)]
        assert "approach_direction" in names  # GRASP's own parameter, first task selected


async def test_screen_switching_keys_and_teach_screen(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("ctrl+t")
        assert isinstance(app.screen, TaskScreen)
        await pilot.press("ctrl+o")
        assert isinstance(app.screen, TeachScreen)
        steps = app.screen.query_one("#steps", DataTable)
        assert steps.row_count == 7
        log = app.screen.query_one("#log")
        assert log.shown == len(app.manager.turns)
        reply = app.screen.query_one("#reply", Input)
        assert app.focused is reply
        await pilot.press(*"yes", "enter")
        assert state_of(app, 1) == "ignored"
        await pilot.press("ctrl+r")
        assert isinstance(app.screen, ReviewScreen)


async def test_a_video_without_audio_is_a_one_line_error_on_the_teach_screen(tmp_path, video):
    app = ItesApp(video=video, start_view="teach", cursor_blink=False, warm=False)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        assert isinstance(app.screen, TeachScreen)
        assert app.session is None
        assert "demo.avi: has no audio track" in app.now_text()


def test_half_blocks_draw_two_pixel_rows_per_line():
    import numpy as np

    image = np.zeros((4, 3, 3), np.uint8)
    image[0] = (255, 0, 0)
    image[1] = (0, 0, 255)
    lines = half_block_lines(image)
    assert len(lines) == 2 and len(lines[0]) == 3
    assert lines[0][0].text == "\u2580"
    assert lines[0][0].style.color.triplet == (255, 0, 0)
    assert lines[0][0].style.bgcolor.triplet == (0, 0, 255)
    assert fit(np.zeros((90, 160, 3), np.uint8), 20, 6).shape[:2] == (10, 20)


# -- snapshots --------------------------------------------------------------------------------


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
def test_snapshot_review(snap_compare, tmp_path, video, size):
    async def ready(pilot):
        await settle(pilot)

    assert snap_compare(make_app(tmp_path, video), terminal_size=size, run_before=ready)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
def test_snapshot_teach(snap_compare, tmp_path, video, size):
    async def ready(pilot):
        await settle(pilot)
        await pilot.press("y")
        await pilot.press("ctrl+o")
        await settle(pilot)

    assert snap_compare(make_app(tmp_path, video), terminal_size=size, run_before=ready)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
def test_snapshot_tasks(snap_compare, video, size):
    """The task screen names the task model's full path: the session lives in a fixed folder
    (not pytest's numbered one), so the picture is the same on every run."""
    import shutil
    import tempfile

    root = Path(tempfile.gettempdir()) / f"ites-snapshot-tasks-{size[0]}"
    shutil.rmtree(root, ignore_errors=True)

    async def ready(pilot):
        await settle(pilot)
        for _ in range(3):
            await pilot.press("y")
            await settle(pilot)
        await pilot.press("y")
        await settle(pilot)

    assert snap_compare(make_app(root, video), terminal_size=size, run_before=ready)


@pytest.mark.parametrize("size", [(80, 24)])
def test_snapshot_modals(snap_compare, tmp_path, video, size):
    async def ready(pilot):
        await settle(pilot)
        await pilot.press("t")
        await pilot.pause()

    assert snap_compare(make_app(tmp_path, video), terminal_size=size, run_before=ready)


async def test_push_to_talk_without_a_microphone_says_so(tmp_path, video):
    app = make_app(tmp_path, video)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        question = app.manager.question
        await pilot.press("ctrl+g")
        await settle(pilot)
        assert app.manager.question == question  # nothing was heard, nothing changed
        assert any("microphone" in n.message for n in app._notifications)
        assert app.now_text() == question.text


async def test_live_teaching_events_reach_the_teach_screen(tmp_path, video):
    from ites_agent.dialogue.events import HandStopped, SegmentTranscribed
    from ites_agent.tui.app import MotionSample

    heard: list[str] = []
    session = make_session(tmp_path / "session", video=video)
    app = ItesApp(session=session, start_view="teach", cursor_blink=False, warm=False,
                  live=True, on_instruction=lambda text, conf: heard.append(text),
                  executor=RealRecognitionExecutor(session))
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        assert isinstance(app.screen, TeachScreen)
        assert "Tell me the first step" in app.now_text()
        await pilot.press(*"grasp the spam", "enter")
        assert heard == ["grasp the spam"]
        for value in (3.0, 2.5, 0.2):
            app.post_message(MotionSample(value))
        await pilot.pause()
        assert app.screen.query_one("#meter-label").content == "motion: still"
        app.dispatch(HandStopped(t_s=3.0))
        assert app.manager.question.kind == "instruction"
        app.dispatch(SegmentTranscribed(2, "Pick up the spam."))
        await pilot.pause()
        assert 'Step 2: "Pick up the spam."' in [t.text for t in app.manager.turns]
        await pilot.press(*"that's all", "enter")
        await settle(pilot)
        assert isinstance(app.screen, ReviewScreen)


@pytest.mark.parametrize("size", [(80, 24)])
def test_snapshot_help(snap_compare, tmp_path, video, size):
    """h shows the help over the review: what to say, how to answer, the screen's keys."""

    async def ready(pilot):
        await settle(pilot)
        await pilot.press("h")
        await settle(pilot)
        assert isinstance(pilot.app.screen, HelpScreen)

    assert snap_compare(make_app(tmp_path, video), terminal_size=size, run_before=ready)


@pytest.mark.parametrize("size", [(80, 24)])
def test_snapshot_conversation(snap_compare, tmp_path, video, size):
    """After an edit the agent's answer ("Segment 2 is left out.") stays readable in the
    conversation beside the preview while the next question is on top."""

    async def ready(pilot):
        await settle(pilot)
        await pilot.press("y")
        table = pilot.app.screen.query_one("#segments", DataTable)
        table.move_cursor(row=1)
        await pilot.press("i")
        await settle(pilot)
        said = pilot.app.screen.query_one("#said")
        assert "Segment 2 is left out." in str(said.query_one("#conversation-text").content)

    assert snap_compare(make_app(tmp_path, video), terminal_size=size, run_before=ready)
