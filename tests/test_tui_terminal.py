"""The app in a real pseudo-terminal, every way the command line opens it: `ites teach --source
FILE`, `ites teach --source SESSION_DIR`, `ites review SESSION` and the live rehearsal
`ites teach --source replay:FILE`, inside tmux at 80x24 and 120x40 in 256 colours, with no
speaker (as over SSH). Each test reads the question on screen, answers it with a key or a
typed line, reads the next question (or the saved path), quits with ctrl+q, and then asks
tmux whether the terminal is back: main screen, mouse tracking off, cursor shown.

This is what Pilot cannot show: the real driver, terminal size negotiation, key decoding, what
native libraries print to the terminal and how the process ends. A private tmux server (`-L`)
keeps the tests away from any tmux the user runs. Waits are for text on the screen, with
timeouts long enough for a loaded two-core machine, never fixed sleeps.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from dialogue_support import make_session, make_video, trim_recording

from ites_agent.session import Session

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")

REPO = Path(__file__).resolve().parent.parent
SIZES = [(80, 24), (120, 40)]
ENV = "ITES_TTS__ENGINE=none TERM=xterm-256color COLORTERM= HF_HUB_OFFLINE=1"
DONE = "ITES-EXITED"


class Tmux:
    """One detached tmux session on a private server; the pane stays open after the app
    ends (it prints DONE and the exit code), so the terminal's state can be read."""

    def __init__(self, command: str, width: int, height: int, cwd: Path,
                 sessions: Path | None = None) -> None:
        self.socket = f"ites-test-{os.getpid()}-{width}"
        self.name = "ites"
        self.close()
        env = ENV + (f" ITES_PATHS__SESSIONS_DIR={sessions}" if sessions else "")
        self._tmux("new-session", "-d", "-s", self.name, "-x", str(width), "-y", str(height),
                   f"cd {cwd} && env {env} {command}; echo {DONE} $?; sleep 120")

    def _tmux(self, *args: str) -> str:
        out = subprocess.run(["tmux", "-L", self.socket, *args], capture_output=True,
                             text=True, timeout=30)
        return out.stdout

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", self.name)

    def send(self, *keys: str) -> None:
        self._tmux("send-keys", "-t", self.name, *keys)

    def type(self, text: str) -> None:
        self._tmux("send-keys", "-t", self.name, "-l", text)

    def wait_for(self, text: str, timeout: float = 90.0) -> str:
        return self.wait_until(lambda screen: text in screen, text, timeout)

    def wait_until(self, ok, what: str, timeout: float = 90.0) -> str:
        deadline = time.monotonic() + timeout
        screen = ""
        while time.monotonic() < deadline:
            screen = self.screen()
            assert "W0000" not in screen and "absl::" not in screen, screen  # native logs
            if ok(screen):
                return screen
            time.sleep(0.25)
        raise AssertionError(f"{what!r} not on screen after {timeout} s:\n{screen}")

    def flags(self) -> str:
        """alternate screen, mouse tracking, cursor shown (tmux's view of the terminal)."""
        return self._tmux("display", "-p", "-t", self.name,
                          "#{alternate_on} #{mouse_any_flag} #{cursor_flag}").strip()

    def quit_and_check(self, key: str = "C-q") -> str:
        """ctrl+q (or `key`), the process ends by itself, and the terminal is as it was."""
        self.send(key)
        screen = self.wait_for(DONE, timeout=60)
        assert f"{DONE} 0" in screen, screen
        assert self.flags() == "0 0 1", f"terminal left as {self.flags()}:\n{screen}"
        return screen

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True,
                       timeout=10)


def now_line(screen: str) -> str:
    """The "now" line(s) under the title: the open question or what the agent does."""
    lines = screen.splitlines()
    return " ".join(line.strip() for line in lines[1:4] if line.strip() and "│" not in line
                    and "time (s)" not in line and "motion" not in line)


