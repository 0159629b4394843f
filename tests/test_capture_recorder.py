"""The recorder: what it writes reopens (video, WAV, depth, intrinsics), gaps are filled in
step with the audio, a killed recorder leaves readable files, and a real demonstration
recorded from a camera-speed source segments as the original does."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pytest

from capture_support import SIZE, square_frame, tone_bursts, write_video
from ites_agent.capture.base import AudioChunk, FramePacket, Intrinsics
from ites_agent.capture.files import FileSource
from ites_agent.capture.recorder import (
    NpyAppender,
    Recorder,
    open_recording,
    recorder_for_session,
)
from ites_agent.config import Settings
from ites_agent.errors import MediaError
from ites_agent.media import read_audio, write_wav
from ites_agent.session import Session

REPO = Path(__file__).resolve().parent.parent


def markers(video: Path) -> np.ndarray:
    """The index each frame of a recorded `square_frame` video carries (marker / 4)."""
    import cv2

    cap = cv2.VideoCapture(str(video))
    out = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        out.append(frame[4:12, 4:12].mean() / 4)
    cap.release()
    return np.array(out)


def intrinsics() -> Intrinsics:
    return Intrinsics(width=SIZE[0], height=SIZE[1], fx=100.0, fy=100.0, cx=80.0, cy=48.0)


def packets_with_audio(n_frames: int, rate: int = 48000, chunk: int = 1536):
    """Frames and audio chunks of `n_frames / 30` seconds, in delivery order."""
    samples = tone_bursts(n_frames / 30, rate, [(0.5, 0.7)])
    frames = [FramePacket(i, i / 30, square_frame(i), np.full((SIZE[1], SIZE[0]), 900 + i, np.uint16))
              for i in range(n_frames)]
    chunks = [AudioChunk(a / rate, samples[a : a + chunk], rate) for a in range(0, len(samples), chunk)]
    return sorted(frames + chunks, key=lambda p: p.end_t if isinstance(p, AudioChunk) else p.t)


def test_recording_reopens_as_video_wav_depth_and_intrinsics(tmp_path):
    rec = Recorder(tmp_path, fps=30, frame_size=SIZE, intrinsics=intrinsics(), has_depth=True,
                   lossless=True)
    with rec:
        for p in packets_with_audio(60):
            rec.write(p)
    result = rec.close()
    assert result.n_frames == 60 and result.stats.dropped == 0 and result.stats.repeated == 0
    assert np.abs(markers(result.video) - np.arange(60)).max() < 1.5
    with wave.open(str(result.audio)) as w:
        assert w.getframerate() == 48000 and w.getnframes() == 96000
    audio = read_audio(result.audio, 48000)
    assert np.flatnonzero(np.abs(audio) > 0.1)[0] / 48000 == pytest.approx(0.5, abs=1e-3)
    depth = np.load(result.depth)
    assert depth.shape == (60, SIZE[1], SIZE[0]) and depth.dtype == np.uint16
    assert list(depth[:, 0, 0]) == [900 + i for i in range(60)]
    again = Intrinsics.from_json(json.loads(result.intrinsics.read_text()))
    assert again == intrinsics()
    assert Intrinsics.from_file(result.intrinsics).fx == 100.0  # what `ites encode` reads
    rows = result.frames_csv.read_text().splitlines()
    assert rows[0].startswith("index,source_index") and len(rows) == 61
    meta = json.loads((tmp_path / "recording.json").read_text())
    assert meta["complete"] and meta["n_frames"] == 60
    reopened = open_recording(tmp_path)
    assert reopened.n_frames == 60 and reopened.audio is not None and reopened.depth is not None


def test_lost_frames_are_repeated_and_audio_gaps_padded(tmp_path):
    rec = Recorder(tmp_path, fps=30, frame_size=SIZE, intrinsics=intrinsics(), lossless=True)
    tone = np.full(4800, 0.25, np.float32)
    with rec:
        for i in (10, 11, 12, 15, 16):  # a source that starts at frame 10 and loses 13, 14
            rec.write(FramePacket(i, i / 30, square_frame(i)))
        rec.write(AudioChunk(10 / 30, tone, 48000))  # 0.1 s from frame 10 on
        rec.write(AudioChunk(10 / 30 + 0.3, tone, 48000))  # then 0.2 s lost, then 0.1 s
    result = rec.close()
    assert result.n_frames == 7 and result.stats.repeated == 2
    assert result.first_source_index == 10
    expected = np.array([10, 11, 12, 12, 12, 15, 16])
    assert np.abs(markers(result.video) - expected).max() < 1.5
    audio = read_audio(result.audio, 48000)
    assert len(audio) == pytest.approx(0.4 * 48000, abs=2)
    assert np.abs(audio[5000:14000]).max() < 0.01  # the silence put into the gap
    assert result.stats.audio_padded_s == pytest.approx(0.2, abs=1e-3)


def test_a_writer_that_falls_behind_drops_and_fills_instead_of_blocking(tmp_path):
    settings = Settings()
    settings.capture.recorder_queue_s = 0.1  # three frames of slack
    rec = Recorder(tmp_path, fps=30, frame_size=(640, 360), intrinsics=intrinsics(),
                   has_audio=False, settings=settings)
    big = [np.random.default_rng(i).integers(0, 255, (360, 640, 3), np.uint8) for i in range(4)]
    with rec:
        for i in range(90):  # 3 s of noisy frames offered in a few milliseconds
            rec.write(FramePacket(i, i / 30, big[i % 4]))
    result = rec.close()
    assert result.stats.dropped > 0
    # from the first frame the writer took to the last, the timeline is whole: every frame
    # dropped after the start was filled by repeating the previous one
    first = result.first_source_index
    assert result.n_frames == 90 - first
    assert result.stats.repeated + first == result.stats.dropped


def test_npy_appender_is_loadable_at_every_flush(tmp_path):
    path = tmp_path / "d.npy"
    app = NpyAppender(path, (4, 5))
    for i in range(3):
        app.append(np.full((4, 5), i, np.uint16))
    app.flush()
    app.append(np.full((4, 5), 9, np.uint16))  # written after the last flush
    loaded = np.load(path)
    assert loaded.shape == (3, 4, 5) and loaded[2, 0, 0] == 2
    app.close()
    assert np.load(path).shape == (4, 4, 5)


def test_recorder_refuses_to_overwrite(tmp_path):
    with Recorder(tmp_path, fps=30, frame_size=SIZE, intrinsics=intrinsics()) as rec:
        rec.write(FramePacket(0, 0.0, square_frame(0)))
    with pytest.raises(MediaError, match="already holds a recording"):
        Recorder(tmp_path, fps=30, frame_size=SIZE, intrinsics=intrinsics()).start()


CRASH_CHILD = r"""
import sys, time
import numpy as np
sys.path.insert(0, sys.argv[2])
from capture_support import SIZE, square_frame
from ites_agent.capture.base import AudioChunk, FramePacket, Intrinsics
from ites_agent.capture.recorder import Recorder
rec = Recorder(sys.argv[1], fps=30, frame_size=SIZE, has_depth=True,
               intrinsics=Intrinsics(width=SIZE[0], height=SIZE[1], fx=100.0, fy=100.0, cx=80.0, cy=48.0))
