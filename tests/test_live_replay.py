"""Live teaching rehearsed on recordings: `replay:` sources, timed replies, resuming, and, on the
real demonstrations, a headless live replay that ends with the task sequence of `ites encode
--yes` on the same file."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from capture_support import SIZE, square_frame, tone_bursts, write_video
from dialogue_support import shared_demos
from ites_agent import taskmodel
from ites_agent.capture import make_source
from ites_agent.capture.base import AudioChunk, FramePacket, Intrinsics
from ites_agent.capture.recorder import Recorder
from ites_agent.config import Settings
from ites_agent.drivers.live import Ended
from ites_agent.drivers.rehearsal import rehearse
from ites_agent.drivers.script import EXIT_REPLIES_RAN_OUT, Reply
from ites_agent.errors import MediaError
from ites_agent.session import Session

ITES = [sys.executable, "-m", "ites_agent.cli"]


def quiet_settings() -> Settings:
    settings = Settings()
    settings.tts.engine = "none"
    return settings


def write_recording(folder: Path, n_frames: int = 60) -> Path:
    """A recorder folder of `n_frames` synthetic frames with depth, intrinsics and a tone."""
    rate, chunk = 48000, 1536
    rec = Recorder(folder, fps=30, frame_size=SIZE, has_depth=True, lossless=True,
                   intrinsics=Intrinsics(width=SIZE[0], height=SIZE[1], fx=100.0, fy=100.0,
                                         cx=80.0, cy=48.0))
    samples = tone_bursts(n_frames / 30, rate, [(0.5, 0.7)])
    frames = [FramePacket(i, i / 30, square_frame(i),
                          np.full((SIZE[1], SIZE[0]), 900 + i, np.uint16)) for i in range(n_frames)]
    chunks = [AudioChunk(a / rate, samples[a : a + chunk], rate)
              for a in range(0, len(samples), chunk)]
    with rec:
        for p in sorted(frames + chunks, key=lambda p: p.end_t if isinstance(p, AudioChunk) else p.t):
            rec.write(p)
    return folder


def test_replay_plays_a_recording_folder_as_a_live_camera_and_microphone(tmp_path):
    folder = write_recording(tmp_path / "rec", 60)
    source = make_source(f"replay:{folder}", Settings(), speed=4.0)
    frames, audio = [], 0
    with source:
        assert source.live and source.name == f"replay:{folder}"
        assert source.has_depth and source.has_audio and source.intrinsics.fx == 100.0
        began = time.monotonic()
        for packet in source:
            if isinstance(packet, FramePacket):
                frames.append((packet.index, packet.t, time.monotonic() - began,
                               packet.depth_mm))
            else:
                audio += len(packet.samples)
        wall = time.monotonic() - began
    assert [f[0] for f in frames] == list(range(60)) and source.dropped == 0
    assert all(f[3] is not None and int(f[3][0, 0]) == 900 + f[0] for f in frames)
    assert audio == pytest.approx(2.0 * source.sample_rate, abs=2 * 1536)
    # paced like a camera four times as fast: never early (lower bounds only: a loaded
    # machine can make a replay late, never early)
    assert all(f[2] >= f[1] / 4 - 0.005 for f in frames)
    assert wall >= 59 / 30 / 4 - 0.005


def test_replay_refuses_a_bad_speed_and_a_missing_file_in_one_line(tmp_path):
    with pytest.raises(MediaError, match="--speed must be positive"):
        make_source(f"replay:{write_video(tmp_path / 'a.avi', 5)}", Settings(), speed=0)
    with pytest.raises(MediaError, match="file not found"):
        make_source(f"replay:{tmp_path / 'none.webm'}", Settings())


def test_a_timed_reply_is_said_at_its_time_and_a_stopped_session_resumes(tmp_path):
    """A silent clip replayed at twice its speed: 'that's all' at 1.0 s ends the demonstration
    there; with no reply left the review stops (exit 3), saved; run again on the same folder,
    the session resumes at the review without replaying."""
    video = write_video(tmp_path / "clip.avi", 120)
    session = Session.create(tmp_path / "session")
    replies = [Reply(say="that's all", at=1.0, line=1)]
    settings = quiet_settings()
    source = make_source(f"replay:{video}", settings, speed=2.0)
    said = []
    with source:
        result = rehearse(source, session, replies, settings=settings,
                          show=lambda who, text: said.append((who, text)))
    assert result.code == EXIT_REPLIES_RAN_OUT and result.live.spent == [0]
    ended = result.live.of(Ended)[0]
    assert ended.reason == "phrase" and 27 <= ended.frame <= 40  # 1.0 s at 30 fps, give or take
    assert ("user", "that's all") in said and said[0][0] == "agent"
    assert result.live.dropped_frames == 0 and result.live.dropped_audio_s == 0.0
    again = Session.open(session.root)
    assert again.reached("transcribed") and again.state.segments
    assert result.log_path.is_file() and "that's all" in result.log_path.read_text()
    # resumed: no replay (the source is never opened), the same review question
    resumed = rehearse(make_source(f"replay:{video}", settings), again, replies,
                       settings=settings)
    assert resumed.live is None and resumed.code == EXIT_REPLIES_RAN_OUT
    assert resumed.review.unanswered == result.review.unanswered


def test_teach_replay_with_a_missing_recording_is_one_line(tmp_path):
    env = {**os.environ, "ITES_TTS__ENGINE": "none", "ITES_PATHS__SESSIONS_DIR": str(tmp_path)}
    run = subprocess.run(ITES + ["teach", "--source", f"replay:{tmp_path / 'none.webm'}",
                                 "--headless"], capture_output=True, text=True, env=env,
                         timeout=120)
    assert run.returncode == 1
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert lines == [f"ites: error: {tmp_path / 'none.webm'}: file not found (and not kinect, "
                     "webcam or webcam:N)"]


@pytest.mark.skipif(Path("/dev/video0").exists(), reason="a camera is plugged in here")
def test_record_without_a_camera_refuses_in_one_line(tmp_path):
    run = subprocess.run(ITES + ["record", "--source", "webcam", str(tmp_path / "rec")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("ites: error: webcam")
    assert not (tmp_path / "rec").exists()


# -- the real demonstrations ------------------------------------------------------------------


@pytest.fixture(scope="module")
def encoded(demos_dir, tmp_path_factory):
    """The `ites encode --yes` task model of each demonstration (made once per test run)."""
    demos = shared_demos(demos_dir, tmp_path_factory)
    return lambda name: taskmodel.read(demos.get(name).encoded)


@pytest.mark.demos
@pytest.mark.parametrize("name", ["place", "shelf", "throw"])
def test_headless_live_replay_ends_with_the_sequence_of_encode(encoded, demos_dir, tmp_path,
                                                               name):
    """Replayed at twice its speed, answered only by the demonstrator's own voice and "yes"."""
    settings = quiet_settings()
    session = Session.create(tmp_path / "session")
    source = make_source(f"replay:{demos_dir / f'{name}.webm'}", settings, speed=2.0,
                         lossless=True)  # the result must not depend on the machine's load
    with source:
        result = rehearse(source, session, [Reply(say="yes", repeat=True)],
                          output=tmp_path / "live.json", settings=settings)
    assert result.code == 0, result.review.messages
    live = [t.task for t in taskmodel.read(tmp_path / "live.json").tasks]
    batch = [t.task for t in encoded(name).tasks]
    heard = [s.transcript for s in Session.open(session.root).state.segments]
    assert live == batch, f"live heard {heard}"
    assert result.live.reason == "source ended" and result.live.dropped_audio_s == 0.0
    # every word heard again went to a segment (throw's soft "Grasp" began before the live
    # detector confirmed the speech, and segment 2 read "the juice.")
    events = [json.loads(x) for x in (session.root / "log.jsonl").read_text().splitlines()]
    placed = [e["words"] for e in events if e["event"] == "words_in_no_segment"]
    assert not placed, f"live heard {heard}"


@pytest.mark.slow
def test_the_agent_speaks_through_the_voice_loop_which_reads_the_room(tmp_path):
    """With a loudspeaker in the room (gate_own_voice), the agent's words are synthesized by
    piper and played by the voice loop, which reads the microphone for as long as it speaks
    (echo gating, barge-in); the live run ends cleanly when the source does."""
    from ites_agent.drivers.live import LiveTeaching
    from ites_agent.speech.speakers import make_speaker
    from ites_agent.voice.events import Spoke

    folder = write_recording(tmp_path / "rec", 90)
    settings = quiet_settings()
    voice = settings.model_copy(deep=True)
    voice.tts.engine = "piper"
    speaker = make_speaker(voice)
    session = Session.create(tmp_path / "session")
    source = make_source(f"replay:{folder}", settings, speed=1.0)
    live = LiveTeaching(source, session, settings=settings, speaker=speaker,
                        gate_own_voice=True, record=False)
    with source:
        result = live.run()
    said = result.of(Spoke)
    assert said and said[0].text.startswith("Show me the task") and said[0].duration_s > 0
    loop = live.voice_loop()
    assert loop.speaker is speaker and loop.samples_seen > 0  # it read the room while speaking
    assert result.reason == "source ended" and not live.speaking
