"""Segmentation of the three real demonstrations: one segment per annotated step, each pause
holding that step's speech, and the live detector making the offline decisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ites_agent.config import SegmentationSettings
from ites_agent.perception.segmentation import segment_video

DEMOS = ("place", "shelf", "throw")


@pytest.fixture(scope="session")
def results(demos_dir):
    """The default segmentation of every demonstration, computed once."""
    settings = SegmentationSettings()
    return {n: segment_video(demos_dir / f"{n}.webm", settings=settings) for n in DEMOS}


@pytest.mark.parametrize("name", DEMOS)
def test_one_segment_per_step_with_its_speech(results, ground_truth, name):
    result, truth = results[name], ground_truth[name]
    steps = truth["steps"]
    assert result.n_frames == truth["n_frames"] and result.fps == pytest.approx(30.0)
    assert (result.width, result.height) == (truth["width"], truth["height"])
    assert len(result.segments) == len(steps)
    for seg, stop, step in zip(result.segments, result.stops, steps):
        assert step["pause_start"] <= stop <= step["pause_end"], (stop, step)
        middle = (step["speech_start"] + step["speech_end"]) / 2
        assert seg.pause[0] <= middle <= seg.pause[1], (seg, step)
    assert result.segments[0].start_frame == 0
    assert result.segments[-1].end_frame == truth["n_frames"] - 1


def test_json_contract(results):
    js = results["place"].to_json()
    assert {"fps", "n_frames", "stops", "segments"} <= set(js)
    assert js["fps"] == 30.0 and js["n_frames"] == 1003
    assert all(isinstance(s, int) for s in js["stops"])
    assert all(len(pair) == 2 and pair[0] < pair[1] for pair in js["segments"])
    assert js["method"] == "ites" and len(js["speech"]) >= len(js["stops"])


def test_instruction_audio_is_the_spoken_instruction(results, ground_truth, demos_dir):
    from ites_agent.media import read_audio
    from ites_agent.speech.cutting import instruction_audio

    result = results["throw"]
    audio = read_audio(demos_dir / "throw.webm", 16000)
    for seg, step in zip(result.segments, ground_truth["throw"]["steps"]):
        clip = instruction_audio(audio, result, seg)
        assert clip.dtype == np.float32 and clip.ndim == 1
        spoken_s = (step["speech_end"] - step["speech_start"]) / 30.0
        assert spoken_s * 0.8 <= len(clip) / 16000 <= spoken_s + 1.5
        start = int(step["speech_start"] / 30.0 * 16000)
        quiet = audio[max(0, start - 8000) : start - 4000]  # before the speech
        assert np.sqrt(np.mean(clip**2)) > 2 * np.sqrt(np.mean(quiet**2))


@pytest.mark.parametrize("name", DEMOS)
def test_streaming_agrees_with_offline(results, ground_truth, demos_dir, name):
    """Decoded frame by frame (the luma planes the offline signal reads), with speech switched
    at the frames where the VAD found it."""
    from ites_agent.perception.motion import luma_frames
    from ites_agent.perception.streaming import HandMoving, HandStopped, StreamingStopDetector

    result = results[name]
    starts = {max(0, math.floor(a * result.fps)): a for a, _ in result.speech}
    ends = {math.ceil(b * result.fps): b for _, b in result.speech}
    detector = None
    events = []
    for k, frame, limited in luma_frames(demos_dir / f"{name}.webm"):
        if detector is None:
            detector = StreamingStopDetector(result.fps, frame.shape, SegmentationSettings())
        i = k - 1  # the motion value of frame k is about frame k-1 (the meter's delay)
        if i in starts:
            detector.push_speech(True, starts[i])
        if i in ends:
            detector.push_speech(False, ends[i])
        events += detector.push(frame, limited)
    events += detector.finish()
    assert detector.stops == result.stops
    assert [(p.start, p.end) for p in detector.pauses if p.instruction] == [
        (p.start, p.end) for p in result.pauses
    ]
    # latency: "hand stopped" within 0.5 s of each annotated pause start (the opening stretch
    # left out), "moving again" within 0.3 s of its end
    fps = result.fps
    stopped = [e.decided_frame for e in events if isinstance(e, HandStopped)]
    moving = [e.decided_frame for e in events if isinstance(e, HandMoving)]
    for i, step in enumerate(ground_truth[name]["steps"]):
        a, b = step["pause_start"], step["pause_end"]
        if i > 0:
            hit = [f for f in stopped if a - 0.5 * fps <= f <= b]
            assert hit and hit[0] - a <= 0.5 * fps, (name, step, stopped)
        hit = [f for f in moving if b - 0.5 * fps <= f <= b + 1.5 * fps]
        assert hit and hit[0] - (b + 1) <= 0.3 * fps, (name, step, moving)


def test_paper_baseline_over_splits(demos_dir, ground_truth):
    paper = segment_video(demos_dir / "place.webm", settings=SegmentationSettings(method="paper"))
    assert paper.method == "paper"
    assert len(paper.stops) > len(ground_truth["place"]["steps"])


def test_plot_is_written(results, tmp_path):
    from ites_agent.perception.plot import plot_segmentation

    out = plot_segmentation(results["shelf"], tmp_path / "shelf.png")
    assert out.stat().st_size > 20_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_burned_in_subtitles_leave_no_spikes(results, ground_truth, demos_dir):
    """Where a subtitle appears or goes, the paper's signal spikes; the default's does not."""
    from ites_agent.perception.motion import motion_signal

    paper = motion_signal(demos_dir / "place.webm", compensate=False).signal
    ites = results["place"].signal
    ratios = {"paper": [], "ites": []}
    for step in ground_truth["place"]["steps"]:
        for f in (step["subtitle_start"], step["subtitle_end"]):
            for name, s in (("paper", paper), ("ites", ites)):
                window = s[max(0, f - 15) : f + 15]
                ratios[name].append(window.max() / np.median(window))
    assert np.median(ratios["paper"]) > 30
    assert np.median(ratios["ites"]) < 4
