"""Live teaching in a real terminal: `ites teach --source replay:FILE` run inside tmux at 80x24,
a real demonstration replayed as the live camera and microphone, the agent's prompts read back
from the screen with `tmux capture-pane`, ctrl+f ending the demonstration for the review.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
from test_tui_terminal import Tmux

from ites_agent.session import Session

pytestmark = [pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed"),
              pytest.mark.demos]

REPO = Path(__file__).resolve().parent.parent


def test_teach_replay_prompts_on_screen_and_hands_over_to_review(demos_dir, tmp_path):
    video = demos_dir / "place.webm"
    term = Tmux(f"{sys.executable} -m ites_agent.cli teach --source replay:{video} --speed 2 "
                "--lossless", 80, 24, REPO, sessions=tmp_path)
    try:
        screen = term.wait_for("first step", timeout=90)  # the opening prompt, as it plays
        assert "Pause your hand" in screen or "step by step" in screen
        # the demonstrator's own voice says step 1 in the opening pause; the agent reads it back
        screen = term.wait_for("Got it", timeout=60)
        assert "Move your hand here" in screen
        # "Grasp the spam." at the stop near 4 s (2 s at twice the speed): prompted, heard
        term.wait_for("Grasp", timeout=60)
        term.send("C-f")  # the end of the demonstration: on to the review
        screen = term.wait_until(lambda screen: "transcript" in screen and "kept" in screen,
                                 "the review table", timeout=120)
        assert "Grasp" in screen  # the steps heard, on the review screen
        term.send("C-q")
        term.wait_for("ITES-EXITED 0", timeout=30)
    finally:
        term.close()
    sessions = [p for p in tmp_path.iterdir() if p.name.startswith("replay-place-")]
    assert len(sessions) == 1
    saved = Session.open(sessions[0])
    assert saved.reached("transcribed") and len(saved.state.segments) >= 2
    assert (sessions[0] / "recording" / "color.mkv").is_file()  # recorded like a camera
