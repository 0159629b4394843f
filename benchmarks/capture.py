"""Capture figures: frames dropped while recording at 30 Hz, and audio/video drift over a session.
(Live teaching's figures, the stop-to-prompt delay among them, are `benchmarks/live.py`'s.)

Run: `.venv/bin/python benchmarks/capture.py` (about 4 minutes on 2 cores; timing figures on a
shared machine are noisy: say so when quoting them).

1. Recording at 30 Hz: a demonstration played in real time as a camera (`FileSource`,
   realtime) straight into the `Recorder`, at its own 640x360 and as a 1280x720 copy made here
   (x264, in a temporary folder). Frames the source lost (the reader was late by more than its
   one-second ring), frames the writer's queue dropped, frames repeated to fill gaps, the
   writer's time per frame, and the largest queue.
2. Drift: each whole demonstration played in real time as a camera into the recorder; in the
   recording, the WAV's length against the video's, and the
   offset of the recorded audio against the original track (cross-correlation) near the first
   and near the last instruction: their difference is the drift over the session. With a file
   source both streams come from one clock, so this measures what capture, chunking, the 16 kHz
   timeline and the recorder do to alignment; a device's own clock drift is reported live by
   `AudioClock.drift_s` and cannot be measured without a device.

`--seconds N` sets the length played for (1) (default 20); `--only NAME` runs one
demonstration in (2); `--skip-drift` runs (1) only.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from ites_agent.capture.files import FileSource  # noqa: E402
from ites_agent.capture.recorder import Recorder  # noqa: E402


def demos_dir() -> Path:
    env = os.environ.get("ITES_DEMOS_DIR")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data" / "demos"


def upscale(video: Path, out: Path, seconds: float, size=(1280, 720)) -> Path:
    """The first `seconds` of `video` at `size`, x264 in Matroska (made once)."""
    import av
    import cv2

    from ites_agent.media import iter_frames

    if out.exists():
        return out
    with av.open(str(out), "w") as container:
        stream = container.add_stream("libx264", rate=30)
        stream.width, stream.height = size
        stream.pix_fmt = "yuv420p"
        stream.options = {"preset": "veryfast", "crf": "18"}
        for i, frame in iter_frames(video, 0, int(seconds * 30)):
            vf = av.VideoFrame.from_ndarray(cv2.resize(frame, size, interpolation=cv2.INTER_CUBIC),
                                            format="bgr24")
            vf.pts = i
            for packet in stream.encode(vf):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return out


def record_realtime(video: Path, audio: Path | None, folder: Path,
                    seconds: float | None) -> dict:
    """Play `video` in real time into a recorder, as a camera (frames the reader is late for
    are dropped); the figures of (1)."""
    src = FileSource(video, audio=audio, realtime=True, stop_s=seconds, lossless=False)
    t0 = time.perf_counter()
    with src:
        rec = Recorder.for_source(folder, src)
        with rec:
            for packet in src:
                rec.write(packet)
    result = rec.close()
    wall = time.perf_counter() - t0
    s = result.stats
    return {
        "size": f"{src.frame_size[0]}x{src.frame_size[1]}",
        "frames": result.n_frames,
        "source_dropped": src.dropped,
        "queue_dropped": s.dropped,
        "repeated": s.repeated,
        "write_ms_mean": round(s.write_ms_mean, 1),
        "write_ms_max": round(s.write_ms_max, 1),
        "max_queue": s.max_queue,
        "wall_s": round(wall, 1),
        "mb": round(result.video.stat().st_size / 1e6, 1),
    }


def offset_ms(original: np.ndarray, recorded: np.ndarray, at_s: float, rate: int = 16000,
              window_s: float = 2.0, max_lag_s: float = 0.1) -> float:
    """Lag of `recorded` against `original` around `at_s` (positive: recorded is late), ms."""
    a = int(max(0.0, at_s - window_s / 2) * rate)
    b = a + int(window_s * rate)
    lag = int(max_lag_s * rate)
    ref = original[a:b]
    best, best_k = -np.inf, 0
    for k in range(-lag, lag + 1, 1):
        lo, hi = a + k, b + k
        if lo < 0 or hi > len(recorded):
            continue
        c = float(np.dot(ref, recorded[lo:hi]))
        if c > best:
            best, best_k = c, k
    return 1000.0 * best_k / rate


def drift(original_path: Path, recording, steps: list[dict]) -> dict:
    """Length difference and offsets near the first and the last instruction (3)."""
    from ites_agent.media import read_audio

    original = read_audio(original_path, 16000)
    recorded = read_audio(recording.audio, 16000)
    first = steps[0]["speech_start"] / 30 + 0.3
    last = steps[-1]["speech_start"] / 30 + 0.3
    start = offset_ms(original, recorded, first)
    end = offset_ms(original, recorded, last)
    return {
        "wav_minus_video_ms": round(1000 * (len(recorded) / 16000 - recording.n_frames / recording.fps), 1),
        "wav_minus_original_ms": round(1000 * (len(recorded) - min(len(original), recording.n_frames / recording.fps * 16000)) / 16000, 1),
        "offset_first_ms": start,
        "offset_last_ms": end,
        "drift_ms": end - start,
        "span_s": round(last - first, 1),
    }


def drift_demo(name: str, video: Path, truth: dict, work: Path) -> dict:
    """A whole demonstration played in real time as a camera into the recorder; the drift (2)."""
    from ites_agent.capture.recorder import open_recording

    row = record_realtime(video, None, work / f"whole-{name}", None)
    return {"name": name, "frames": row["frames"], "dropped": row["source_dropped"],
            "drift": drift(video, open_recording(work / f"whole-{name}"), truth["steps"])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=Path, default=demos_dir())
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--only", default=None)
    parser.add_argument("--skip-drift", action="store_true")
    args = parser.parse_args()
    gt_file = args.demos / "ground_truth.json"
    if not gt_file.is_file():
        print(f"no demonstrations in {args.demos} (ground_truth.json missing)", file=sys.stderr)
        return 1
    truth = {v["name"]: v for v in json.loads(gt_file.read_text())["videos"]}
    work = Path(tempfile.mkdtemp(prefix="ites-capture-bench-"))
    try:
        print(f"(1) recording at 30 Hz from a file played in real time, {args.seconds:g} s each "
              f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
        place = args.demos / "place.webm"
        from ites_agent.media import read_audio, write_wav

        wav = write_wav(work / "place.wav", read_audio(place, 48000), 48000)
        big = upscale(place, work / "place-720p.mkv", args.seconds)
        for video, audio in ((place, None), (big, wav)):
            row = record_realtime(video, audio, work / f"rec-{video.stem}", args.seconds)
            print(f"  {row['size']:>9}: {row['frames']} frames, lost by the source "
                  f"{row['source_dropped']}, dropped by the writer {row['queue_dropped']}, "
                  f"repeated {row['repeated']}; writer {row['write_ms_mean']} ms/frame "
                  f"(max {row['write_ms_max']}), queue max {row['max_queue']}, "
                  f"{row['mb']} MB, {row['wall_s']} s")
        if args.skip_drift:
            return 0
        names = [args.only] if args.only else ["place", "shelf", "throw"]
        print("(2) audio/video drift in whole recordings made in real time")
        for name in names:
            row = drift_demo(name, args.demos / truth[name]["file"], truth[name], work)
            d = row["drift"]
            print(f"  {name:6}: {row['frames']} frames ({row['dropped']} lost by the source); "
                  f"WAV - video {d['wav_minus_video_ms']} ms "
                  f"(WAV - original audio {d['wav_minus_original_ms']} ms); offset against the "
                  f"original {d['offset_first_ms']} ms at the first instruction, "
                  f"{d['offset_last_ms']} ms at the last ({d['span_s']} s later): drift "
                  f"{d['drift_ms']} ms")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
