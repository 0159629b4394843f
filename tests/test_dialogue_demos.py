"""Scripted dialogues on the real demonstrations, through the real pipeline.

Stage 1 runs once per demonstration per test session; each test gets a copy of its session
folder. `ites encode --yes` (stage 1, accept every proposal, stage 2) is run once per
demonstration too, and its skill-parameter cache is handed to the copies: stage 2's daemons
are keyed by segment, task and frames, so a dialogue that ends with the same segments reuses
them and one that changed a segment (a merge, a correction) computes that segment anew.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from dialogue_support import Demos, shared_demos

from ites_agent import media, taskmodel
from ites_agent.config import load_settings
from ites_agent.drivers.script import Reply, read_dialogue_log, run_script
from ites_agent.session import Session

pytestmark = [pytest.mark.demos, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def demos(demos_dir, tmp_path_factory) -> Demos:
    return shared_demos(demos_dir, tmp_path_factory)


def run(session: Session, replies: list[str], out: Path, settings):
    script = [Reply(say=r) for r in replies[:-1]] + [Reply(say=replies[-1], repeat=True)]
    return run_script(session, script, output=out, settings=settings)


def tasks_of(path: Path) -> list[tuple[str, int, int, str | None]]:
    return [(t.task, t.segment.start_frame, t.segment.end_frame, t.verbal_input)
            for t in taskmodel.read(path).tasks]


@pytest.mark.parametrize("name", ["place", "shelf", "throw"])
def test_all_yes_gives_the_same_task_model_as_encode_yes(demos, tmp_path, name):
    session = demos.copy(name, tmp_path / "session")
    out = tmp_path / f"{name}.json"
    result = run(session, ["yes"], out, demos.settings)
    assert result.code == 0, result.messages
    assert out.read_text() == demos.get(name).encoded.read_text()
    log = read_dialogue_log(tmp_path / f"{name}.dialogue.jsonl")
    assert log[0]["speaker"] == "agent" and log[0]["text"].startswith("I found")
    assert all(line["text"] == "yes" for line in log if line["speaker"] == "user")


def test_ignore_segment_1_drops_the_approach(demos, tmp_path, ground_truth):
    session = demos.copy("place", tmp_path / "session")
    assert ground_truth["place"]["steps"][0]["label"] == "PTG12"  # the hand approach
    out = tmp_path / "out.json"
    assert run(session, ["ignore segment 1", "yes"], out, demos.settings).code == 0
    assert session.segment(1).state == "ignored"
    full = tasks_of(demos.get("place").encoded)
    assert full[0][1] == session.segment(1).start_frame  # encode --yes kept the approach
    assert tasks_of(out) == full[1:]


def test_numbered_correction_changes_that_steps_transcript_and_task(demos, tmp_path):
    session = demos.copy("place", tmp_path / "session")
    out = tmp_path / "out.json"
    replies = ["segment 3 says bring the spam to the tray", "yes"]
    assert run(session, replies, out, demos.settings).code == 0
    seg = session.segment(3)
    assert seg.transcript == "Bring the spam to the tray." and seg.corrected
    assert seg.task == "PTG12"
    step = [t for t in tasks_of(out) if t[1] == seg.start_frame]
    assert step == [("PTG12", seg.start_frame, seg.end_frame, "Bring the spam to the tray.")]
    before = [t for t in tasks_of(demos.get("place").encoded) if t[1] == seg.start_frame]
    assert before != step


def test_merge_joins_two_segments(demos, tmp_path):
    session = demos.copy("place", tmp_path / "session")
    out = tmp_path / "out.json"
    five, six = session.segment(5).model_copy(), session.segment(6).model_copy()
    assert run(session, ["merge 5 and 6", "yes"], out, demos.settings).code == 0
    assert session.segment(6).state == "merged" and session.segment(6).merged_into == 5
    joined = [t for t in tasks_of(out) if t[1] == five.start_frame]
    assert len(joined) == 1 and joined[0][2] == six.end_frame
    assert joined[0][3] == f"{five.transcript} {six.transcript}"
    assert len(tasks_of(out)) == len(tasks_of(demos.get("place").encoded)) - 1


def test_undo_restores(demos, tmp_path):
    session = demos.copy("place", tmp_path / "session")
    out = tmp_path / "out.json"
    replies = ["ignore segment 1", "merge 5 and 6", "undo", "undo", "yes"]
    assert run(session, replies, out, demos.settings).code == 0
    assert all(s.state == "kept" for s in session.state.segments)
    assert out.read_text() == demos.get("place").encoded.read_text()


def test_recorded_speech_gives_the_same_result_as_typing(demos, tmp_path):
    """The script said aloud (piper), heard by the configured engines, on a real session."""
    import numpy as np
    from scipy.signal import resample_poly

    from ites_agent.speech.speakers.piper import PiperSpeaker

    settings = load_settings()
    settings.asr.command_engine = "pocketsphinx"
    speaker = PiperSpeaker(deterministic=True)  # the same samples on every run
    script = ["ignore segment 1", "segment 2 says grasp the spam", "merge 5 and 6", "undo",
              "yes"]
    wavs = []
    for i, text in enumerate(script):
        samples, rate = speaker.synthesize(text)
        x = resample_poly(samples, 16000, rate).astype(np.float32)
        pad = np.zeros(8000, np.float32)
        wavs.append(media.write_wav(tmp_path / f"reply_{i}.wav", np.concatenate([pad, x, pad]),
                                    16000))
    typed = demos.copy("place", tmp_path / "typed")
    assert run(typed, script, tmp_path / "typed.json", settings).code == 0
    spoken = demos.copy("place", tmp_path / "spoken")
    replies = [Reply(wav=w) for w in wavs[:-1]] + [Reply(wav=wavs[-1], repeat=True)]
    result = run_script(spoken, replies, output=tmp_path / "spoken.json", settings=settings)
    assert result.code == 0, result.messages
    assert (tmp_path / "spoken.json").read_text() == (tmp_path / "typed.json").read_text()
    assert spoken.segment(1).state == "ignored"
    assert spoken.segment(2).transcript == "Grasp the spam."
    assert spoken.segment(2).task == "GRASP"


def test_cli_headless_replies_run_out(demos, tmp_path):
    session = demos.copy("place", tmp_path / "session")
    replies = tmp_path / "replies.jsonl"
    replies.write_text('{"say": "ignore segment 1"}\n')
    out = tmp_path / "out.json"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "ITES_TTS__ENGINE": "none"}
    proc = subprocess.run(
        [sys.executable, "-m", "ites_agent.cli", "teach", "--source", str(session.root),
         "--replies", str(replies), "--headless", "-o", str(out)],
        capture_output=True, text=True, timeout=300, cwd=REPO, env=env)
    assert proc.returncode == 3, proc.stderr
    report = json.loads(proc.stdout)
    assert report["exit_code"] == 3 and report["taskmodel"] is None
    assert "replies ran out; unanswered question: " in proc.stderr
    assert report["unanswered"] in proc.stderr
    assert "Traceback" not in proc.stderr
    assert Session.open(session.root).segment(1).state == "ignored"
    log = read_dialogue_log(tmp_path / "out.dialogue.jsonl")
    assert log[-1] == {**log[-1], "speaker": "agent", "text": report["unanswered"]}


def test_word_questions_on_the_real_demonstrations_are_rare_and_about_wrong_words(
        demos, ground_truth, tmp_path):
    """Stage 1 hears the demonstrations with WER 0.014: at most one word question each, and
    a word asked about is one the demonstrator never said (on this machine: shelf's "Rasp",
    said "Grasp"; place and throw none)."""
    import re

    from ites_agent.dialogue.unsure import to_ask

    for name in ("place", "shelf", "throw"):
        session = demos.copy(name, tmp_path / name)
        asked = to_ask(session, set())
        assert len(asked) <= 1, (name, asked)
        said = {w for st in ground_truth[name]["steps"]
                for w in re.findall(r"[a-z']+", st.get("sentence", st["text"]).lower())}
        assert not [u for u in asked if u.bare.lower() in said], (name, asked)
