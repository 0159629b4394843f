"""The robust motion signal computed on batches of frames (`MotionMeter.push_batch`) is the
live detector's frame-by-frame signal, to the last bit, and its medians are the medians."""

import numpy as np
import pytest

from ites_agent.perception.motion import (
    _MIN_GAIN_LUMA,
    BATCH_FRAMES,
    MotionMeter,
    exposure_gains,
    row_medians,
)


def _frames(n: int = 90, seed: int = 0) -> list[np.ndarray]:
    """Grey 72x128 frames: a square that moves, stops and moves again over noise, a dark
    band (cells that must not vote for the gain), an exposure step, a subtitle that toggles,
    and repeated frames (a frame held twice) while it moves."""
    rng = np.random.default_rng(seed)
    frames = []
    x = 10
    for i in range(n):
        if i < 30 or 50 <= i < 75:
            x += 2
        img = np.full((72, 128), 110.0)
        img[:, :12] = 6.0  # dark band
        img[20:40, x : x + 16] = 200.0
        if i >= 60:
            img *= 1.08  # exposure step
        if (i // 7) % 2:
            img[60:66, 30:90] = 240.0  # subtitle on / off
        img += rng.normal(0, 1.5, img.shape)
        frame = np.clip(img, 0, 255).astype(np.uint8)
        frames.append(frame)
        if i in (15, 16, 55):
            frames.append(frame.copy())  # a repeated frame
    return frames


@pytest.mark.parametrize("batch", [2, 5, BATCH_FRAMES])
def test_batches_give_the_values_of_frame_by_frame(batch):
    """Through dark cells, repeated frames (held values), an exposure step and a subtitle."""
    frames = _frames()
    single = MotionMeter(frames[0].shape)
    one_by_one = [single.push(f) for f in frames]
    batched = MotionMeter(frames[0].shape)
    smoothed = [batched.smooth(f) for f in frames]
    values: list[float] = []
    for i in range(0, len(smoothed), batch):
        values += batched.push_batch(smoothed[i : i + batch])
    assert values == one_by_one  # bit for bit: the live detector and the files agree
    assert values[0] == 0.0 and max(values) > 0.5
    assert any(a == b > 0 for a, b in zip(values, values[1:], strict=False))  # a held repeat


def test_a_reset_starts_the_stream_again():
    """After `reset` nothing of the earlier frames is left (previous frame, filter, hold)."""
    frames = _frames(40)
    meter = MotionMeter(frames[0].shape)
    first = meter.push_batch([meter.smooth(f) for f in frames])
    meter.reset()
    again = [meter.push(f) for f in frames]
    assert again == first


def test_row_medians_are_numpys_medians():
    """Odd and even rows."""
    rng = np.random.default_rng(1)
    for cells in (7, 8):
        values = rng.random((5, cells), dtype=np.float32)
        expected = np.median(values, axis=1)
        assert np.allclose(row_medians(values.copy()), expected, rtol=1e-6)


def test_dark_cells_do_not_vote_for_the_gain():
    """Each row's gain is the median over its own bright cells, however many it has."""
    rng = np.random.default_rng(2)
    previous = rng.uniform(0, 120, (6, 41)).astype(np.float32)
    previous[4] = rng.uniform(0, _MIN_GAIN_LUMA - 1, 41)  # no bright cell at all
    previous[5] = rng.uniform(20, 120, 41)  # every cell bright
    current = (previous * rng.uniform(0.8, 1.3, previous.shape)).astype(np.float32)
    gains = exposure_gains(previous, current)
    for row in (0, 1, 2, 3, 5):
        bright = previous[row] > _MIN_GAIN_LUMA
        expected = np.median(current[row][bright] / previous[row][bright])
        assert gains[row] == pytest.approx(expected, rel=1e-6)
    assert gains[4] == 1.0
    assert np.array_equal(exposure_gains(previous[5:], current[5:]), gains[5:])
