"""Recorded files played as a camera: packet order, timing, parts, depth, errors."""

from __future__ import annotations

import time

import numpy as np
import pytest

from capture_support import FPS, SIZE, tone_bursts, write_video
from ites_agent.capture import make_source, open_source_or_fail
from ites_agent.capture.base import AudioChunk, FramePacket
from ites_agent.capture.files import FileSource, merge_av
from ites_agent.errors import MediaError
from ites_agent.media import write_wav


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 2 s synthetic video with a WAV of two tone bursts and an aligned depth array."""
    folder = tmp_path_factory.mktemp("clip")
    video = write_video(folder / "clip.avi", 60)
    wav = write_wav(folder / "clip.wav", tone_bursts(2.0, 44100, [(0.5, 0.7), (1.5, 1.6)]), 44100)
    depth = np.stack([np.full((SIZE[1], SIZE[0]), 1000 + i, np.uint16) for i in range(60)])
    np.save(folder / "depth.npy", depth)
    return {"video": video, "wav": wav, "depth": folder / "depth.npy", "folder": folder}


def test_merge_orders_audio_by_when_its_last_sample_is_in():
    frames = iter([FramePacket(i, i / 30, np.zeros((2, 2, 3), np.uint8)) for i in range(3)])
    samples = np.zeros(4800, np.float32)  # 0.1 s at 48 kHz
    packets = list(merge_av(frames, samples, 48000, 1536, 0.0, 30.0))
    due = [p.end_t if isinstance(p, AudioChunk) else p.t for p in packets]
    assert due == sorted(due)
    chunks = [p for p in packets if isinstance(p, AudioChunk)]
    assert chunks[0].t == 0.0 and sum(len(c.samples) for c in chunks) == 4800  # to 3 frames' end


def test_file_source_delivers_every_frame_audio_and_depth_flat_out(clip):
    src = FileSource(clip["video"], audio=clip["wav"], depth=clip["depth"], realtime=False)
    with src:
        packets = list(src)
        assert src.frame_size == SIZE and src.fps == pytest.approx(FPS)
        assert src.has_audio and src.has_depth and src.sample_rate == 48000
        assert src.intrinsics.width == SIZE[0]
    frames = [p for p in packets if isinstance(p, FramePacket)]
    audio = [p for p in packets if isinstance(p, AudioChunk)]
    assert [f.index for f in frames] == list(range(60))
    assert all(f.depth_mm[0, 0] == 1000 + f.index for f in frames)
    markers = [f.color_bgr[4:12, 4:12].mean() / 4 for f in frames]  # frame i carries 4i
    assert np.abs(np.array(markers) - np.arange(60)).max() < 1
    total = np.concatenate([a.samples for a in audio])
    assert len(total) == pytest.approx(2.0 * 48000, abs=2)
    # the first burst (resampled 44.1 -> 48 kHz) starts at 0.5 s
    onset = np.flatnonzero(np.abs(total) > 0.1)[0] / 48000
    assert onset == pytest.approx(0.5, abs=0.002)
    assert src.dropped == 0 and src.ended


def test_file_source_plays_a_part_at_recorded_speed(clip):
    """Paced by the recording's time stamps: no frame comes before a camera would deliver it,
    and each carries that time (`host_t`), whatever the load (only lower bounds on time)."""
    src = FileSource(clip["video"], audio=clip["wav"], realtime=True, start_s=0.5, stop_s=1.5)
    with src:
        t0 = time.monotonic()
        frames = [(p, time.monotonic()) for p in src if isinstance(p, FramePacket)]
        elapsed = time.monotonic() - t0
    assert [f.index for f, _ in frames] == list(range(15, 45))
    assert elapsed >= 44 / 30 - 0.5 - 0.02
    for frame, received in frames:
        assert frame.host_t == pytest.approx(src.t0_host + frame.t - 0.5, abs=1e-6)
        assert received >= frame.host_t - 0.02  # never early
    assert src.dropped == 0


def test_a_replay_waits_for_a_slow_reader_and_keeps_the_camera_time(clip):
    """A recording can wait where a camera cannot (the default): a reader that stalls for a
    second loses no frame, and the frames it took late still say when a camera would have
    delivered them, so the reader can tell how late it is."""
    src = FileSource(clip["video"], realtime=True, buffer_frames=4, use_video_audio=False)
    with src:
        first = src.read(timeout=1.0)
        time.sleep(1.0)
        frames = [first] + [p for p in src if isinstance(p, FramePacket)]
        taken = time.monotonic()
    assert [f.index for f in frames] == list(range(60)) and src.dropped == 0
    assert all(f.host_t == pytest.approx(src.t0_host + f.t, abs=1e-6) for f in frames)
    assert taken - frames[10].host_t >= 0.5  # frame 10 was taken after the stall: late


def test_realtime_source_drops_frames_a_slow_reader_misses(clip):
    """Played as a camera (`lossless=False`): the ring drops the oldest frames, counted."""
    src = FileSource(clip["video"], realtime=True, buffer_frames=4, use_video_audio=False,
                     lossless=False)
    with src:
        first = src.read(timeout=1.0)  # the playback clock starts at the first read
        time.sleep(1.0)  # then a reader that stalls for a second
        frames = [first] + [p for p in src if isinstance(p, FramePacket)]
    assert src.dropped >= 20
    assert len(frames) + src.dropped == 60
    assert frames[-1].index == 59


def test_realtime_playback_starts_at_the_first_read(clip):
    """Opening does not start the clock: models loaded after `open()` cost no frames.

    The buffer (30 frames) absorbs a reader's scheduling jitter, so a lost frame can only come
    from the 1.5 s wait (45 frames) after `open()`, which is what this test is about.
    """
    src = FileSource(clip["video"], realtime=True, buffer_frames=30, use_video_audio=False)
    with src:
        time.sleep(1.5)
        frames = [p for p in src if isinstance(p, FramePacket)]
    assert len(frames) == 60 and src.dropped == 0


def test_video_without_audio_track_has_no_audio(clip):
    with FileSource(clip["video"], realtime=False) as src:
        assert not src.has_audio
        assert all(isinstance(p, FramePacket) for p in src)


def test_make_source_reads_a_recording_folder(clip, tmp_path):
    from ites_agent.capture.recorder import Recorder

    src = FileSource(clip["video"], audio=clip["wav"], depth=clip["depth"], realtime=False)
    with src, Recorder.for_source(tmp_path / "recording", src) as rec:
        for p in src:
            rec.write(p)
    again = make_source(str(tmp_path), realtime=False)
    with again:
        assert again.has_audio and again.has_depth
        frames = [p for p in again if isinstance(p, FramePacket)]
    assert len(frames) == 60
    assert frames[5].depth_mm[0, 0] == 1005


@pytest.mark.parametrize("make, problem", [
    (lambda d: d / "missing.mp4", "file not found"),
    (lambda d: d, "folder"),
    (lambda d: (d / "text.mp4").write_text("not a video") and d / "text.mp4", "not a video"),
])
def test_bad_video_is_one_line_media_error(tmp_path, make, problem):
    path = make(tmp_path)
    with pytest.raises(MediaError, match=problem) as err:
        FileSource(path).open()
    assert "\n" not in str(err.value)


def test_depth_that_does_not_match_the_video_is_refused(clip, tmp_path):
    np.save(tmp_path / "d.npy", np.zeros((3, 10, 10), np.uint16))
    with pytest.raises(MediaError, match="aligned to colour"):
        FileSource(clip["video"], depth=tmp_path / "d.npy").open()


def test_open_source_or_fail_names_a_missing_file(tmp_path):
    with pytest.raises(MediaError, match="not kinect, webcam"):
        open_source_or_fail(str(tmp_path / "nothing.webm"))


def test_real_demo_plays_as_a_camera(demos_dir):
    """Two seconds of a real demonstration in real time: frames on time, audio alongside."""
    src = FileSource(demos_dir / "place.webm", realtime=True, start_s=4.0, stop_s=6.0)
    with src:
        packets = list(src)
    frames = [p for p in packets if isinstance(p, FramePacket)]
    audio = [p for p in packets if isinstance(p, AudioChunk)]
    assert [f.index for f in frames] == list(range(120, 180))
    assert frames[0].color_bgr.shape == (360, 640, 3)
    assert sum(len(a.samples) for a in audio) == pytest.approx(2.0 * 48000, abs=48)
    assert src.dropped == 0