rec.start()
t0 = time.monotonic()
for i in range(100000):
    while time.monotonic() < t0 + i / 30:
        time.sleep(0.002)
    rec.write(FramePacket(i, i / 30, square_frame(i), np.full((SIZE[1], SIZE[0]), i, np.uint16)))
    rec.write(AudioChunk(i / 30, np.full(1600, 0.1, np.float32), 48000))
    print(i, flush=True)
"""


def test_a_killed_recorder_loses_at_most_the_last_second(tmp_path):
    """SIGKILL in the middle of a recording: every file still opens, with all but the last
    second or so of what was given to the recorder."""
    folder = tmp_path / "rec"
    child = subprocess.Popen(
        [sys.executable, "-c", CRASH_CHILD, str(folder), str(Path(__file__).parent)],
        stdout=subprocess.PIPE, text=True, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    given = -1
    try:
        for line in child.stdout:
            given = int(line)
            if given >= 105:  # 3.5 s of frames given
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    assert given >= 105, "the recording child did not run"
    import cv2

    cap = cv2.VideoCapture(str(folder / "color.mkv"))
    assert cap.isOpened()
    n_video = 0
    while cap.grab():
        n_video += 1
    cap.release()
    slack = 30 + 5  # the last second, and the few frames in the encoder
    assert n_video >= given + 1 - slack
    with wave.open(str(folder / "audio.wav")) as w:
        audio_s = w.getnframes() / w.getframerate()
    assert audio_s >= (given + 1 - slack) / 30
    depth = np.load(folder / "depth.npy")
    assert depth.shape[0] >= given + 1 - slack and depth[-1, 0, 0] == depth.shape[0] - 1
    assert json.loads((folder / "intrinsics.json").read_text())["fx"] == 100.0
    assert open_recording(folder).n_frames == n_video


def test_recorder_for_session_points_the_session_at_the_recording(tmp_path):
    video = write_video(tmp_path / "v.avi", 30)
    wav = write_wav(tmp_path / "a.wav", np.zeros(48000, np.float32), 48000)
    session = Session.create(tmp_path / "session")
    with FileSource(video, audio=wav, realtime=False) as src:
        rec = recorder_for_session(session, src)
        for p in src:
            rec.write(p)
        rec.close()
    again = Session.open(tmp_path / "session")
    assert Path(again.state.inputs.video).is_file()
    assert Path(again.state.inputs.audio).is_file()
    assert again.state.inputs.depth is None
    assert again.state.fps == 30.0 and tuple(again.state.frame_size) == SIZE


def test_real_demo_recording_segments_like_the_original(demos_dir, tmp_path):
    """The whole `throw` demonstration recorded (played flat out; live teaching records one
    in real time): the recording opens, keeps every frame, its audio lines up with the
    original to the sample, and the segmenter finds the same pauses in it."""
    source_path = demos_dir / "throw.webm"
    src = FileSource(source_path, realtime=False)
    with src:
        rec = Recorder.for_source(tmp_path / "rec", src)
        with rec:
            for p in src:
                rec.write(p)
    result = rec.close()
    assert src.dropped == 0 and result.stats.dropped == 0 and result.stats.repeated == 0
    assert result.n_frames == 703
    original = read_audio(source_path, 16000)
    recorded = read_audio(result.audio, 16000)
    # as long as the video: this file's track ends 0.26 s before its last frame, the WAV
    # has silence there
    assert abs(len(recorded) - 703 / 30 * 16000) <= 16
    assert np.abs(recorded[len(original) + 16 :]).max() == 0
    n = min(len(original), len(recorded))
    # sample-aligned everywhere: 16-bit rounding only, except where the Opus track peaks above
    # 1.0 and PCM clips (resampled twice, the clipped peaks ring a little)
    assert np.percentile(np.abs(original[:n] - recorded[:n]), 99.9) < 0.003
    for part in (slice(0, 5 * 16000), slice(n - 5 * 16000, n)):
        c = np.correlate(recorded[part][400:-400], original[part], mode="valid")
        assert int(np.argmax(c)) - 400 == 0
    from ites_agent.perception.segmentation import segment_video

    before = segment_video(source_path)
    after = segment_video(result.video, audio=result.audio)
    # The same instruction pauses, hence the same segments; the stop inside each pause is its
    # least-motion frame, which H.264's smoothing of sensor noise can move within the pause.
    assert len(after.pauses) == len(before.pauses)
    assert len(after.segments) == len(before.segments)
    for a, b in zip(after.pauses, before.pauses):
        assert abs(a.start - b.start) <= 6 and abs(a.end - b.end) <= 6  # 0.2 s
        assert b.start <= a.stop <= b.end and a.start <= b.stop <= a.end


def test_a_recording_is_private_from_its_first_frame(tmp_path):
    """A recording shows a person: its folder is 700 and its files 600 while it is written."""
    import stat

    rec = Recorder(tmp_path / "rec", fps=30, frame_size=SIZE, intrinsics=intrinsics(),
                   has_depth=True, lossless=True)
    rec.start()
    try:
        for p in packets_with_audio(3):
            rec.write(p)
        modes = {f.name: stat.S_IMODE(f.stat().st_mode) for f in (tmp_path / "rec").iterdir()}
        assert stat.S_IMODE((tmp_path / "rec").stat().st_mode) == 0o700
    finally:
        rec.close()
    assert {"color.mkv", "audio.wav", "depth.npy", "frames.csv"} <= set(modes)
    assert all(mode & 0o077 == 0 for mode in modes.values()), modes


def test_a_recording_keeps_the_microphones_rate_and_refuses_a_second_one(tmp_path):
    """No resampling in capture: a 44.1 kHz microphone is recorded at 44.1 kHz (the speech
    layer resamples when it hears it); a chunk at another rate is a one-line error."""
    rec = Recorder(tmp_path / "rec", fps=30, frame_size=SIZE, intrinsics=intrinsics(),
                   lossless=True, sample_rate=44100)
    with rec:
        for p in packets_with_audio(30, rate=44100, chunk=1411):
            rec.write(p)
    result = rec.close()
    with wave.open(str(result.audio)) as wav:
        assert wav.getframerate() == 44100 and wav.getnframes() == 44100
    assert result.sample_rate == 44100 and open_recording(result.folder).sample_rate == 44100
    bad = Recorder(tmp_path / "bad", fps=30, frame_size=SIZE, intrinsics=intrinsics(),
                   lossless=True, sample_rate=48000)
    bad.start()
    for p in packets_with_audio(3, rate=16000, chunk=512):
        bad.write(p)
    with pytest.raises(MediaError, match="audio chunk at 16000 Hz in a recording at 48000 Hz"):
        bad.close()
