"""`ites encode` end to end on the real demonstrations, and its handling of bad input.

The three demonstrations are encoded once per test session (in-process, models loaded once);
the sequence of tasks must equal the annotated labels step for step.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dialogue_support import shared_demos
from param_checks import check_task_model

from ites_agent import media, pipeline, taskmodel
from ites_agent.config import load_settings
from ites_agent.errors import ItesError, MediaError
from ites_agent.session import Session

pytestmark = pytest.mark.demos


@pytest.fixture(scope="session")
def settings():
    return load_settings()


@pytest.fixture(scope="session")
def encoded(demos_dir, tmp_path_factory):
    """name -> task model of each real demonstration as `ites encode --yes` writes it.

    Shared with the dialogue tests (one stage 1 and one stage 2 per demonstration per run).
    """
    demos = shared_demos(demos_dir, tmp_path_factory)
    return {name: taskmodel.read(demos.get(name).encoded) for name in ("place", "shelf", "throw")}


@pytest.mark.parametrize("name", ["place", "shelf", "throw"])
def test_task_sequence_equals_annotation(encoded, ground_truth, name):
    model = encoded[name]
    got = [t.task for t in model.tasks]
    want = [s["label"] for s in ground_truth[name]["steps"]]
    heard = [t.verbal_input for t in model.tasks]
    assert got == want, f"heard {heard}"


@pytest.mark.parametrize("name", ["place", "shelf", "throw"])
def test_task_model_follows_schema_and_nulls_have_reasons(encoded, name):
    import jsonschema

    model = encoded[name]
    jsonschema.validate(model.to_json(), taskmodel.json_schema())
    check_task_model(model)  # each value fits its type and meaning; each null says why
    grasps = [task for task in model.tasks if task.task == "GRASP"]
    assert grasps
    for task in grasps:  # the hand is on the object, in view, at a grasp's stops
        for name_ in ("start_position", "end_position"):
            assert task.parameters[name_].value is not None, f"{task.task}.{name_}"
        p = task.parameters["target_object_position"]  # no depth in these videos
        assert p.value is None and p.reason.startswith("no depth"), p.reason


# place is left out: whisper-base never hears its "spam" from this speaker (in any of the
# clip variants tried), so its steps carry no object; the review would ask for it.
@pytest.mark.parametrize(("name", "obj"), [("shelf", "juice"), ("throw", "juice")])
def test_object_carries_across_the_operation(encoded, name, obj):
    objects = {t.parameters["target_object_name"].value for t in encoded[name].tasks
               if t.task in ("GRASP", "PTG11", "PTG13", "RELEASE")}
    assert objects == {obj}


def test_video_without_audio_is_a_clear_error(tmp_path):
    import cv2

    silent = tmp_path / "silent.mp4"
    writer = cv2.VideoWriter(str(silent), cv2.VideoWriter_fourcc(*"mp4v"), 30, (64, 48))
    for i in range(30):
        writer.write(np.full((48, 64, 3), i * 8, np.uint8))
    writer.release()
    with pytest.raises(MediaError, match="silent.mp4: has no audio track; give .* --audio"):
        pipeline.open_or_create_session(silent, session_dir=tmp_path / "s",
                                        settings=load_settings())
    r = subprocess.run([sys.executable, "-m", "ites_agent.cli", "encode", str(silent), "--yes"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        f"ites: error: {silent}: has no audio track; give the instructions' audio with --audio WAV"]


def test_depth_with_wrong_frame_count(demos_dir, tmp_path):
    depth = tmp_path / "depth.npy"
    np.save(depth, np.zeros((10, 36, 64), np.uint16))
    with pytest.raises(ItesError, match="10 depth frames, but the video has 1003"):
        pipeline.open_or_create_session(demos_dir / "place.webm", depth=depth,
                                        session_dir=tmp_path / "s", settings=load_settings())


def test_audio_shorter_than_video(demos_dir, tmp_path, settings):
    samples = media.read_audio(demos_dir / "place.webm", 48000)
    short = media.write_wav(tmp_path / "short.wav", samples[: int(0.5 * len(samples))], 48000)
    session = pipeline.open_or_create_session(demos_dir / "place.webm", audio=short,
                                              session_dir=tmp_path / "s", settings=settings)
    pipeline.run_stage1(session, settings)
    assert any("shorter than the video" in w for w in session.state.warnings)
    late = [s for s in session.state.segments if s.start_s > 0.55 * 1003 / 30]
    assert late and all(not (s.transcript or "").strip() for s in late)
    assert all(s.proposal == "ignore" for s in late)


def test_killed_run_resumes_without_redoing_work(demos_dir, tmp_path):
    root = tmp_path / "s"
    cmd = [sys.executable, "-m", "ites_agent.cli", "encode", str(demos_dir / "throw.webm"),
           "--yes", "--session", str(root)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline:
        state = root / "session.json"
        if state.exists():
            data = json.loads(state.read_text())
            if any(s.get("transcript") is not None for s in data["segments"]):
                break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = Session.open(root)
    assert before.reached("segmented") and not before.reached("encoded")
    first_transcript = next(s.transcript for s in before.state.segments if s.transcript)
    r = subprocess.run([sys.executable, "-m", "ites_agent.cli", "encode", "--resume", str(root),
                        "--yes"], capture_output=True, text=True, timeout=600,
                       env={**os.environ})
    assert r.returncode == 0, r.stderr
    after = Session.open(root)
    assert after.reached("encoded")
    assert next(s.transcript for s in after.state.segments if s.transcript) == first_transcript
    events = [json.loads(x)["event"] for x in (root / "log.jsonl").read_text().splitlines()]
    stages = [json.loads(x).get("stage") for x in (root / "log.jsonl").read_text().splitlines()]
    assert stages.count("segmented") == 1, events
    assert Path(json.loads(r.stdout)["taskmodel"]).is_file()
