"""`kill -9` of real `ites` processes: every decision made before the kill is there afterwards.

Deterministic, not timed: each kill waits for the session file to show the state it is meant
to interrupt (the Nth decision saved, the first step's skill parameters saved, the Nth write
acknowledged) by polling the file, never by sleeping a guessed time. A session file is written
by rename, so every poll reads a whole one.

The review is `ites encode --resume` without `--yes` (the terminal prompts, answered on a pipe
that stays open, so the process waits at the next question when it is killed). Stage 1 of
throw.webm, the shortest demonstration, is made once for the module in its own process.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jsonschema
import pytest

from ites_agent import taskmodel
from ites_agent.private_files import not_private
from ites_agent.session import SESSION_FILE, Session

REPO = Path(__file__).resolve().parent.parent
POLL_S = 0.02
DEADLINE_S = 300.0
IGNORED = (1, 2, 6)
"""Segments the review proposes to ignore (the approach, the grasp, the retreat of throw.webm):
three decisions, and a stage 2 of three steps, enough to kill in the middle of."""


def ites(*args: str, **kw) -> subprocess.Popen:
    env = {**os.environ, "ITES_TTS__ENGINE": "none"}
    return subprocess.Popen([sys.executable, "-m", "ites_agent.cli", *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def state(root: Path) -> dict:
    return json.loads((root / SESSION_FILE).read_text(encoding="utf-8"))


def wait_for(root: Path, proc: subprocess.Popen, done, what: str) -> dict:
    """Poll session.json until `done(state)`; fail with the process's stderr if it exits."""
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        data = state(root)
        if done(data):
            return data
        if proc.poll() is not None:
            pytest.fail(f"process ended (rc {proc.returncode}) before {what}: "
                        f"{proc.stderr.read()[-2000:]}")
        time.sleep(POLL_S)
    pytest.fail(f"timed out waiting for {what}")


def kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL


def make_stage1(video: Path, root: Path) -> Path:
    """Stage 1 of `video` (segments, clips, transcripts) in `root`, in a process of its own."""
    code = textwrap.dedent(f"""
        from pathlib import Path
        from ites_agent import pipeline
        from ites_agent.config import load_settings
        settings = load_settings()
        s = pipeline.open_or_create_session(Path({str(video)!r}),
                                            session_dir=Path({str(root)!r}), settings=settings)
        pipeline.run_stage1(s, settings)
    """)
    env = {**os.environ, "ITES_PERCEPTION__PREFETCH": "false"}
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr[-2000:]
    return root


@pytest.fixture(scope="module")
def stage1(demos_dir, tmp_path_factory) -> Path:
    return make_stage1(demos_dir / "throw.webm", tmp_path_factory.mktemp("kill") / "throw-stage1")


def review_copy(stage1: Path, dest: Path) -> Path:
    """A copy of stage 1 whose review proposes to ignore the segments in IGNORED."""
    shutil.copytree(stage1, dest)
    s = Session.open(dest)
    assert len(s.state.segments) >= max(IGNORED)
    for seg in s.state.segments:
        seg.proposal, seg.proposal_reason = (
            ("ignore", "no step of the operation") if seg.index in IGNORED else (None, None))
    s.save()
    return dest


def decisions(data: dict) -> list[tuple]:
    return [(d["kind"], json.dumps(d["args"], sort_keys=True), d["at"])
            for d in data["decisions"]]


def test_kill_during_review_then_during_stage2_loses_no_decision(stage1, tmp_path):
    root = review_copy(stage1, tmp_path / "s")

    # 1. the terminal review, killed once two of its three decisions are saved
    review = ites("encode", "--resume", str(root), "-o", str(tmp_path / "out.json"),
                  stdin=subprocess.PIPE)
    review.stdin.write("y\ny\n")  # two answers; the third question waits on the open pipe
    review.stdin.flush()
    two = wait_for(root, review, lambda d: len(d["decisions"]) == 2, "the 2nd decision")

    # a second process on the same session is refused in one line while the first works
    second = ites("encode", "--resume", str(root), "--yes")
    out, err = second.communicate(timeout=120)
    assert second.returncode == 1, err
    assert err.strip().splitlines() == [
        f"ites: error: {root}: in use by another ites process (pid {review.pid}); close it "
        "there first (two at once would overwrite each other's decisions)"]
    kill(review)
    after_kill = state(root)
    assert decisions(after_kill) == decisions(two)
    assert [s["state"] for s in after_kill["segments"]][:2] == ["ignored", "ignored"]

    # 2. resumed (the stale lock is taken over): the third question, then stage 2, killed
    #    once the first step's skill parameters are saved
    resumed = ites("encode", "--resume", str(root), "-o", str(tmp_path / "out.json"),
                   stdin=subprocess.PIPE)
    resumed.stdin.write("y\n")
    resumed.stdin.flush()
    mid = wait_for(root, resumed, lambda d: len(d["extra"].get("skills", {})) >= 1,
                   "the first step's skill parameters")
    kill(resumed)
    mid = state(root)
    assert mid["stage"] == "recognized", "the kill came after stage 2 had finished"
    assert decisions(mid)[:2] == decisions(two) and len(mid["decisions"]) == 3
    skills_before = dict(mid["extra"]["skills"])

    # 3. resumed again: stage 2 finishes; nothing decided or extracted before is redone
    final = ites("encode", "--resume", str(root), "--yes", "-o", str(tmp_path / "out.json"))
    out, err = final.communicate(timeout=DEADLINE_S)
    assert final.returncode == 0, err[-2000:]
    done = state(root)
    assert done["stage"] == "encoded"
    assert decisions(done) == decisions(mid)
    assert {k: done["extra"]["skills"][k] for k in skills_before} == skills_before
    assert [s["index"] for s in done["segments"] if s["state"] == "ignored"] == list(IGNORED)
    model = json.loads(Path(json.loads(out)["taskmodel"]).read_text())
    jsonschema.validate(model, taskmodel.json_schema())
    assert len(model["task_models"]) == 1 + len(done["segments"]) - len(IGNORED)
    assert not list(root.rglob(".*.tmp")) and not_private(root) == []


