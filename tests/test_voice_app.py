"""Hands-free review in the app: with voice on, the agent listens after each question without
a key, through the one voice loop; after a silence it asks once more, then waits.

The microphone is a recording fed to the loop as a microphone would be (`voice_source`):
quiet room, then piper saying "yes"; the recognizers and the reply parser are the real ones.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dialogue_support import RealRecognitionExecutor, make_session
from speech_support import quiet_room, spoken

import ites_agent.tui.app
from ites_agent.config import load_settings
from ites_agent.tui.app import ItesApp
from ites_agent.voice.sources import Recording

pytestmark = pytest.mark.slow
#: The app's stylesheet (a subclass would look for it beside the test).
ITES_CSS = str(Path(ites_agent.tui.app.__file__).with_name("ites.tcss"))


async def test_the_app_listens_hands_free_and_asks_again_after_a_silence(tmp_path):
    settings = load_settings()
    settings.tts.engine = "none"  # the agent's words on screen only: no sound card here
    settings.asr.listen_timeout_s = 3.0
    session = make_session(tmp_path / "session")
    microphone = Recording(np.concatenate([quiet_room(1.0), spoken("yes").samples]))
    states: list[str] = []

    class App(ItesApp):
        CSS_PATH = ITES_CSS

        def on_voice_state(self, message) -> None:
            states.append(message.state)
            super().on_voice_state(message)

    app = App(session=session, output=tmp_path / "out.json", settings=settings,
              start_view="review", speak=True, voice_source=microphone,
              executor=RealRecognitionExecutor(session), cursor_blink=False, warm=False,
              load_frames=False)
    async with app.run_test(size=(80, 24)) as pilot:
        for _ in range(600):  # until the loop has heard, moved on, and given up waiting
            await pilot.pause(0.05)
            if app.voice_state == "waiting":
                break
        assert session.segment(1).state == "ignored"  # "yes" to "leave it out?", no key
        heard = [t for t in app.manager.turns if t.speaker == "user"]
        assert heard[0].via == "speech" and heard[0].text.lower().startswith("yes")
        assert app.manager.question.kind == "merge"  # the next question is open...
        assert "listening" in states and "reasking" in states  # ...asked once more
        assert app.voice_state == "waiting"
        assert "ctrl+g" in app.hearing_status
