"""Start-up time of the `ites` command: `ites --help` and `ites encode --help`.

Each command runs RUNS times (after one warm-up run) as a fresh process; the figures are the
median wall seconds and the median CPU seconds (user + system of the finished child, from
`resource.getrusage`), with min and max. CPU seconds move less than wall seconds on a loaded
machine, so compare those. The command line must not get slower: stage modules are imported
inside the commands (see the docstring of ites_agent/cli.py).

Run: .venv/bin/python benchmarks/startup.py [RUNS]
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ITES = ROOT / ".venv" / "bin" / "ites"
COMMANDS = (("--help",), ("encode", "--help"), ("schema",))


def run_once(args: tuple[str, ...]) -> tuple[float, float]:
    """(wall, cpu) seconds of one `ites ARGS` run."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([str(ITES), *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    """Time each command RUNS times and print the figures."""
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    print(f"load average {os.getloadavg()[0]:.2f} (1 min); {runs} runs each, median [min-max]")
    for args in COMMANDS:
        run_once(args)  # warm-up: the file cache, not the figure
        walls, cpus = zip(*(run_once(args) for _ in range(runs)), strict=True)
        print(f"ites {' '.join(args):<14} cpu {statistics.median(cpus):.3f} s "
              f"[{min(cpus):.3f}-{max(cpus):.3f}]   wall {statistics.median(walls):.3f} s "
              f"[{min(walls):.3f}-{max(walls):.3f}]")


if __name__ == "__main__":
    main()
