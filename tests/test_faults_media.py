"""Damaged and mismatched inputs: each is one line naming the file and what is wrong with it.

The recordings are written here (small VP8/Opus webm through PyAV, like the sample and the
Kinect recordings, with an instruction said by piper) so each test controls exactly one fault;
the truncated real demonstration is checked as a user would meet it, through `ites encode`.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pytest
from speech_support import RATE, quiet_room, spoken

from ites_agent import media, media_checks
from ites_agent.errors import MediaError

FPS, W, H = 30, 64, 48


def said(seconds: float, gain: float = 1.0) -> np.ndarray:
    """"Grasp the cup." from 0.2 s, in a quiet room, `seconds` long, scaled by `gain`."""
    x = spoken("Grasp the cup.", before_s=0.2, after_s=seconds).samples[: int(seconds * RATE)]
    return (x * gain).astype(np.float32)


def write_webm(path: Path, seconds: float = 3.0, audio: np.ndarray | None = None) -> Path:
    """A webm: moving grey frames and `audio` (16 kHz; an instruction by default)."""
    audio = said(seconds) if audio is None else audio
    with av.open(str(path), "w") as c:
        vs = c.add_stream("libvpx", rate=FPS)
        vs.width, vs.height, vs.pix_fmt = W, H, "yuv420p"
        vs.options = {"deadline": "realtime", "cpu-used": "8"}
        aus = c.add_stream("libopus", rate=RATE)
        aus.layout = "mono"
        for k in range(int(seconds * FPS)):
            img = np.full((H, W, 3), (k * 7) % 256, np.uint8)
            for packet in vs.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                c.mux(packet)
        for packet in vs.encode(None):
            c.mux(packet)
        pcm = (np.clip(audio, -1, 1) * 32767).astype(np.int16)
        for i in range(0, len(pcm), 960):
            block = np.pad(pcm[i:i + 960], (0, max(0, 960 - len(pcm[i:i + 960]))))
            frame = av.AudioFrame.from_ndarray(block[None, :], format="s16", layout="mono")
            frame.sample_rate, frame.pts = RATE, i
            for packet in aus.encode(frame):
                c.mux(packet)
        for packet in aus.encode(None):
            c.mux(packet)
    return path


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    return write_webm(tmp_path_factory.mktemp("media") / "good.webm")


def check(video: Path, **kw) -> media_checks.InputReport:
    return media_checks.check_inputs(video, **kw)


def test_a_sound_recording_passes(good):
    assert check(good).warnings == []


def test_a_video_cut_short_is_an_error(good, tmp_path):
    cut = tmp_path / "cut.webm"
    data = good.read_bytes()
    cut.write_bytes(data[: len(data) // 4])
    with pytest.raises(MediaError, match=r"cut\.webm: ends early: \d+ frames \(.* of the 3\.0 s"):
        check(cut)


def test_frame_count_against_the_container(good):
    info = media.probe_video(good)
    fewer = media.VideoInfo(path=good, fps=info.fps, n_frames=info.n_frames - 10,
                            width=info.width, height=info.height)
    report = media_checks.InputReport()
    media_checks.check_video(good, fewer, report)
    assert len(report.warnings) == 1
    assert report.warnings[0].startswith(f"{good}: {info.n_frames - 10} frames decode but the "
                                         f"container declares {info.n_frames}")


def test_audio_shorter_than_the_video_is_a_warning(tmp_path):
    video = write_webm(tmp_path / "short_audio.webm", seconds=3.0, audio=said(1.0))
    [line] = check(video).warnings
    assert line.startswith(f"{video}: audio is 1.") and "shorter than the video (3.0 s)" in line


def test_silence_all_through_is_an_error(tmp_path):
    video = write_webm(tmp_path / "mute.webm", audio=np.zeros(3 * RATE, np.float32))
    with pytest.raises(MediaError, match=r"mute\.webm: audio is silent all through"):
        check(video)


def test_sound_without_a_voice_is_an_error(tmp_path):
    video = write_webm(tmp_path / "hiss.webm", audio=quiet_room(3.0, noise=0.03))  # -30 dBFS
    with pytest.raises(MediaError, match=r"hiss\.webm: no speech in the audio \(3\.0 s of "
                                         r"sound up to -\d+ dBFS, but no voice\)"):
        check(video)


def test_a_quiet_voice_is_not_silence(tmp_path):
    video = write_webm(tmp_path / "quiet.webm", audio=said(3.0, gain=0.05))
    assert media_checks.loudest_window_dbfs(media.read_audio(video), RATE) < -30
    assert check(video).warnings == []


def test_separate_audio_is_the_one_checked(good, tmp_path):
    silent = media.write_wav(tmp_path / "silent.wav", np.zeros(3 * 16000, np.float32), 16000)
    with pytest.raises(MediaError, match=r"silent\.wav: audio is silent all through"):
        check(good, audio=silent)


def n_frames(video: Path) -> int:
    return media.probe_video(video).n_frames


def test_depth_of_the_wrong_length(good, tmp_path):
    depth = tmp_path / "depth.npy"
    np.save(depth, np.full((5, H, W), 800, np.uint16))
    with pytest.raises(MediaError, match=rf"depth\.npy: 5 depth frames, but the video has "
                                         rf"{n_frames(good)}"):
        check(good, depth=depth)


@pytest.mark.parametrize(("values", "dtype", "words"), [
    (0.8, np.float32, r"around 0\.8 are not millimetres \(metres\?\)"),
    (80000, np.uint32, r"around 80000 are not millimetres;"),
    (-5, np.int16, r"negative depths"),
])
def test_depth_in_the_wrong_units(good, tmp_path, values, dtype, words):
    depth = tmp_path / "depth.npy"
    np.save(depth, np.full((n_frames(good), H, W), values, dtype))
    with pytest.raises(MediaError, match=rf"depth\.npy: .*{words}"):
        check(good, depth=depth)


def test_depth_in_millimetres_at_another_aspect_is_a_warning(good, tmp_path):
    depth = tmp_path / "depth.npy"
    np.save(depth, np.full((n_frames(good), 48, 48), 900, np.uint16))
    [line] = check(good, depth=depth).warnings
    assert line.startswith(f"{depth}: depth frames are 48x48, the video 64x48")


def test_depth_not_numpy(good, tmp_path):
    depth = tmp_path / "depth.npy"
    depth.write_bytes(b"not numpy at all")
    with pytest.raises(MediaError, match=r"depth\.npy: not a numpy depth array"):
        check(good, depth=depth)


def intrinsics(tmp_path: Path, **values) -> Path:
    path = tmp_path / "K.json"
    data = {"width": W, "height": H, "fx": 50.0, "fy": 50.0, "cx": 32.0, "cy": 24.0, **values}
    path.write_text(json.dumps(data))
    return path


def test_intrinsics_of_the_video_pass(good, tmp_path):
    assert check(good, intrinsics=intrinsics(tmp_path)).warnings == []


def test_intrinsics_of_another_shape_are_an_error(good, tmp_path):
    with pytest.raises(MediaError, match=r"K\.json: intrinsics are for 640x360 but the video "
                                         r"is 64x48"):
        check(good, intrinsics=intrinsics(tmp_path, width=640, height=360, cx=320, cy=180))


def test_intrinsics_at_another_size_are_scaled_with_a_warning(good, tmp_path):
    [line] = check(good, intrinsics=intrinsics(tmp_path, width=128, height=96,
                                               cx=64, cy=48)).warnings
    assert line == f"{tmp_path / 'K.json'}: intrinsics are for 128x96, the video is 64x48; " \
                   "they are scaled to it"


def test_intrinsics_centre_outside_the_frame(good, tmp_path):
    with pytest.raises(MediaError, match=r"principal point \(500, 24\) lies outside"):
        check(good, intrinsics=intrinsics(tmp_path, cx=500))


def test_truncated_demonstration_through_ites_encode(demos_dir, tmp_path):
    """The issue's case: the first 20 kB of throw.webm encoded 'successfully' to no task."""
    cut = tmp_path / "throw_20k.webm"
    cut.write_bytes((demos_dir / "throw.webm").read_bytes()[:20_000])
    r = subprocess.run([sys.executable, "-m", "ites_agent.cli", "encode", str(cut), "--yes",
                        "--session", str(tmp_path / "s"), "-o", str(tmp_path / "out.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"ites: error: {cut}: ends early: 15 frames (0.5 s) decode of the 23.4 s its container "
        "declares; the file is cut short (an unfinished copy or recording?)"]
    assert not (tmp_path / "out.json").exists() and not (tmp_path / "s").exists()
