"""Faults tally (issue 16): kills survived, inputs fuzzed, decisions lost, files not private.

Run: `.venv/bin/python benchmarks/faults.py` (about 3-5 minutes on 2 cores; `--quick` leaves
out the kills of the review and of stage 2 on throw.webm, which need whisper and MediaPipe).

What it does, with real processes and the real demonstration:
  kills     `kill -9` of a process saving a session (`--writes` rounds, each after a different
            number of acknowledged decisions; how many landed in the middle of a write is
            counted from the temp file left behind), and of the terminal review of throw.webm
            after its Nth saved decision, then of the resumed run after stage 2's first saved
            step, then a last resume to the end. A kill is survived when the session reopens
            (taking over the dead process's lock) with every decision acknowledged before it.
  fuzzed    the property tests of tests/test_faults_fuzz.py run with `--examples` examples each
            (reply parser, session loader, task-model writer); every example counted.
  damaged   the first 20 kB, 100 kB, half and 90 % of throw.webm, and a silent copy: each must
            be refused in one line by the media checks.
  private   every file and folder of every session made above, checked for 700/600.

The scenarios are the kill tests' own helpers (tests/test_faults_kill.py), not a copy.
The machine is shared: the durations printed are indications only.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
sys.path.insert(0, str(REPO_ROOT / "tests"))

DEFAULT_DEMOS = REPO_ROOT.parent / "shared" / "data" / "demos"


def writer_kills(work: Path, rounds: int) -> dict:
    """`rounds` kills of a process saving decisions, each while its next save is written."""
    import test_faults_kill as k

    from ites_agent.session import Session

    out = {"kills": 0, "survived": 0, "mid_write": 0, "lost": 0, "acknowledged": 0}
    for n in range(rounds):
        root = work / f"writer-{n}"
        acknowledged, saved, mid = k.kill_writer(root, target=2 + n)
        reopened = Session.open(root, lock=True)
        reopened.close()
        out["kills"] += 1
        out["mid_write"] += mid
        out["acknowledged"] += acknowledged
        lost = max(0, acknowledged - len(reopened.state.decisions))
        out["lost"] += lost
        out["survived"] += lost == 0 and saved == len(reopened.state.decisions)
    return out


def review_kills(work: Path, demos: Path) -> dict:
    """The review and stage 2 of throw.webm, each killed, then finished by a last resume."""
    import subprocess

    import test_faults_kill as k

    from ites_agent.session import Session

    out = {"kills": 0, "survived": 0, "lost": 0, "acknowledged": 0}
    stage1 = k.make_stage1(demos / "throw.webm", work / "throw-stage1")
    for n_before_kill in (1, 2):
        root = k.review_copy(stage1, work / f"review-{n_before_kill}")
        review = k.ites("encode", "--resume", str(root), stdin=subprocess.PIPE)
        review.stdin.write("y\n" * n_before_kill)
        review.stdin.flush()
        before = k.wait_for(root, review, lambda d, n=n_before_kill: len(d["decisions"]) == n,
                            f"decision {n_before_kill}")
        k.kill(review)
        out["kills"] += 1
        out["acknowledged"] += n_before_kill
        after = Session.open(root, lock=True)
        after.close()
        kept = [(d.kind, d.at) for d in after.state.decisions]
        wanted = [(d["kind"], d["at"]) for d in before["decisions"]]
        lost = sum(1 for d in wanted if d not in kept)
        out["lost"] += lost
        out["survived"] += lost == 0

        resumed = k.ites("encode", "--resume", str(root), stdin=subprocess.PIPE)
        resumed.stdin.write("y\n" * (len(k.IGNORED) - n_before_kill))
        resumed.stdin.flush()
        mid = k.wait_for(root, resumed, lambda d: len(d["extra"].get("skills", {})) >= 1,
                         "stage 2's first step")
        k.kill(resumed)
        out["kills"] += 1
        out["acknowledged"] += len(mid["decisions"])
        final = k.ites("encode", "--resume", str(root), "--yes")
        _stdout, err = final.communicate(timeout=k.DEADLINE_S)
        done = k.state(root)
        lost = sum(1 for d in mid["decisions"] if d not in done["decisions"])
        skills_kept = all(done["extra"]["skills"].get(key) == v
                          for key, v in mid["extra"]["skills"].items())
        out["lost"] += lost
        out["survived"] += final.returncode == 0 and lost == 0 and skills_kept \
            and done["stage"] == "encoded"
        if final.returncode:
            print(f"  resume failed: {err.strip().splitlines()[-1:]}", file=sys.stderr)
    return out


def fuzz(examples: int) -> dict:
    """The property tests run with `examples` examples each; every example counted."""
    os.environ["ITES_FUZZ_EXAMPLES"] = str(examples)
    import test_faults_fuzz as f

    counts = {}
    for name in ("test_the_reply_parser_takes_any_text",
                 "test_the_session_loader_refuses_damage_in_one_line_and_never_writes",
                 "test_the_task_model_writer_emits_schema_valid_strict_json"):
        test = getattr(f, name)
        inner = test.hypothesis.inner_test
        seen = [0]

        def counted(*args, _inner=inner, _seen=seen, **kwargs):
            _seen[0] += 1
            return _inner(*args, **kwargs)

        test.hypothesis.inner_test = counted
        failed = None
        try:
            test()
        except BaseException as exc:  # noqa: BLE001 - a failed property is a figure to print
            failed = f"{exc.__class__.__name__}: {str(exc).splitlines()[0][:160]}"
        counts[name.removeprefix("test_the_")] = {"examples": seen[0], "failed": failed}
    return counts


def damaged_inputs(work: Path, demos: Path) -> dict:
    """Cut copies of throw.webm and a silent track: each must be refused in one line."""
    import numpy as np

    from ites_agent import media, media_checks
    from ites_agent.errors import MediaError

    data = (demos / "throw.webm").read_bytes()
    cases = {f"first {n // 1000} kB": data[:n] for n in (20_000, 100_000)}
    cases |= {"first half": data[: len(data) // 2], "first 90 %": data[: len(data) * 9 // 10]}
    out = {"cases": 0, "refused_in_one_line": 0, "missed": []}
    for name, blob in cases.items():
        path = work / f"cut-{name.replace(' ', '_')}.webm"
        path.write_bytes(blob)
        out["cases"] += 1
        try:
            media_checks.check_inputs(path)
            out["missed"].append(name)
        except MediaError as exc:
            out["refused_in_one_line"] += "\n" not in str(exc)
    silent = media.write_wav(work / "silent.wav", np.zeros(16000 * 23, np.float32), 16000)
    out["cases"] += 1
    try:
        media_checks.check_inputs(demos / "throw.webm", audio=silent)
        out["missed"].append("silent audio")
    except MediaError as exc:
        out["refused_in_one_line"] += "\n" not in str(exc)
    return out


def main() -> None:
    """Run everything, print the report (JSON), the tally (one JSON line) and a table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demos", type=Path, default=DEFAULT_DEMOS)
    ap.add_argument("--writes", type=int, default=12, help="writer kill rounds")
    ap.add_argument("--examples", type=int, default=300, help="examples per fuzzed property")
    ap.add_argument("--quick", action="store_true", help="no kills of the real review/stage 2")
    args = ap.parse_args()

    from ites_agent.private_files import not_private

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ites-faults-") as tmp:
        work = Path(tmp)
        report: dict = {"writer": writer_kills(work, args.writes)}
        have_demos = (args.demos / "throw.webm").is_file()
        if have_demos and not args.quick:
            report["review_and_stage2"] = review_kills(work, args.demos)
        if have_demos:
            report["damaged_inputs"] = damaged_inputs(work, args.demos)
        report["fuzz"] = fuzz(args.examples)
        sessions = [p for p in work.iterdir() if (p / "session.json").is_file()]
        report["private"] = {"sessions": len(sessions),
                             "files": sum(1 for s in sessions for _ in s.rglob("*")),
                             "not_private": [str(p) for s in sessions for p in not_private(s)]}
    kills = [v for k, v in report.items() if k in ("writer", "review_and_stage2")]
    tally = {
        "kills_survived": f"{sum(v['survived'] for v in kills)}/{sum(v['kills'] for v in kills)}",
        "kills_mid_write": report["writer"]["mid_write"],
        "inputs_fuzzed": sum(v["examples"] for v in report["fuzz"].values()),
        "fuzz_failures": sum(v["failed"] is not None for v in report["fuzz"].values()),
        "decisions_lost": sum(v["lost"] for v in kills),
        "files_not_private": len(report["private"]["not_private"]),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if "damaged_inputs" in report:
        d = report["damaged_inputs"]
        tally["damaged_inputs_refused"] = f"{d['refused_in_one_line']}/{d['cases']}"
    print(json.dumps(report, indent=2))
    print(json.dumps(tally))
    for key, value in tally.items():
        print(f"{key:>24}: {value}", file=sys.stderr)


if __name__ == "__main__":
    main()
