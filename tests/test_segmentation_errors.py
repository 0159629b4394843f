"""Bad input to the segmentation gives one clear line naming the file, never a traceback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ites_agent.config import SegmentationSettings
from ites_agent.errors import MediaError
from ites_agent.perception.segmentation import segment_video


def _one_line(exc: MediaError, path: Path) -> str:
    message = str(exc)
    assert "\n" not in message
    assert str(path) in message
    return message


def _silent_clip(path: Path, n: int = 20) -> Path:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 48))
    for i in range(n):
        writer.write(np.full((48, 64, 3), 10 * i % 255, np.uint8))
    writer.release()
    return path


def test_not_a_video(tmp_path):
    bad = tmp_path / "notes.webm"
    bad.write_text("this is not a video\n")
    with pytest.raises(MediaError) as err:
        segment_video(bad, settings=SegmentationSettings())
    assert "video" in _one_line(err.value, bad)


def test_missing_file(tmp_path):
    missing = tmp_path / "nothing.mp4"
    with pytest.raises(MediaError) as err:
        segment_video(missing, settings=SegmentationSettings())
    assert "not found" in _one_line(err.value, missing)


def test_zero_frames(tmp_path):
    empty = _silent_clip(tmp_path / "empty.avi", n=0)
    with pytest.raises(MediaError) as err:
        segment_video(empty, settings=SegmentationSettings())
    message = _one_line(err.value, empty)
    assert "frames" in message or "not a video" in message


def test_audio_file_without_audio(tmp_path):
    clip = _silent_clip(tmp_path / "clip.avi")
    with pytest.raises(MediaError) as err:
        segment_video(clip, audio=clip, settings=SegmentationSettings())
    assert "no audio" in _one_line(err.value, clip)


def test_video_without_audio_falls_back_to_motion(tmp_path):
    clip = _silent_clip(tmp_path / "clip.avi")
    result = segment_video(clip, settings=SegmentationSettings())
    assert result.speech == [] and result.n_frames == 20
    assert result.segments[0].start_frame == 0 and result.segments[-1].end_frame == 19


def test_cli_prints_one_line(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "notes.webm"
    bad.write_text("not a video")
    run = subprocess.run(
        [sys.executable, "-m", "ites_agent.cli", "segment", str(bad), "--json"],
        capture_output=True, text=True, timeout=60,
    )
    assert run.returncode == 1 and run.stdout == ""
    assert run.stderr.strip() == f"ites: error: {bad}: not a video OpenCV can decode"
