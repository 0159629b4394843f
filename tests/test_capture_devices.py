"""Devices: `ites devices --json`, and the one-line refusals when a camera, a Kinect or a
microphone is not there (this machine has none of them; tests that need the absence skip
where a device is plugged in)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ites_agent.capture import open_source_or_fail
from ites_agent.capture import devices as dev
from ites_agent.capture.base import PacketBuffer
from ites_agent.capture.microphone import open_microphone
from ites_agent.errors import DeviceNotFound

REPO = Path(__file__).resolve().parent.parent


def no_video_nodes() -> bool:
    return not list(Path("/dev").glob("video*"))


def input_devices() -> int:
    try:
        import sounddevice as sd

        return sum(1 for d in sd.query_devices() if d["max_input_channels"] > 0)
    except OSError:
        return 0


def test_ites_devices_json_is_one_clean_json_document():
    """stdout holds only the JSON (libk4a's own log lines go elsewhere)."""
    out = subprocess.run(
        [sys.executable, "-m", "ites_agent.cli", "devices", "--json"],
        capture_output=True, text=True, cwd=REPO, timeout=60,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1
    report = json.loads(lines[0])
    assert isinstance(report["cameras"], list) and isinstance(report["microphones"], list)
    if no_video_nodes() and dev.kinect_count() == 0:
        assert report["cameras"] == []
    if input_devices() == 0:
        assert report["microphones"] == []
    for mic in report["microphones"]:
        assert {"index", "name", "channels", "default_sample_rate"} <= set(mic)


def test_ites_devices_prints_a_readable_list():
    from typer.testing import CliRunner

    from ites_agent.cli import app

    result = CliRunner().invoke(app, ["devices"])
    assert result.exit_code == 0
    assert "cameras (" in result.output and "microphones (" in result.output


@pytest.mark.skipif(not no_video_nodes(), reason="a /dev/video* camera is present")
@pytest.mark.parametrize("spec, looked_for", [("webcam", "/dev/video0"), ("webcam:2", "/dev/video2")])
def test_no_webcam_is_refused_within_seconds(spec, looked_for):
    t = time.perf_counter()
    with pytest.raises(DeviceNotFound) as err:
        open_source_or_fail(spec)
    assert time.perf_counter() - t < 5.0
    message = str(err.value)
    assert looked_for in message and "\n" not in message


@pytest.mark.skipif(dev.kinect_count() > 0, reason="an Azure Kinect is connected")
def test_no_kinect_is_refused_within_seconds():
    t = time.perf_counter()
    with pytest.raises(DeviceNotFound, match="no Azure Kinect 0") as err:
        open_source_or_fail("kinect")
    assert time.perf_counter() - t < 5.0
    assert "connected_device_count() is 0" in str(err.value)


@pytest.mark.skipif(input_devices() > 0, reason="a microphone is present")
def test_no_microphone_is_refused_unless_teaching_without_voice():
    buf = PacketBuffer()
    with pytest.raises(DeviceNotFound, match="no microphone found"):
        open_microphone(None, buf, required=True)
    with pytest.raises(DeviceNotFound, match="'Kinect' not found"):
        open_microphone("Kinect", buf, required=True)
    assert open_microphone(None, buf, required=False) is None
    assert open_microphone("none", buf, required=True) is None


def test_find_microphone_by_index_name_preference_and_default(monkeypatch):
    mics = [
        dev.MicrophoneInfo(0, "HDA Intel PCH: ALC3246 Analog", 2, 44100.0, "ALSA"),
        dev.MicrophoneInfo(3, "Azure Kinect Microphone Array: USB Audio", 7, 48000.0, "ALSA"),
        dev.MicrophoneInfo(5, "pulse", 32, 44100.0, "ALSA", is_default=True),
    ]
    monkeypatch.setattr(dev, "list_microphones", lambda: mics)
    assert dev.find_microphone("3").index == 3
    assert dev.find_microphone("alc3246").index == 0
    assert dev.find_microphone(None, prefer=dev.KINECT_MIC_NAME).index == 3
    assert dev.find_microphone(None).index == 5
    assert dev.find_microphone("7") is None
    monkeypatch.setattr(dev, "list_microphones", lambda: [])
    assert dev.find_microphone(None) is None


def test_quiet_stderr_silences_c_output_and_restores_it(capfd):
    import os

    with dev.quiet_stderr():
        os.write(1, b"hidden out\n")
        os.write(2, b"hidden err\n")
    os.write(2, b"visible\n")
    captured = capfd.readouterr()
    assert "hidden" not in captured.out + captured.err
    assert "visible" in captured.err
