"""The opening pause: restlessness before the first instruction is heard is no first movement.

Before the first movement the tracker knows neither the tempo nor much of the level of
stillness, and its still and moving thresholds may both sit at their minimum margins (no
hysteresis between them). A demonstrator who shifts or gestures in the opening pause then read
as a first movement, and the video got an empty first segment (pause (0, 0)) that the user was
asked to leave out (session 6: eight of the benchmark's copies).
"""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.config import SegmentationSettings
from ites_agent.perception.segmentation import segments_from_pauses
from ites_agent.perception.stops import StillnessTracker, detect_stops
from ites_agent.perception.streaming import replay

FPS = 30.0
STILL, MOVING = 0.004, 0.2
#: (start s, end s, level): a still opening with restless bursts (4x the stillness, above both
#: minimum margins, each longer than min_move_s) before the first instruction (SPEECH[0]), then
#: three movements between pauses, each pause with its instruction.
PLAN = (
    (0.0, 0.4, STILL), (0.4, 0.8, 4 * STILL), (0.8, 1.1, STILL), (1.1, 1.5, 4 * STILL),
    (1.5, 3.5, STILL), (3.5, 4.7, MOVING), (4.7, 6.7, STILL), (6.7, 7.9, MOVING),
    (7.9, 9.9, STILL), (9.9, 11.1, MOVING), (11.1, 13.0, STILL),
)
SPEECH = [(2.0, 3.0), (5.2, 6.2), (8.4, 9.4)]
#: The instruction pauses in seconds (the opening one starts at frame 0).
PAUSES = ((0.0, 3.5), (4.7, 6.7), (7.9, 9.9))


def signal_of(plan=PLAN, seed: int = 5) -> np.ndarray:
    """The motion signal of `plan`, each stretch's level with +-30 % noise (seeded)."""
    rng = np.random.default_rng(seed)
    n = int(round(plan[-1][1] * FPS))
    signal = np.empty(n)
    for a, b, level in plan:
        lo, hi = int(round(a * FPS)), int(round(b * FPS))
        signal[lo:hi] = level * rng.uniform(0.7, 1.3, hi - lo)
    return signal


def test_bursts_in_the_opening_make_no_empty_first_segment():
    """Two 0.4 s bursts before the first instruction: the opening pause starts at frame 0."""
    signal = signal_of()
    found = detect_stops(signal, FPS, speech=SPEECH, settings=SegmentationSettings())
    assert found.pauses[0].start == 0, [(p.start, p.end) for p in found.pauses]
    assert len(found.stops) == len(PAUSES)
    for stop, (a, b) in zip(found.stops, PAUSES, strict=True):
        assert a * FPS <= stop < b * FPS
    segments = segments_from_pauses(found.pauses, len(signal), FPS)
    assert len(segments) == len(PAUSES) and segments[0].pause != (0, 0)
    detector, _ = replay(signal, FPS, SPEECH, SegmentationSettings())
    assert detector.stops == found.stops  # live decides the opening as offline does


def test_bursts_in_the_opening_without_audio():
    """No speech at all: the opening pause still starts at frame 0."""
    found = detect_stops(signal_of(), FPS, speech=None, settings=SegmentationSettings())
    assert found.pauses[0].start == 0, [(p.start, p.end) for p in found.pauses]
    assert len(found.stops) == len(PAUSES)


def test_a_signal_settling_over_its_first_frames_is_the_opening_pause():
    """The first third of a second above the stillness (a codec or exposure settling, a 3x
    copy's opening gesture): the opening pause still starts at frame 0."""
    plan = ((0.0, 0.35, 6 * STILL), (0.35, 3.5, STILL)) + PLAN[5:]
    found = detect_stops(signal_of(plan), FPS, speech=SPEECH, settings=SegmentationSettings())
    assert found.pauses[0].start == 0
    assert len(found.stops) == len(PAUSES)


def test_a_video_that_begins_with_movement_keeps_its_opening_segment():
    """Real movement from frame 0 (1.2 s): the first segment is that movement, pause (0, 0)."""
    plan = ((0.0, 1.2, MOVING), (1.2, 3.5, STILL)) + PLAN[5:]
    signal = signal_of(plan)
    found = detect_stops(signal, FPS, speech=SPEECH, settings=SegmentationSettings())
    assert found.pauses[0].start >= int(1.2 * FPS) - 2
    segments = segments_from_pauses(found.pauses, len(signal), FPS)
    assert segments[0].pause == (0, 0) and len(segments) == len(PAUSES) + 1


@pytest.mark.parametrize("heard", [False, True])
def test_leaving_the_opening_needs_a_long_movement_until_speech_is_heard(heard):
    """A 0.5 s movement (longer than min_move_s, shorter than the opening's minimum) ends the
    opening pause only once its instruction has been heard."""
    s = SegmentationSettings()
    tracker = StillnessTracker(FPS, s)
    assert tracker.opening_frames == round(s.min_move_s * s.tempo_max * FPS)
    plan = ((0.0, 2.0, STILL), (2.0, 2.5, MOVING), (2.5, 4.5, STILL))
    signal = signal_of(plan)
    speaking = np.zeros(len(signal), bool)
    if heard:
        speaking[int(0.5 * FPS):int(1.5 * FPS)] = True
    kinds = [e.kind for v, sp in zip(signal, speaking, strict=True)
             for e in tracker.push(float(v), bool(sp))]
    assert kinds[0] == "stopped"
    assert ("moving" in kinds) == heard
