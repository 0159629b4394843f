"""The source interface's small parts: the frame slot clock, the packet ring, intrinsics, the
audio clock, and `--source` parsing."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from ites_agent.capture import parse_spec
from ites_agent.capture.base import (
    AudioChunk,
    FramePacket,
    Intrinsics,
    PacketBuffer,
    SlotClock,
    mono_float32,
)
from ites_agent.capture.microphone import AudioClock
from ites_agent.config import CameraSettings
from ites_agent.errors import DeviceNotFound


def frame(i: int) -> FramePacket:
    return FramePacket(index=i, t=i / 30, color_bgr=np.zeros((2, 2, 3), np.uint8))


def test_slot_clock_puts_jittery_frames_on_the_30hz_timeline():
    clock = SlotClock(30.0)
    rng = np.random.default_rng(1)
    times = np.arange(60) / 30 + rng.uniform(-0.01, 0.01, 60)
    times[0] = 0.0
    slots = [clock.slot(t) for t in times]
    assert slots == list(range(60))
    assert clock.lost == 0


def test_slot_clock_counts_lost_frames_and_skips_early_ones():
    clock = SlotClock(30.0)
    assert clock.slot(0.0) == 0
    assert clock.slot(0.034) == 1
    assert clock.slot(0.040) is None  # a second frame in slot 1: a camera running fast
    assert clock.slot(4 / 30) == 4  # slots 2 and 3 never came
    assert clock.lost == 2


def test_packet_buffer_drops_the_oldest_frame_but_keeps_audio():
    buf = PacketBuffer(max_frames=2)
    chunk = AudioChunk(t=0.0, samples=np.zeros(10, np.float32), sample_rate=48000)
    buf.put(frame(0))
    buf.put(chunk)
    buf.put(frame(1))
    buf.put(frame(2))
    assert buf.dropped == 1
    got = [buf.get(timeout=0) for _ in range(3)]
    assert isinstance(got[0], AudioChunk)
    assert [p.index for p in got[1:]] == [1, 2]
    assert buf.get(timeout=0) is None


def test_packet_buffer_blocking_put_waits_for_the_reader():
    buf = PacketBuffer(max_frames=1)
    buf.put(frame(0))
    done = threading.Event()

    def producer():
        buf.put(frame(1), block=True)
        done.set()

    threading.Thread(target=producer, daemon=True).start()
    time.sleep(0.1)
    assert not done.is_set()
    assert buf.get(timeout=1).index == 0
    assert done.wait(1)
    assert buf.dropped == 0


def test_packet_buffer_carries_the_producers_error_to_the_reader():
    buf = PacketBuffer()
    buf.put(frame(0))
    buf.close(DeviceNotFound("webcam 0: stopped delivering frames"))
    assert buf.get(timeout=0).index == 0
    with pytest.raises(DeviceNotFound, match="stopped delivering"):
        buf.get(timeout=0)


def test_intrinsics_scale_with_the_frame_and_round_trip_through_json():
    k = Intrinsics.from_camera(CameraSettings())
    assert (k.width, k.height, k.fx) == (1280, 720, 599.849)
    half = k.scaled_to((640, 360))
    assert half.fx == pytest.approx(599.849 / 2)
    assert half.cx == pytest.approx((636.460 + 0.5) / 2 - 0.5)
    assert Intrinsics.from_json(half.to_json()) == half
    assert k.scaled_to((1280, 720)) is k
    assert k.matrix[0, 2] == pytest.approx(636.460)


def test_mono_float32_averages_channels_and_scales_integers():
    stereo = np.array([[32767, -32768], [0, 0]], dtype=np.int16)
    x = mono_float32(stereo)
    assert x.dtype == np.float32 and x.shape == (2,)
    assert abs(x[0]) < 1e-3 and x[1] == pytest.approx(0.0, abs=1e-4)
    assert mono_float32(np.ones((5, 1), np.float32)).shape == (5,)


def test_audio_clock_follows_samples_and_resyncs_after_lost_audio():
    clock = AudioClock(48000)
    assert clock.date(10.0, 480) is None  # no video origin yet
    clock.origin = 10.0
    t, skip = clock.date(9.995, 480)  # the first chunk started 5 ms before frame 0
    assert (t, skip) == (0.0, 240)
    t, _ = clock.date(10.0051, 480)  # host jitter of 0.1 ms: the sample clock is kept
    assert t == pytest.approx(240 / 48000)
    t, _ = clock.date(10.5, 480)  # an overflow lost ~0.5 s: back on the host clock
    assert t == pytest.approx(0.5)
    assert clock.resyncs == 1 and clock.lost_s > 0.4


@pytest.mark.parametrize(
    "spec, expected",
    [("kinect", ("kinect", None)), ("webcam", ("webcam", None)), ("webcam:2", ("webcam", 2)),
     ("KINECT:1", ("kinect", 1)), ("demo.webm", ("file", "demo.webm")),
     ("replay:demo.webm", ("replay", "demo.webm")),
     ("replay:/tmp/a b/rec", ("replay", "/tmp/a b/rec"))],
)
def test_parse_spec(spec, expected):
    assert parse_spec(spec) == expected


def test_parse_spec_rejects_a_bad_device_number():
    with pytest.raises(DeviceNotFound, match="integer"):
        parse_spec("webcam:front")


def test_parse_spec_needs_a_recording_after_replay():
    with pytest.raises(DeviceNotFound, match="replay:FILE"):
        parse_spec("replay:")


def test_every_kind_parse_spec_gives_has_a_factory():
    from ites_agent.capture import LIVE_KINDS, SOURCES

    for spec in ("kinect", "webcam:1", "replay:x.webm", "x.webm"):
        assert parse_spec(spec)[0] in SOURCES
    assert set(LIVE_KINDS) <= set(SOURCES) and "file" not in LIVE_KINDS
