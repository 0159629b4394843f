"""Start-up time of the `ites` command (`ites --help`, `ites encode --help`, `ites schema`) and
of the app's first screen.

Each command runs RUNS times (after one warm-up run) as a fresh process; the figures are the
median wall seconds and the median CPU seconds (user + system of the finished child, from
`resource.getrusage`), with min and max. CPU seconds move less than wall seconds on a loaded
machine, so compare those. The command line must not get slower: stage modules are imported
inside the commands (see the docstring of ites_agent/cli.py).

`app first screen`: a fresh process imports the app, opens a small saved session (five
segments, no video) on the review screen at 80x24 (Textual headless, no model warm-up) and
stops when the first question is on screen: what `ites review SESSION` costs before the user
sees anything, over SSH too.

Run: .venv/bin/python benchmarks/startup.py [RUNS] [--before DIR]
(`--before DIR`: also time the `ites_agent` package found in DIR, e.g. an older commit's
`git archive HEAD ites_agent | tar -x -C DIR`, alternating with this one.)
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = ROOT / ".venv" / "bin" / "python"
ITES = ROOT / ".venv" / "bin" / "ites"
COMMANDS = (("--help",), ("encode", "--help"), ("schema",))

#: The child that opens the app on a saved session and ends at its first screen.
FIRST_SCREEN = """
import asyncio, sys
from ites_agent.session import Session
from ites_agent.tui.app import ItesApp

async def first_screen():
    app = ItesApp(session=Session.open(sys.argv[1]), start_view="review", cursor_blink=False,
                  warm=False, load_frames=False)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        assert app.manager is not None and app.manager.question is not None, "no question"

asyncio.run(first_screen())
"""


def _session() -> Path:
    """A small saved session (the tests' five place-like segments, no video)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from dialogue_support import make_session

    root = Path(tempfile.mkdtemp(prefix="ites-startup-")) / "session"
    make_session(root)
    return root


def run_once(argv: tuple[str, ...], path: str | None = None) -> tuple[float, float]:
    """(wall, cpu) seconds of one run of `argv` (`path`: put first on PYTHONPATH)."""
    env = dict(os.environ)
    if path:
        env["PYTHONPATH"] = path
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True, env=env, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _line(name: str, runs: list[tuple[float, float]]) -> str:
    walls, cpus = zip(*runs, strict=True)
    return (f"{name:<27} cpu {statistics.median(cpus):.3f} s [{min(cpus):.3f}-{max(cpus):.3f}]"
            f"   wall {statistics.median(walls):.3f} s [{min(walls):.3f}-{max(walls):.3f}]")


def main() -> None:
    """Time each command RUNS times (alternating with `--before`'s package) and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="?", type=int, default=10)
    parser.add_argument("--before", help="a folder holding an older ites_agent package")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} (1 min); {args.runs} runs each, "
          "median [min-max]")
    session = str(_session())
    trees = [("", None)] + ([("before ", args.before)] if args.before else [])
    cases = [(f"ites {' '.join(a)}", (str(ITES), *a)) for a in COMMANDS]
    cases.append(("app first screen", (str(PYTHON), "-c", FIRST_SCREEN, session)))
    for name, argv in cases:
        results: dict[str, list[tuple[float, float]]] = {label: [] for label, _ in trees}
        for _label, path in trees:
            run_once(argv, path)  # warm-up: the file cache, not the figure
        for _ in range(args.runs):
            for label, path in trees:
                results[label].append(run_once(argv, path))
        for label, _ in trees:
            print(_line(label + name, results[label]))


if __name__ == "__main__":
    main()