WRITER = textwrap.dedent("""
    import sys
    from ites_agent import editing
    from ites_agent.session import Inputs, SegmentRecord, Session
    root = sys.argv[1]
    s = Session.create(root, Inputs(video="/x/v.webm"), lock=True)
    s.state.fps, s.state.n_frames = 30.0, 30 * 300
    s.state.segments = [SegmentRecord(index=i + 1, start_frame=30 * i, end_frame=30 * i + 29,
                                      start_s=float(i), end_s=i + 0.97,
                                      transcript="Grasp the cup and bring it. " * 8)
                        for i in range(300)]  # each decision keeps a copy: saves grow to ~2 MB
    s.save()
    n = 0
    while True:
        i = n % 300 + 1
        (editing.keep if s.segment(i).state == "ignored" else editing.ignore)(s, i)
        n += 1
        print(n, flush=True)  # acknowledged: the decision is saved
""")


def kill_writer(root: Path, target: int) -> tuple[int, int, bool]:
    """Run WRITER on `root`, kill it once `target` decisions are acknowledged.

    Returns (acknowledged, decisions in the session file after the kill, whether a temp file
    showed that the kill came in the middle of a write).
    """
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(root)], cwd=REPO,
                            stdout=subprocess.PIPE, text=True)
    acknowledged = 0
    while acknowledged < target:
        line = proc.stdout.readline()
        assert line, "the writer ended early"
        acknowledged = int(line)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:  # the next save's temp file: the kill lands mid-write
        with os.scandir(root) as entries:
            if any(e.name.endswith(".tmp") for e in entries):
                break
    kill(proc)
    mid_write = bool(list(root.glob(".*.tmp")))
    return acknowledged, len(state(root)["decisions"]), mid_write


def test_kill_during_writes_leaves_a_whole_file_with_every_acknowledged_decision(tmp_path):
    mid_writes = 0
    for round_ in range(6):
        root = tmp_path / f"w{round_}"
        acknowledged, saved, mid_write = kill_writer(root, target=3 + 2 * round_)
        mid_writes += mid_write
        assert saved >= acknowledged  # state() parsed it: never half a file
        lines = (root / "log.jsonl").read_text(encoding="utf-8").splitlines()
        assert all(json.loads(x) for x in lines)  # every log line whole
        again = Session.open(root, lock=True)  # takes the dead writer's lock, clears its temp
        assert len(again.state.decisions) == saved
        assert not list(root.glob(".*.tmp"))
    assert mid_writes >= 1, "no kill landed while a temp file was being written"


def test_ctrl_c_while_stage_1_works_is_one_line_and_the_session_goes_on(demos_dir, tmp_path):
    """SIGINT (ctrl+c) while the recording is segmented and heard on worker threads: one line
    that says how to go on, exit 130. The KeyboardInterrupt used to unwind the main thread
    under the hearing thread's whisper model and the decoders, and the process ended in a
    native abort (134) or a segmentation fault (139) with no line at all."""
    root = tmp_path / "s"
    proc = ites("encode", str(demos_dir / "throw.webm"), "--yes", "--session", str(root))
    deadline = time.monotonic() + DEADLINE_S
    while not (root / SESSION_FILE).is_file():  # the session exists: stage 1 has begun
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()[-2000:]
        time.sleep(POLL_S)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "ites: interrupted" in err and "Traceback" not in err, err[-2000:]
    Session.open(root, lock=True).close()  # whole, and not left locked
