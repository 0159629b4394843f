"""Batch throughput: `ites batch` on the local process pool and on Ray, 1 and 2 workers.

Each mode encodes the same recordings into a fresh output folder (nothing skipped) through
`run_batch`, the function `ites batch` runs; it prints wall time, recordings per minute, the
speed-up over the same runner with one worker, and whether every mode wrote the same task
models. The recordings are the three real demonstrations plus `--copies` byte copies under other
names (so two workers have an even share), encoded in full.

    .venv/bin/python benchmarks/batch.py [--demos DIR] [--only place,shelf,throw] [--copies 1]
        [--modes local:1,local:2,ray:1,ray:2]
    .venv/bin/python benchmarks/batch.py --ray-address auto --modes ray:2,ray:8,ray:32

On a real cluster (`ray start --head` on one node, `ray start --address HEAD:6379` on the
others; this package installed in the same environment on every node, the recordings and
`--out` on a file system every node sees at the same path) pass `--ray-address auto` (on a
node of the cluster) or `--ray-address ray://HEAD:10001`, and `--out` on that shared folder.
Ray's own start-up is timed apart from the batch (a cluster is started once per benchmark).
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

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ites_agent.batch import expand_inputs, make_runner, run_batch  # noqa: E402
from ites_agent.config import load_settings  # noqa: E402


def recordings(demos: Path, names: list[str], copies: int, folder: Path) -> list[Path]:
    """The demonstrations named, and `copies` of them under other names."""
    found = [demos / f"{n}.webm" for n in names]
    missing = [p for p in found if not p.is_file()]
    if missing:
        raise SystemExit(f"benchmarks/batch.py: {missing[0]}: not found (give --demos DIR)")
    for i in range(copies):
        src = found[i % len(names)]
        dest = folder / f"{src.stem}-copy{i + 1}{src.suffix}"
        shutil.copyfile(src, dest)
        found.append(dest)
    return found


def run_mode(mode: str, videos: list[Path], out: Path, ray_address: str | None,
             settings) -> dict:
    """One mode ("local:N" or "ray:N"): a fresh output folder, every recording encoded."""
    runner_name, workers = mode.split(":")
    startup = 0.0
    if runner_name == "ray":
        import ray  # deferred: only the Ray modes need it

        t0 = time.perf_counter()
        if ray_address:
            ray.init(address=ray_address, log_to_driver=False)
        else:
            ray.init(num_cpus=int(workers), log_to_driver=False)
        startup = time.perf_counter() - t0
    try:
        runner = make_runner(runner_name, int(workers), ray_address)
        report = run_batch(expand_inputs([str(v) for v in videos]), out, settings, runner,
                           retries=0)
    finally:
        if runner_name == "ray":
            ray.shutdown()
    failed = [r for r in report.results if r.status != "done"]
    if failed:
        raise SystemExit(f"{mode}: {Path(failed[0].video).name}: {failed[0].error}")
    return {
        "mode": mode, "workers": int(workers), "recordings": len(videos),
        "seconds": round(report.seconds, 1), "startup_s": round(startup, 1),
        "per_minute": round(60 * len(videos) / report.seconds, 2),
        "job_seconds": [r.seconds for r in report.results],
        "models": {Path(r.video).name: Path(r.taskmodel).read_text() for r in report.results},
    }


def main() -> int:
    """Run every mode asked for and print the table."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", type=Path, default=REPO.parent / "shared" / "data" / "demos")
    parser.add_argument("--only", default="place,shelf,throw",
                        help="Which demonstrations (comma-separated).")
    parser.add_argument("--copies", type=int, default=1)
    parser.add_argument("--modes", default="local:1,local:2,ray:1,ray:2")
    parser.add_argument("--ray-address", default=None,
                        help="A running cluster (auto, ray://HEAD:10001); else a local one.")
    parser.add_argument("--out", type=Path, default=None,
                        help="Where the outputs go (on a cluster: a shared folder).")
    args = parser.parse_args()
    os.environ.setdefault("GLOG_minloglevel", "2")
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    settings = load_settings()
    work = Path(tempfile.mkdtemp(prefix="ites-batch-bench-", dir=args.out))
    videos = recordings(args.demos, args.only.split(","), args.copies, work)
    print(f"{len(videos)} recordings ({', '.join(v.name for v in videos)}); "
          f"{os.cpu_count()} CPUs on this machine", flush=True)
    rows = []
    for mode in args.modes.split(","):
        row = run_mode(mode, videos, work / mode.replace(":", "-"), args.ray_address, settings)
        rows.append(row)
        print(f"  {mode:<8} {row['seconds']:7.1f} s  {row['per_minute']:5.2f} rec/min"
              f"  (Ray start-up {row['startup_s']:.1f} s)" if row["startup_s"] else
              f"  {mode:<8} {row['seconds']:7.1f} s  {row['per_minute']:5.2f} rec/min", flush=True)
    print("\nmode      workers  wall s  rec/min  speed-up vs 1 worker  same task models")
    reference = rows[0]["models"]
    for row in rows:
        one = next((r for r in rows if r["mode"].split(":")[0] == row["mode"].split(":")[0]
                    and r["workers"] == 1), None)
        speedup = f"{one['seconds'] / row['seconds']:.2f}x" if one else "-"
        same = "yes" if row["models"] == reference else "NO"
        print(f"{row['mode']:<9} {row['workers']:>7} {row['seconds']:7.1f} {row['per_minute']:8.2f}"
              f"  {speedup:>20}  {same:>16}")
    print(json.dumps([{k: v for k, v in r.items() if k != "models"} for r in rows]))
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