def ites(*args: str) -> str:
    return f"{sys.executable} -m ites_agent.cli " + " ".join(str(a) for a in args)


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    return make_video(tmp_path_factory.mktemp("video") / "demo.avi", n_frames=210)


@pytest.fixture(scope="module")
def clip(demos_dir, tmp_path_factory) -> Path:
    """The first 8 s of a real demonstration (video and speech): stage 1 takes seconds."""
    return trim_recording(demos_dir / "throw.webm",
                          tmp_path_factory.mktemp("clip") / "throw-8s.webm", 8.0)


@pytest.mark.parametrize("size", SIZES)
def test_review_session(tmp_path, video, size):
    session = make_session(tmp_path / "session", video=video)
    term = Tmux(ites("review", session.root), *size, cwd=REPO)
    try:
        screen = term.wait_for("Shall I leave it out?")
        assert "Segment 1: no instruction was spoken" in now_line(screen)
        # the table and every command key on screen (the screen may come a frame later)
        term.wait_until(lambda s: all(t in s for t in ("7 segments", "(no speech)",
                                                       "Grasp the spam.", "y yes", "u undo")),
                        "the segments and the keys")
        term.wait_for("\u2580")  # the frame preview, in half blocks, once decoded
        term.wait_for("1: first, frame 0")
        term.send("y")
        screen = term.wait_for("Segments 3 and 4 sound like one step")
        assert "Shall I join them?" in now_line(screen) and "ignored" in screen
        term.wait_for("3: first, frame 60")  # the preview follows the row asked about
        term.send("Down")
        term.wait_for("4: first, frame 90")  # and the cursor
        term.send("a")  # the answer line takes the letters: the footer drops the letter keys
        term.wait_until(lambda s: "y yes" not in s, "the answer line focused", 30)
        term.type("ignore segment 2")
        term.send("Enter")
        term.wait_for("5 kept")
        term.quit_and_check()
    finally:
        term.close()
    saved = Session.open(session.root)
    assert saved.segment(2).state == "ignored" and saved.segment(1).state == "ignored"
    assert [d.kind for d in saved.state.decisions] == ["ignore", "ignore"]


@pytest.mark.parametrize("size", SIZES)
def test_teach_session_dir(tmp_path, video, size):
    session = make_session(tmp_path / "session", video=video)
    term = Tmux(ites("teach", "--source", session.root), *size, cwd=REPO)
    try:
        screen = term.wait_for("Shall I leave it out?")
        assert "Segment 1: no instruction was spoken" in now_line(screen)
        term.send("n")  # keep segment 1 as it is
        screen = term.wait_for("Shall I join them?")
        assert "Segments 3 and 4 sound like one step" in now_line(screen)
        term.send("h")  # help is shown, not only said
        screen = term.wait_for("escape closes")
        words = " ".join(screen.replace("█", " ").split())  # the help re-wraps to its width
        assert "merge 2 and 3" in words
        term.send("Escape")
        term.wait_until(lambda s: "escape closes" not in s, "the help closed", 20)
        term.quit_and_check("C-c")  # ctrl+c ends the app the same way
    finally:
        term.close()
    assert Session.open(session.root).segment(1).proposal is None


@pytest.mark.parametrize("size", SIZES)
def test_teach_recorded_file(tmp_path, clip, size):
    """Stage 1 runs on the teach screen, the review asks its questions, the answers are keys;
    at the end the saved path is on screen (stage 2's MediaPipe logs never are)."""
    out = tmp_path / "out" / "model.json"
    sessions = tmp_path / "sessions"
    term = Tmux(ites("teach", "--source", clip, "-o", out), *size, cwd=tmp_path,
                sessions=sessions)
    try:
        screen = term.wait_until(lambda s: "?" in now_line(s) and "Working" not in s,
                                 "the first question", timeout=240)
        assert "opening" not in now_line(screen)
        for _ in range(12):  # answer yes to each question until the model is being written
            question = now_line(screen)
            term.send("y")
            screen = term.wait_until(lambda s, q=question: now_line(s) != q,
                                     "the next question or the work", timeout=120)
            if "write the task model" in question or "Working (stage2)" in screen:
                break
        screen = term.wait_for("model.json", timeout=300)  # the saved path, with its slash
        assert "/out/model.json" in screen or "out/model.json" in screen
        term.quit_and_check()
    finally:
        term.close()
    assert out.is_file()
    native = [s / "native.log" for s in sessions.iterdir() if (s / "native.log").is_file()]
    assert native, "the native libraries' log goes to the session"


