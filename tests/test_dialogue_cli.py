"""`ites teach --headless` and `ites review` as a user runs them: exit codes, stdout JSON,
one-line errors on stderr."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from dialogue_support import make_session, make_video
from param_checks import check_task_model

from ites_agent import taskmodel
from ites_agent.drivers.script import read_dialogue_log
from ites_agent.session import Session

REPO = Path(__file__).resolve().parent.parent


def ites(*args: str, timeout: float = 300):
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "ITES_TTS__ENGINE": "none"}
    return subprocess.run([sys.executable, "-m", "ites_agent.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, env=env)


def one_line_error(proc, *words: str) -> None:
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ites: error:"), proc.stderr
    for word in words:
        assert word in lines[0]


def test_usage_errors(tmp_path):
    video = make_video(tmp_path / "demo.avi", n_frames=30)
    one_line_error(ites("teach", "--source", str(video), "--headless"), "--replies")
    replies = tmp_path / "r.jsonl"
    replies.write_text('{"say": "yes"}\n')
    one_line_error(ites("teach", "--source", str(video), "--replies", str(replies)),
                   "--headless")
    one_line_error(ites("teach", "--source", str(tmp_path), "--replies", str(replies),
                        "--headless"), "not a session")
    replies.write_text('{"say": "yes"}\n{"say": 3}\n')
    one_line_error(ites("teach", "--source", str(video), "--replies", str(replies),
                        "--headless"), "r.jsonl:2", '"say" must be a string')
    replies.write_text('{"say": "yes"}\n')
    one_line_error(ites("teach", "--source", str(video), "--replies", str(replies),
                        "--headless"), "demo.avi", "no audio")
    one_line_error(ites("review", str(tmp_path)), "not a session folder")


def test_headless_teach_on_a_saved_session(tmp_path):
    video = make_video(tmp_path / "demo.avi", n_frames=210)
    session = make_session(tmp_path / "session", video=video)
    replies = tmp_path / "replies.jsonl"
    replies.write_text('{"say": "ignore segment 2"}\n{"say": "yes", "repeat": true}\n')
    out = tmp_path / "model.json"
    proc = ites("teach", "--source", str(session.root), "--replies", str(replies),
                "--headless", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report == {"exit_code": 0, "taskmodel": str(out), "session": str(session.root),
                      "dialogue_log": str(tmp_path / "model.dialogue.jsonl"),
                      "unanswered": None}
    model = taskmodel.read(out)
    assert [t.task for t in model.tasks] == ["PTG11", "PTG13", "RELEASE"]
    check_task_model(model)  # values fit their types; a null says what was missing
    for task in model.tasks:  # no person, no hand in this video: nothing is found from it
        for name in ("start_position", "end_position", "start_laban", "end_laban"):
            param = task.parameters[name]
            assert param.value is None and not param.filled_by_daemon, (task.task, name)
    saved = Session.open(session.root)
    assert saved.segment(2).state == "ignored" and saved.reached("encoded")
    log = read_dialogue_log(tmp_path / "model.dialogue.jsonl")
    assert [line["text"] for line in log if line["speaker"] == "user"][0] == "ignore segment 2"
