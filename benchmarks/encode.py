"""End-to-end figures: `ites encode --yes` on the real demonstrations, offline.

Prints, per demonstration, what was heard and recognized per step beside the annotation, whether
the task sequence equals the annotated labels exactly, wall time against the video's duration,
and the peak memory of the encoding process (its own child, so the figure is the encoder's).

    .venv/bin/python benchmarks/encode.py [--demos DIR] [--only place,shelf]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def run_one(video: Path, out_dir: Path) -> tuple[dict, float, float, float, dict[str, float]]:
    """Encode in a child process; returns (task model, wall s, CPU s, peak RSS MB, stages).

    `stages`: seconds from the session's creation to each stage's end, from its log.
    """
    out = out_dir / f"{video.stem}.json"
    session = out_dir / f"{video.stem}-session"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "ites_agent.cli", "encode", str(video), "--yes", "-o", str(out),
         "--session", str(session)],
        capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"encode failed on {video}:\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    peak = max(after.ru_maxrss, before.ru_maxrss) / 1024
    return json.loads(out.read_text()), wall, cpu, peak, stage_times(session / "log.jsonl")


def stage_times(log: Path) -> dict[str, float]:
    """Seconds (whole, as logged) from the session's creation to the end of each stage."""
    from datetime import datetime

    events = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    start = datetime.fromisoformat(events[0]["at"])
    return {e["stage"]: (datetime.fromisoformat(e["at"]) - start).total_seconds()
            for e in events if e.get("event") == "stage"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos", type=Path, default=REPO.parent / "shared" / "data" / "demos")
    parser.add_argument("--only", default="")
    args = parser.parse_args()
    gt = json.loads((args.demos / "ground_truth.json").read_text())
    wanted = set(filter(None, args.only.split(",")))
    all_ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for video in gt["videos"]:
            if wanted and video["name"] not in wanted:
                continue
            model, wall, cpu, peak_mb, stages = run_one(args.demos / video["file"], Path(tmp))
            tasks = [t for t in model["task_models"] if t["_task"] != "END"]
            got = [t["_task"] for t in tasks]
            want = [s["label"] for s in video["steps"]]
            ok = got == want
            all_ok &= ok
            duration = video["n_frames"] / video["fps"]
            print(f"== {video['name']}: sequence {'EXACT' if ok else 'WRONG'} "
                  f"({len(got)} tasks, {len(want)} annotated)")
            for i in range(max(len(got), len(want))):
                step = video["steps"][i] if i < len(want) else {}
                task = tasks[i] if i < len(got) else {}
                obj = (task.get("target_object_name") or {}).get("value")
                print(f"  {i + 1}. heard {task.get('_verbal_input')!r:34} -> "
                      f"{task.get('_task', '-'):7} obj={obj!s:6} | annotated "
                      f"{step.get('sentence', step.get('text'))!r} {step.get('label', '-')}")
            print(f"  wall {wall:.1f} s for {duration:.1f} s of video "
                  f"(x{duration / wall:.2f} real time), CPU {cpu:.1f} s, "
                  f"peak RSS {peak_mb:.0f} MB")
            print("  stages end at (s after the session was made): " + ", ".join(
                f"{k} {v:.0f}" for k, v in stages.items()))
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs (timings rise with it)")
    print("ALL EXACT" if all_ok else "SOME SEQUENCES WRONG")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
