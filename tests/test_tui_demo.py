"""The app on a real demonstration: stage 1 in a worker from the teaching screen, then the
review with the real frames, and stage 2 with the real daemons behind the save key."""

from __future__ import annotations

import pytest
from dialogue_support import shared_demos, trim_recording
from textual.widgets import DataTable

from ites_agent import taskmodel
from ites_agent.tui.app import ItesApp
from ites_agent.tui.screens.review_screen import ReviewScreen
from ites_agent.tui.screens.task_screen import TaskScreen
from ites_agent.tui.screens.teach_screen import TeachScreen
from ites_agent.tui.widgets.frame_preview import FramePreview
from ites_agent.tui.widgets.motion_meter import MotionMeter

pytestmark = [pytest.mark.demos, pytest.mark.slow]


@pytest.fixture(scope="session")
def demos(demos_dir, tmp_path_factory):
    return shared_demos(demos_dir, tmp_path_factory)


async def test_teach_screen_runs_stage_1_then_opens_the_review(demos_dir, tmp_path):
    clip = trim_recording(demos_dir / "throw.webm", tmp_path / "throw-10s.webm", 10.0)
    app = ItesApp(video=clip, session_dir=tmp_path / "session", cursor_blink=False)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause(0.5)
        assert isinstance(app.screen, TeachScreen)
        for _ in range(600):  # stage 1 of a 10 s recording: seconds
            if isinstance(app.screen, ReviewScreen):
                break
            await pilot.pause(0.2)
        assert isinstance(app.screen, ReviewScreen), app.now_text()
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert app.session.reached("transcribed")
        assert app.screen.query_one("#segments", DataTable).row_count == len(
            app.session.state.segments)
        preview = app.screen.query_one(FramePreview)
        assert all(image is not None for _, image in preview._images)
        await pilot.press("ctrl+o")
        meter = app.screen.query_one(MotionMeter)
        assert len(meter.values) > 10  # the recorded motion signal is drawn
        assert app.screen.query_one("#log").shown == len(app.manager.turns)


async def test_review_and_save_with_the_real_pipeline(demos, tmp_path):
    session = demos.copy("place", tmp_path / "session")
    out = tmp_path / "place.json"
    app = ItesApp(session=session, output=out, start_view="review", cursor_blink=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await app.workers.wait_for_complete()
        await pilot.pause()
        await pilot.press("s")
        await pilot.press("y")
        for _ in range(600):
            if isinstance(app.screen, TaskScreen) and app.manager.job is None:
                break
            await pilot.pause(0.2)
        assert isinstance(app.screen, TaskScreen)
        assert out.read_text() == demos.get("place").encoded.read_text()
        model = taskmodel.read(out)
        params = app.screen.query_one("#params", DataTable)
        for _ in range(50):  # the task screen fills its tables after it is shown
            if params.row_count:
                break
            await pilot.pause(0.1)
        rows = [params.get_row_at(i) for i in range(params.row_count)]
        assert [r[0] for r in rows] == list(model.tasks[0].parameters)
        filled = [r for r in rows if str(r[1]) != "empty"]
        assert filled, "some parameter of the first task is filled"


async def test_live_teaching_from_a_recording_played_as_the_camera(demos_dir, tmp_path):
    from ites_agent.capture import make_source
    from ites_agent.session import Session

    clip = trim_recording(demos_dir / "throw.webm", tmp_path / "throw-10s.webm", 10.0)
    session = Session.create(tmp_path / "live")
    app = ItesApp(session=session, live_source=make_source(str(clip)), cursor_blink=False,
                  output=tmp_path / "live.json")
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause(0.5)
        assert isinstance(app.screen, TeachScreen)
        for _ in range(3000):  # a 10 s replay, every instruction heard: minutes when loaded
            if isinstance(app.screen, ReviewScreen) and app._teaching is None:
                break
            await pilot.pause(0.2)
        assert isinstance(app.screen, ReviewScreen), app.now_text()
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert len(app.session.state.segments) >= 2
        said = [t.text for t in app.manager.turns if t.speaker == "agent"]
        assert any("Pause your hand" in t for t in said)  # the live protocol was explained
        assert any(t.startswith("Got it") for t in said)  # each instruction said back
        assert app.manager.question is not None  # the review asks its first question
        first = app.session.state.segments[0]  # the live segments' frames are in the preview
        assert app.thumbnail(first.start_frame) is not None
        assert app.thumbnail(first.end_frame) is not None
