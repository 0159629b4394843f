"""The stop detector follows the demonstration's tempo: one demonstration played from 0.4x to
2.5x gives the same stops, where fixed durations fail on the slow copy; and the motion signal keeps
a movement whose frames are repeated (a video slowed without blending)."""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.config import SegmentationSettings
from ites_agent.perception.motion import MotionMeter
from ites_agent.perception.stops import Tempo, detect_stops
from ites_agent.perception.streaming import replay

FPS = 30.0
STILL, MOVING = 0.004, 0.2
#: One demonstration at the reference tempo, in seconds: (start, end, moving) stretches. It has
#: a short placing movement (0.35 s) between two pauses, and a 0.15 s hesitation inside a
#: movement while the demonstrator is talking.
PLAN = (
    (0.0, 2.0, False), (2.0, 3.2, True), (3.2, 5.2, False), (5.2, 5.55, True),
    (5.55, 7.7, False), (7.7, 8.4, True), (8.4, 8.55, False), (8.55, 9.25, True),
    (9.25, 11.25, False), (11.25, 12.45, True), (12.45, 14.0, False),
)
SPEECH = ((0.5, 1.5), (3.7, 4.7), (6.2, 7.2), (8.2, 8.7), (9.75, 10.75))
#: The pauses that begin a step (the hesitation and the tail are none).
PAUSES = ((0.0, 2.0), (3.2, 5.2), (5.55, 7.7), (9.25, 11.25))
SPEEDS = (0.4, 0.6, 0.7, 0.8, 1.0, 1.25, 1.5, 2.0, 2.5)


def played_at(
    speed: float, seed: int = 3, plan: tuple = PLAN
) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """The motion signal and speech of `plan` played `speed` times as fast (noise seeded)."""
    rng = np.random.default_rng(seed)
    n = int(round(plan[-1][1] / speed * FPS))
    signal = np.empty(n)
    for a, b, moving in plan:
        lo, hi = int(round(a / speed * FPS)), int(round(b / speed * FPS))
        level = MOVING * speed if moving else STILL  # a slower hand changes less per frame
        signal[lo:hi] = level * rng.uniform(0.7, 1.3, hi - lo)
    return signal, [(a / speed, b / speed) for a, b in SPEECH]


def stops_in_pauses(stops: list[int], speed: float) -> bool:
    """One stop in each pause of PAUSES, none elsewhere."""
    spans = [(a / speed * FPS, b / speed * FPS) for a, b in PAUSES]
    if len(stops) != len(spans):
        return False
    return all(a <= s < b for s, (a, b) in zip(stops, spans, strict=True))


@pytest.mark.parametrize("speed", SPEEDS)
def test_every_speed_gives_the_same_stops(speed):
    """One stop per pause at every speed, offline and live alike."""
    signal, speech = played_at(speed)
    found = detect_stops(signal, FPS, speech=speech, settings=SegmentationSettings())
    assert stops_in_pauses(found.stops, speed), (speed, found.stops)
    detector, _ = replay(signal, FPS, speech, SegmentationSettings())
    assert detector.stops == found.stops  # the live detector adapts exactly as the offline one


def test_fixed_durations_fail_on_the_slow_copy():
    """Without the tempo (durations fixed), the 0.4x copy gets a stop at the hesitation inside
    a movement (it lasts 0.375 s there, longer than the fixed shortest pause): the adaptation
    is what rejects it."""
    fixed = SegmentationSettings(tempo_min=1.0, tempo_max=1.0)
    signal, speech = played_at(0.4)
    found = detect_stops(signal, FPS, speech=speech, settings=fixed)
    assert len(found.stops) == len(PAUSES) + 1, found.stops
    hesitation = (8.4 / 0.4 * FPS, 8.55 / 0.4 * FPS)
    assert any(hesitation[0] <= s <= hesitation[1] for s in found.stops), found.stops


def test_tempo_is_estimated_from_the_movements():
    """A regular demonstration (2 s pauses, 1.2 s movements): the estimate scales with
    1 / speed and is about the movements' length over the reference."""
    plan = [(3.2 * k + a, 3.2 * k + b, moving) for k in range(5)
            for a, b, moving in ((0.0, 2.0, False), (2.0, 3.2, True))] + [(16.0, 18.0, False)]
    scales = {}
    for speed in (0.6, 1.0, 1.5):
        signal, _ = played_at(speed, plan=tuple(plan))
        detector, _ = replay(signal, FPS, None, SegmentationSettings())
        scales[speed] = detector.tracker.tempo.scale
    assert scales[1.0] == pytest.approx(1.2 / SegmentationSettings().reference_move_s, rel=0.15)
    assert scales[0.6] / scales[1.0] == pytest.approx(1 / 0.6, rel=0.1)
    assert scales[1.5] / scales[1.0] == pytest.approx(1 / 1.5, rel=0.1)


def test_tempo_counts_movements_not_twitches_and_is_bounded():
    """The median of the movements, twitches left out, clamped to `tempo_max`."""
    s = SegmentationSettings()
    tempo = Tempo(FPS, s)
    tempo.moved(60)
    assert tempo.scale == 1.0  # one movement says nothing yet
    tempo.moved(3)  # a twitch (shorter than min_move_s): no movement
    assert tempo.moves == [60] and tempo.scale == 1.0
    tempo.moved(90)
    assert tempo.scale == pytest.approx(75 / FPS / s.reference_move_s)
    assert tempo.frames(s.min_move_s) == round(s.min_move_s * tempo.scale * FPS)
    for _ in range(5):
        tempo.moved(1000)
    assert tempo.scale == s.tempo_max


def _frames_of_a_moving_square(positions: list[int]) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    background = rng.uniform(60, 200, (72, 128)).astype(np.float32)
    frames = []
    for x in positions:
        img = background.copy()
        img[20:40, x : x + 20] = 240
        frames.append(img.astype(np.uint8))
    return frames


def test_repeated_frames_keep_the_movement():
    """A square moving 2 px a frame, then the same video slowed to 0.5x by repeating every
    frame: the plain minimum over consecutive changes would read no motion at all."""
    path = list(range(10, 90, 2))
    smooth = MotionMeter((72, 128))
    moving = [smooth.push(f) for f in _frames_of_a_moving_square(path)][5:]
    repeated = MotionMeter((72, 128))
    slowed = [repeated.push(f) for f in _frames_of_a_moving_square([x for x in path for _ in "ab"])]
    slowed = slowed[10:]
    assert min(moving) > 0.1
    assert min(slowed) > 0.3 * min(moving)  # every frame, repeats included, still moves
    still = MotionMeter((72, 128))
    values = [still.push(f) for f in _frames_of_a_moving_square([40] * 12)]
    assert max(values) < 1e-6  # a picture that stays still stays still
