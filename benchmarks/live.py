"""Live teaching rehearsed on the real demonstrations: how soon the agent prompts at a stop.

Each demonstration is replayed as a live camera and microphone (`--source replay:FILE`, real
speed unless --speed), headless, answered by the demonstrator's own voice and "yes" in the
review, exactly as `ites teach --source replay:FILE --headless --replies` runs it. Printed per
demonstration:

- the delay from each annotated stop (ground_truth.json `pause_start`) to the agent's prompt
  (the first `prompt_*` it says in that pause), median and max (aim: median < 0.7 s, max <
  1.2 s on 2 cores), and the stops it never prompted at;
- frames dropped (aim: 0): frames of the recording the stop detector never analysed, i.e.
  those the source lost (`LiveResult.dropped_frames`: the ring overwrote them before the driver
  took them) plus the frame slots the driver found missing (`gap_frames`); a replay is paced by
  its reader (`capture.replay`), so a driver that falls behind makes it wait instead: that is
  not a drop, it is lateness, and it is printed as the lag (how long after a camera would have
  delivered a frame the driver took it, max and 95th percentile) and included in every delay,
  which is measured on the camera's clock. `--drop-late` plays as a camera (frames dropped);
- microphone audio that never reached the driver, seconds (aim: 0);
- the CPU load of the live part (process CPU time over wall time, of one core and of the
  machine) and the load average;
- whether the task sequence equals that of `ites encode --yes` on the same file (computed here
  by the same command, in a subprocess).

Usage: nice -n 10 .venv/bin/python benchmarks/live.py [--demos DIR] [--only NAME] [--speed X]
       [--drop-late]   (about 4 min for the three demonstrations on a quiet 2-core machine)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ites_agent import taskmodel  # noqa: E402
from ites_agent.capture import make_source  # noqa: E402
from ites_agent.config import Settings  # noqa: E402
from ites_agent.drivers.live import Ended, LiveStarted, Prompted  # noqa: E402
from ites_agent.drivers.rehearsal import rehearse  # noqa: E402
from ites_agent.drivers.script import Reply  # noqa: E402
from ites_agent.native_logs import filter_native_stderr  # noqa: E402
from ites_agent.session import Session  # noqa: E402


def demos_dir() -> Path:
    env = os.environ.get("ITES_DEMOS_DIR")
    return Path(env) if env else REPO.parent / "shared" / "data" / "demos"


def encode_sequence(video: Path, work: Path) -> list[str]:
    """The task sequence `ites encode --yes` gives for `video`."""
    out = work / f"{video.stem}-encode.json"
    env = {**os.environ, "ITES_TTS__ENGINE": "none", "HF_HUB_OFFLINE": "1"}
    subprocess.run([str(REPO / ".venv" / "bin" / "ites"), "encode", str(video), "--yes",
                    "-o", str(out), "--session", str(work / f"{video.stem}-encode")],
                   check=True, capture_output=True, env=env)
    return [t.task for t in taskmodel.read(out).tasks]


def cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def live_run(name: str, video: Path, truth: dict, speed: float, work: Path,
             drop_late: bool = False) -> dict:
    """One demonstration rehearsed live; its figures."""
    settings = Settings()
    settings.tts.engine = "none"
    session = Session.create(work / f"{name}-live")
    marks: dict[str, tuple[float, float]] = {}

    def on_event(event) -> None:
        if isinstance(event, LiveStarted):
            marks["start"] = (time.monotonic(), cpu_s())
        elif isinstance(event, Ended) and "end" not in marks:
            marks["end"] = (time.monotonic(), cpu_s())

    source = make_source(f"replay:{video}", settings, speed=speed, lossless=not drop_late)
    out = work / f"{name}-live.json"
    with source:
        result = rehearse(source, session, [Reply(say="yes", repeat=True)], output=out,
                          settings=settings, on_event=on_event)
    fps = float(truth.get("fps") or 30.0)
    prompts = result.live.of(Prompted)
    delays, missed = [], []
    for step in truth["steps"]:
        if step["pause_start"] == 0:
            continue  # the opening stretch: asked for before anything moved
        start, end = step["pause_start"] / fps, (step["pause_end"] + 1) / fps
        hits = [p for p in prompts if start - 0.5 <= p.t_s <= end]
        if hits:
            delays.append(hits[0].t_s - start)
        else:
            missed.append(step["pause_start"])
    (t0, c0), (t1, c1) = marks["start"], marks.get("end", (time.monotonic(), cpu_s()))
    wall = max(1e-6, t1 - t0)
    sequence = [t.task for t in taskmodel.read(out).tasks] if out.is_file() else []
    return {
        "delays": delays, "missed": missed, "prompts": len(prompts),
        "frames_dropped": result.live.dropped_frames + result.live.gap_frames,
        "lag_max": max(result.live.lags_s, default=0.0),
        "lag_p95": float(np.percentile(result.live.lags_s, 95)) if result.live.lags_s else 0.0,
        "load": os.getloadavg()[0],
        "audio_dropped_s": result.live.dropped_audio_s,
        "cpu_one_core": (c1 - c0) / wall, "cpu_machine": (c1 - c0) / wall / (os.cpu_count() or 1),
        "wall_s": wall, "sequence": sequence, "code": result.code,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=Path, default=demos_dir())
    parser.add_argument("--only", default=None)
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--drop-late", action="store_true",
                        help="play as a camera: drop the frames the driver is too late for")
    args = parser.parse_args()
    filter_native_stderr()  # MediaPipe's log lines (the review's skills) off the figures
    gt = args.demos / "ground_truth.json"
    if not gt.is_file():
        print(f"no demonstrations in {args.demos} (ground_truth.json missing)", file=sys.stderr)
        return 1
    truth = {v["name"]: v for v in json.loads(gt.read_text())["videos"]}
    names = [args.only] if args.only else ["place", "shelf", "throw"]
    work = Path(tempfile.mkdtemp(prefix="ites-live-bench-"))
    print(f"live teaching rehearsed at speed {args.speed:g} (whisper, no speaker); "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start")
    all_delays: list[float] = []
    began = time.monotonic()
    try:
        for name in names:
            video = args.demos / truth[name]["file"]
            row = live_run(name, video, truth[name], args.speed, work, args.drop_late)
            batch = encode_sequence(video, work)
            d = np.array(row["delays"]) if row["delays"] else np.array([np.nan])
            all_delays += row["delays"]
            same = "yes" if row["sequence"] == batch else f"NO (live {row['sequence']})"
            missed = f", no prompt at frames {row['missed']}" if row["missed"] else ""
            print(f"  {name:6}: stop->prompt median {np.nanmedian(d):.2f} s, max "
                  f"{np.nanmax(d):.2f} s over {len(row['delays'])} stops{missed} "
                  f"({', '.join(f'{x:.2f}' for x in row['delays'])})\n"
                  f"          frames dropped {row['frames_dropped']}, audio dropped "
                  f"{row['audio_dropped_s']:.3f} s; lag max {row['lag_max']:.2f} s (p95 "
                  f"{row['lag_p95']:.2f} s); CPU {100 * row['cpu_one_core']:.0f}% of a "
                  f"core ({100 * row['cpu_machine']:.0f}% of the machine) over "
                  f"{row['wall_s']:.1f} s, load average {row['load']:.1f}\n"
                  f"          sequence equals encode --yes: {same}", flush=True)
        if all_delays:
            print(f"  all   : stop->prompt median {np.median(all_delays):.2f} s, max "
                  f"{np.max(all_delays):.2f} s over {len(all_delays)} stops (aim: median < 0.7 s,"
                  f" max < 1.2 s); load average {os.getloadavg()[0]:.1f} at the end; "
                  f"{time.monotonic() - began:.0f} s in all")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
