"""The app in a real pseudo-terminal: `ites review SESSION` run inside tmux at 80x24 in 256
colours, keys sent as a user types them, the screen read back with `tmux capture-pane`.

This is what Pilot cannot show: the real driver, terminal size negotiation, key decoding.
A private tmux server (`-L`) keeps the test away from any tmux the user runs.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from dialogue_support import make_session, make_video

from ites_agent.session import Session

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")

REPO = Path(__file__).resolve().parent.parent


class Tmux:
    """One detached tmux session on a private server."""

    def __init__(self, command: str, width: int = 80, height: int = 24) -> None:
        self.socket = f"ites-test-{os.getpid()}"
        self.name = "ites"
        self._tmux("new-session", "-d", "-s", self.name, "-x", str(width), "-y", str(height),
                   command)

    def _tmux(self, *args: str) -> str:
        out = subprocess.run(["tmux", "-L", self.socket, *args], capture_output=True,
                             text=True, timeout=20)
        return out.stdout

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", self.name)

    def send(self, *keys: str) -> None:
        self._tmux("send-keys", "-t", self.name, *keys)

    def wait_for(self, text: str, timeout: float = 60.0) -> str:
        deadline = time.monotonic() + timeout
        screen = ""
        while time.monotonic() < deadline:
            screen = self.screen()
            if text in screen:
                return screen
            time.sleep(0.2)
        raise AssertionError(f"{text!r} not on screen after {timeout} s:\n{screen}")

    def alive(self) -> bool:
        return subprocess.run(["tmux", "-L", self.socket, "has-session", "-t", self.name],
                              capture_output=True, timeout=10).returncode == 0

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True,
                       timeout=10)


def test_review_in_a_real_terminal(tmp_path):
    video = make_video(tmp_path / "demo.avi", n_frames=210)
    session = make_session(tmp_path / "session", video=video)
    env = "ITES_TTS__ENGINE=none TERM=xterm-256color COLORTERM= HF_HUB_OFFLINE=1"
    term = Tmux(f"cd {REPO} && env {env} {sys.executable} -m ites_agent.cli review "
                f"{session.root}; sleep 2")
    try:
        term.wait_for("Shall I leave it out?")
        screen = term.wait_for("7 segments")  # the status line may come a frame later
        assert "(no speech)" in screen and "Grasp the spam." in screen
        assert "y yes" in screen and "u undo" in screen  # every command key is on screen
        term.wait_for("\u2580")  # the frame preview, in half blocks, once decoded
        term.send("y")
        screen = term.wait_for("Segments 3 and 4 sound like one step")
        assert "ignored" in screen
        term.send("u")
        term.wait_for("Segment 1: no instruction was spoken")
        term.send("a")
        time.sleep(0.5)  # a person does not type within a millisecond of pressing a
        term.send("ignore segment 2", "Enter")
        screen = term.wait_for("6 kept")
        term.send("C-q")
        deadline = time.monotonic() + 15
        while term.alive() and "$" not in term.screen()[-5:] and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        term.close()
    saved = Session.open(session.root)
    assert saved.segment(2).state == "ignored" and saved.segment(1).state == "kept"
    assert [d.kind for d in saved.state.decisions] == ["ignore"]