@pytest.mark.parametrize("size", SIZES)
def test_live_rehearsal_from_a_recording(tmp_path, demos_dir, size):
    """`--source replay:FILE`: the live prompt is on screen, a typed "that's all" ends the
    demonstration and the review's first question follows (the whole 23 s recording, so the
    demonstration is still running when the answer is typed)."""
    term = Tmux(ites("teach", "--source", f"replay:{demos_dir / 'throw.webm'}",
                     "--session", tmp_path / "live"), *size, cwd=tmp_path,
                sessions=tmp_path / "sessions")
    try:
        screen = term.wait_until(lambda s: "step" in now_line(s) and "steps heard" in s,
                                 "the live prompt", timeout=120)
        term.type("that's all")
        term.send("Enter")
        term.wait_until(lambda s: "?" in now_line(s) and "first step" not in now_line(s)
                        and "segments" in s, "the review's question", timeout=240)
        term.quit_and_check()
    finally:
        term.close()


def test_a_missing_file_is_one_line_before_the_app_opens(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ites_agent.cli", "teach", "--source",
                        str(tmp_path / "missing.webm")], capture_output=True, text=True,
                       timeout=60, cwd=REPO, env={**os.environ, "ITES_TTS__ENGINE": "none"})
    assert r.returncode == 1
    assert r.stderr.strip() == (f"ites: error: {tmp_path / 'missing.webm'}: no such file "
                                "(give a video, a session folder, webcam or kinect)")
    assert "\x1b[?1049h" not in r.stdout + r.stderr  # the alternate screen never opened


def test_quitting_during_a_live_demonstration_ends_at_once(tmp_path, demos_dir):
    """ctrl+q while the replay still plays: the live driver's thread stops with the app, the
    process ends (it used to wait for the camera or the recording to end)."""
    term = Tmux(ites("teach", "--source", f"replay:{demos_dir / 'throw.webm'}",
                     "--session", tmp_path / "live"), 80, 24, cwd=tmp_path,
                sessions=tmp_path / "sessions")
    try:
        term.wait_until(lambda s: "step" in now_line(s) and "steps heard" in s,
                        "the live prompt", timeout=120)
        started = time.monotonic()
        term.quit_and_check()
        assert time.monotonic() - started < 20  # not the rest of the 23 s recording
    finally:
        term.close()


def test_quitting_while_stage_1_works_ends_cleanly_and_says_how_to_go_on(tmp_path, demos_dir):
    """ctrl+q while the recording is being segmented and heard: the job's thread is still in
    a native library (whisper, the video decoder); the process used to abort at its exit
    ("terminate called without an active exception", exit 134). It ends with 0, the line
    left on the terminal names the session and how to go on, and the session reopens."""
    sessions = tmp_path / "sessions"
    term = Tmux(ites("teach", "--source", demos_dir / "throw.webm"), 80, 24, cwd=tmp_path,
                sessions=sessions)
    try:
        term.wait_for("Working (stage1)", timeout=120)
        screen = term.quit_and_check()
    finally:
        term.close()
    words = "".join(screen.splitlines())  # the line as printed: tmux wraps it at 80 columns
    (root,) = sessions.iterdir()
    assert "ites: session saved in" in words and "go on with: ites review" in words
    assert "terminate called" not in words
    Session.open(root, lock=True).close()  # not left locked, not damaged
