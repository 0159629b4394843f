"""Stop detection on synthetic clips whose stops are known: a shape moves between waypoints and
pauses, under a toggling subtitle box, an exposure jump and sensor noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ites_agent.config import SegmentationSettings
from ites_agent.perception.motion import MotionMeter, motion_signal
from ites_agent.perception.segmentation import segment_video, segments_from_pauses
from ites_agent.perception.stops import Pause, detect_stops

FPS = 30
#: Alternating still and moving frame ranges, starting still; the last still stretch ends the clip.
PLAN = ((0, 40), (40, 70), (70, 130), (130, 165), (165, 230), (230, 260), (260, 300))
WAYPOINTS = ((0.2, 0.4), (0.7, 0.3), (0.5, 0.7), (0.3, 0.5))


def make_clip(path: Path, size: tuple[int, int], plan=PLAN, seed: int = 0) -> Path:
    """An MJPG clip of a bright disc with a dark 'arm' that travels and pauses."""
    import cv2

    w, h = size
    rng = np.random.default_rng(seed)
    coarse = rng.uniform(60, 200, (h // 8 + 1, w // 8 + 1)).astype(np.float32)
    background = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    positions: list[tuple[float, float]] = []
    k = 0
    for i, (a, b) in enumerate(plan):
        for f in range(a, b):
            if i % 2 == 0:
                positions.append(WAYPOINTS[k])
            else:
                u = 0.5 - 0.5 * np.cos(np.pi * (f - a) / (b - a))
                (x0, y0), (x1, y1) = WAYPOINTS[k], WAYPOINTS[k + 1]
                positions.append((x0 + (x1 - x0) * u, y0 + (y1 - y0) * u))
        if i % 2 == 1:
            k += 1
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (w, h))
    r = int(0.07 * h)
    for f, (px, py) in enumerate(positions):
        img = background.copy()
        x, y = int(px * w), int(py * h)
        cv2.circle(img, (x, y), r, 245, -1)
        cv2.rectangle(img, (x - r, y + r), (x + r // 2, y + 3 * r), 30, -1)
        if f >= 100:  # an auto-exposure jump in the middle of a pause
            img = img * 1.25
        if (f // 17) % 2 == 0:  # a burned-in subtitle that comes and goes
            cv2.rectangle(img, (int(0.3 * w), int(0.82 * h)), (int(0.7 * w), int(0.95 * h)), 20, -1)
            cv2.putText(img, f"Grasp the cup {f // 17}", (int(0.32 * w), int(0.91 * h)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.35 * h / 180, 230, 1)
        img = np.clip(img + rng.normal(0, 2, (h, w)), 0, 255).astype(np.uint8)
        writer.write(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def pause_middles(plan=PLAN) -> list[int]:
    """The known stops: the middle of every pause followed by movement."""
    return [(a + b - 1) // 2 for a, b in plan[0:-1:2]]


@pytest.fixture(scope="module")
def small_clip(tmp_path_factory) -> Path:
    return make_clip(tmp_path_factory.mktemp("syn") / "clip.avi", (320, 180))


@pytest.fixture(scope="module")
def small_result(small_clip):
    return segment_video(small_clip, settings=SegmentationSettings())


def test_synthetic_clip_gives_exactly_its_stops(small_result):
    expected = pause_middles()
    assert len(small_result.stops) == len(expected)
    for stop, middle, (a, b) in zip(small_result.stops, expected, PLAN[0::2]):
        assert a <= stop < b, (stop, a, b)
        # 0.2 s: in a pause that is flat noise the stillest part's middle moves with the noise
        assert abs(stop - middle) <= 6, (small_result.stops, expected)


def test_segments_follow_the_design_rules(small_result):
    segs = small_result.segments
    assert len(segs) == 3  # the opening stretch is the first segment's pause, the tail no stop
    assert segs[0].start_frame == 0 and segs[0].pause[0] == 0
    assert segs[-1].end_frame == small_result.n_frames - 1
    for seg, nxt in zip(segs, segs[1:]):
        assert seg.end_frame == nxt.start_frame
    for seg, (a, b) in zip(segs, PLAN[0::2]):
        assert abs(seg.pause[0] - a) <= 4 and abs(seg.pause[1] - (b - 1)) <= 6, (seg.pause, a, b)
    js = small_result.to_json()
    assert js["n_frames"] == 300 and js["fps"] == 30.0
    assert js["segments"] == [[s.start_frame, s.end_frame] for s in segs]


def test_same_stops_at_another_frame_size(tmp_path, small_result):
    clip = make_clip(tmp_path / "big.avi", (640, 360))
    big = segment_video(clip, settings=SegmentationSettings())
    assert len(big.stops) == len(small_result.stops)
    assert np.max(np.abs(np.array(big.stops) - np.array(small_result.stops))) <= 5


def test_overlays_and_exposure_leave_the_pauses_flat(small_clip):
    track = motion_signal(small_clip)
    moving = track.signal[[50, 55, 145, 150, 245]]
    # pauses with subtitle toggles every 17 frames and the exposure jump at frame 100
    still = np.concatenate([track.signal[75:125], track.signal[170:225]])
    assert still.max() < 0.1 * moving.min()
    paper = motion_signal(small_clip, compensate=False).signal
    assert paper[100] > 5 * np.median(paper[75:125])  # the plain signal jumps there


def test_luma_planes_give_the_signal_of_the_bgr_frames(tmp_path, small_clip):
    """Files are read as their Y plane (`luma_frames`), cameras give BGR: the same signal, for
    a full-range (MJPG) and a limited-range (MPEG-4, Y in 16-235) file."""
    import cv2

    from ites_agent.media import iter_frames
    from ites_agent.perception.motion import align, luma_frames

    limited = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(limited), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (320, 180))
    if not writer.isOpened():
        pytest.skip("OpenCV cannot write MPEG-4 here")
    for _, frame in iter_frames(small_clip):
        writer.write(frame)
    writer.release()
    for path, is_limited, tolerance in ((small_clip, False, 1e-9), (limited, True, 0.05)):
        assert {flag for _, _, flag in luma_frames(path)} == {is_limited}
        meter = MotionMeter((180, 320))
        bgr = align(np.array([meter.push(f) for _, f in iter_frames(path)]), meter.delay)
        luma = motion_signal(path).signal
        assert np.max(np.abs(luma - bgr)) <= tolerance * bgr.max()


def test_darkening_does_not_wrap_around():
    frame = np.full((72, 128), 120, np.uint8)
    darker = (frame * 0.9).astype(np.uint8)
    paper = MotionMeter(frame.shape, compensate=False)
    paper.push(frame)
    assert paper.push(darker) == pytest.approx(12.0, abs=0.5)  # not ~244 as with uint8 wrap
    ites = MotionMeter(frame.shape)
    ites.push(frame)
    assert ites.push(darker) < 1e-3


def _signal_with(
    pauses: list[tuple[int, int]], n: int, dips: list[tuple[int, int]] = ()
) -> np.ndarray:
    rng = np.random.default_rng(1)
    x = np.full(n, 0.2) * rng.uniform(0.8, 1.2, n)
    for a, b in list(pauses) + list(dips):
        x[a:b] = 0.004 * rng.uniform(0.7, 1.3, b - a)
    return x


def test_speech_tells_a_pause_from_a_dip_in_a_movement():
    n = 600
    signal = _signal_with([(0, 60), (200, 290), (560, 600)], n, dips=[(400, 430)])
    speech = [(1.0, 1.8), (7.5, 8.5)]
    found = detect_stops(signal, FPS, speech=speech, settings=SegmentationSettings())
    assert len(found.stops) == 2
    assert 0 <= found.stops[0] < 60 and 200 <= found.stops[1] < 290
    rejected = [p for p in found.candidates if not p.instruction]
    assert any(380 <= p.start <= 435 for p in rejected)  # the silent dip
    # without speech, a 1 s stillness is a stop at the reference tempo...
    reference = SegmentationSettings(tempo_min=1.0, tempo_max=1.0)
    assert len(detect_stops(signal, FPS, speech=None, settings=reference).stops) == 3
    # ...but not between movements of 4-5 s: at that tempo it is a hesitation
    no_audio = detect_stops(signal, FPS, speech=None, settings=SegmentationSettings())
    assert no_audio.stops == found.stops


def test_paper_method_is_available_as_baseline():
    signal = _signal_with([(0, 60), (200, 290), (560, 600)], 600, dips=[(400, 430)])
    found = detect_stops(signal, FPS, settings=SegmentationSettings(method="paper"))
    assert found.method == "paper"
    assert len(found.stops) >= 3  # every local minimum, the dip included


def test_segments_without_an_opening_stretch():
    pauses = [Pause(100, 160, 130), Pause(300, 360, 330)]
    segs = segments_from_pauses(pauses, 500, 30.0)
    assert [(s.start_frame, s.end_frame) for s in segs] == [(0, 130), (130, 330), (330, 499)]
    assert segs[0].pause == (0, 0) and segs[1].pause == (100, 160)
    assert segments_from_pauses([], 10, 30.0)[0].end_frame == 9
