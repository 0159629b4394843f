"""Microphone: device choice, the no-device error, and block-by-block resampling to 16 kHz."""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.errors import DeviceNotFound
from ites_agent.capture import devices
from ites_agent.capture.devices import MicrophoneInfo
from ites_agent.speech import microphone
from ites_agent.speech.audio import StreamResampler, resample, to_mono
from ites_agent.speech.microphone import find_microphone

DEVICES = [
    MicrophoneInfo(0, "HDA Intel PCH: ALC892 Analog", 2, 44100.0, "ALSA", is_default=True),
    MicrophoneInfo(3, "Azure Kinect Microphone Array: USB Audio", 7, 48000.0, "ALSA"),
    MicrophoneInfo(5, "USB PnP Sound Device", 1, 48000.0, "ALSA"),
]


def listing(monkeypatch, mics) -> None:
    """The inputs `capture.devices` (the one list of microphones) reports."""
    monkeypatch.setattr(devices, "list_microphones", lambda: list(mics))


def test_no_device_is_one_line_error(monkeypatch) -> None:
    listing(monkeypatch, [])
    with pytest.raises(DeviceNotFound) as info:
        find_microphone(None)
    assert str(info.value) == "no microphone found (sounddevice lists no input device)"


def test_opening_with_no_device_raises_device_not_found(monkeypatch) -> None:
    listing(monkeypatch, [])
    with pytest.raises(DeviceNotFound, match="no microphone found"):
        microphone.Microphone()


def test_this_machine_lists_inputs_without_error() -> None:
    mics = microphone.list_microphones()  # empty on a machine without sound cards
    assert all(isinstance(m, MicrophoneInfo) for m in mics)
    if not mics:
        with pytest.raises(DeviceNotFound):
            microphone.Microphone()


def test_kinect_array_is_preferred_then_default(monkeypatch) -> None:
    listing(monkeypatch, DEVICES)
    assert find_microphone(None).index == 3
    listing(monkeypatch, [DEVICES[0], DEVICES[2]])
    assert find_microphone(None).index == 0


def test_device_by_name_or_index_and_unknown_names_the_inputs(monkeypatch) -> None:
    listing(monkeypatch, DEVICES)
    assert find_microphone("usb pnp").index == 5
    assert find_microphone(0).index == 0
    with pytest.raises(DeviceNotFound, match=r"no microphone matches 'webcam' \(inputs: 0: HDA"):
        find_microphone("webcam")


@pytest.mark.parametrize("rate", [48000.0, 44100.0, 16000.0])
def test_block_resampling_matches_whole_and_keeps_frequency(rate: float) -> None:
    t = np.arange(int(rate * 1.0)) / rate
    tone = (0.5 * np.sin(2 * np.pi * 440.0 * t)).astype(np.float32)
    whole = StreamResampler(rate).process(tone)
    r = StreamResampler(rate)
    blocks = np.concatenate([r.process(b) for b in np.array_split(tone, 37)])
    assert 16000 - 17 <= len(blocks) <= 16001 and len(whole) == len(blocks)
    np.testing.assert_allclose(blocks, whole, atol=1e-5)
    spectrum = np.abs(np.fft.rfft(blocks[1000:]))
    peak_hz = np.argmax(spectrum) * 16000 / len(blocks[1000:])
    assert abs(peak_hz - 440.0) < 2.0


def test_resampler_removes_what_16_khz_cannot_hold() -> None:
    rate = 48000.0
    t = np.arange(int(rate)) / rate
    high = np.sin(2 * np.pi * 12000.0 * t).astype(np.float32)  # above the new Nyquist
    out = StreamResampler(rate).process(high)
    assert np.sqrt(np.mean(out[200:] ** 2)) < 0.02


def test_seven_channel_block_is_averaged() -> None:
    block = np.tile(np.arange(7, dtype=np.float32), (4, 1))
    assert np.allclose(to_mono(block, channel_axis=1), 3.0)


def test_integer_ratio_stream_equals_the_offline_resampler() -> None:
    """48 kHz -> 16 kHz block by block is the one offline pass, sample for sample (aligned:
    output sample i is input time i / 16000), so live and recorded audio are heard alike."""
    t = np.arange(48000) / 48000
    x = sum(0.2 * np.sin(2 * np.pi * f * t + f) for f in (180.0, 950.0, 3100.0, 5200.0))
    x = x.astype(np.float32)
    r = StreamResampler(48000)
    y = np.concatenate([r.process(b) for b in np.array_split(x, 23)])
    ref = resample(x, 48000)
    n = len(y)
    assert np.abs(y[100:n - 100] - ref[100:n - 100]).max() < 0.02
