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


def run_one(video: Path, out_dir: Path) -> tuple[dict, float, float, str]:
    """Encode in a child process; returns (task model, wall s, peak RSS MB, stderr)."""
    out = out_dir / f"{video.stem}.json"
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "ites_agent.cli", "encode", str(video), "--yes", "-o", str(out),
         "--session", str(out_dir / f"{video.stem}-session")],
        capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if proc.returncode != 0:
        raise SystemExit(f"encode failed on {video}:\n{proc.stderr}")
    return json.loads(out.read_text()), wall, max(peak, before) / 1024, proc.stderr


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
            model, wall, peak_mb, stderr = run_one(args.demos / video["file"], Path(tmp))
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
                  f"(x{duration / wall:.2f} real time), peak RSS {peak_mb:.0f} MB")
    print("ALL EXACT" if all_ok else "SOME SEQUENCES WRONG")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
