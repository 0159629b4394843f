"""A session under faults: private files, one process at a time, a full disk, a read-only folder.

The lock and the read-only folder are tried with real processes (a second interpreter holding
the lock, `kill -9` of it, a command run without the right to write). A full disk is simulated
by making `os.write` fail with ENOSPC in this process only: no portable test can fill a disk.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ites_agent import editing, media
from ites_agent.errors import SessionBusy, StorageError
from ites_agent.private_files import not_private
from ites_agent.session import LOCK_FILE, SESSION_FILE, Inputs, SegmentRecord, Session
from ites_agent.taskmodel import TaskModel

REPO = Path(__file__).resolve().parent.parent


def three_segments(root: Path) -> Session:
    s = Session.create(root, Inputs(video="/x/place.webm"))
    s.state.fps, s.state.n_frames = 30.0, 90
    s.state.segments = [
        SegmentRecord(index=i + 1, start_frame=30 * i, end_frame=30 * i + 29,
                      start_s=float(i), end_s=i + 0.97, transcript=f"step {i + 1}.")
        for i in range(3)
    ]
    s.save()
    return s


# -- privacy --------------------------------------------------------------------------------


def test_everything_in_a_session_is_private_whatever_wrote_it(tmp_path):
    old = os.umask(0o022)  # a usual desktop umask: new files 644, folders 755
    try:
        s = three_segments(tmp_path / "s")
        s.log("something", detail="x")
        media.write_wav(s.path("audio/segment_01.wav"), np.zeros(1600, np.float32), 16000)
        TaskModel(rawdata_path="/x/place.webm", tasks=[]).write(s.path("taskmodel.json"))
        # a writer that opens its own files (a recorder's container, a library's log)
        (tmp_path / "s" / "recording").mkdir()
        (tmp_path / "s" / "recording" / "color.mkv").write_bytes(b"\0" * 10)
        (tmp_path / "s" / "dialogue.jsonl").write_text("{}\n")
        editing.ignore(s, 1)  # the next save sweeps the folder
    finally:
        os.umask(old)
    assert not_private(tmp_path / "s") == []
    modes = {p.relative_to(tmp_path).as_posix(): oct(p.stat().st_mode & 0o777)
             for p in [tmp_path / "s", *sorted((tmp_path / "s").rglob("*"))]}
    assert modes["s"] == "0o700" and modes["s/audio"] == "0o700"
    assert modes["s/session.json"] == modes["s/log.jsonl"] == "0o600"
    assert modes["s/audio/segment_01.wav"] == modes["s/taskmodel.json"] == "0o600"
    assert modes["s/recording/color.mkv"] == modes["s/dialogue.jsonl"] == "0o600"


# -- one process at a time ------------------------------------------------------------------


def holder(root: Path) -> subprocess.Popen:
    """Another process holding `root`'s lock until its stdin closes (or it is killed)."""
    code = textwrap.dedent(f"""
        import sys
        from ites_agent.session import Session
        s = Session.open({str(root)!r}, lock=True)
        print("held", flush=True)
        sys.stdin.read()
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_process_is_refused_and_a_killed_ones_lock_is_stale(tmp_path):
    root = tmp_path / "s"
    three_segments(root)
    proc = holder(root)
    try:
        with pytest.raises(SessionBusy) as refused:
            Session.open(root, lock=True)
        message = str(refused.value)
        assert "\n" not in message
        assert message.startswith(f"{root}: in use by another ites process (pid {proc.pid})")
        assert Session.open(root).segment(1).state == "kept"  # reading is still allowed
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    again = Session.open(root, lock=True)  # the kernel dropped the killed process's flock
    assert again.locked
    assert (root / LOCK_FILE).read_text().strip() == str(os.getpid())


def test_one_process_may_open_its_session_twice_and_close_releases(tmp_path):
    root = tmp_path / "s"
    first = three_segments(root).lock()
    second = Session.open(root, lock=True)  # the same process: not refused
    first.close()
    second.close()
    proc = holder(root)  # released: another process takes it
    proc.stdin.close()
    assert proc.wait(timeout=30) == 0


def test_leftover_temp_files_of_a_killed_writer_go_when_the_lock_is_taken(tmp_path):
    s = three_segments(tmp_path / "s")
    stale = tmp_path / "s" / f".{SESSION_FILE}.x1y2.tmp"
    stale.write_text('{"half": ')
    s.lock()
    assert not stale.exists()


# -- a full disk ----------------------------------------------------------------------------


def test_a_full_disk_is_one_line_and_keeps_what_was_saved(tmp_path, monkeypatch):
    s = three_segments(tmp_path / "s")
    editing.ignore(s, 1)
    before = (tmp_path / "s" / SESSION_FILE).read_bytes()

    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(StorageError) as failed:
        editing.ignore(s, 2)
    assert str(failed.value) == (f"{tmp_path / 's' / SESSION_FILE}: cannot be written (No space "
                                 "left on device); what was saved before is kept")
    with pytest.raises(StorageError, match=r"log\.jsonl: cannot be written \(No space"):
        s.log("event")
    monkeypatch.undo()
    assert (tmp_path / "s" / SESSION_FILE).read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["log.jsonl", SESSION_FILE]
    reopened = Session.open(tmp_path / "s")
    assert [x.kind for x in reopened.state.decisions] == ["ignore"]
    assert reopened.segment(1).state == "ignored" and reopened.segment(2).state == "kept"


# -- a read-only folder, really -------------------------------------------------------------


def without_root_powers() -> list[str]:
    """A command prefix that runs without the powers by which root ignores file modes."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root and setpriv (util-linux) is missing: root ignores chmod")
    return [setpriv, "--bounding-set=-dac_override,-dac_read_search,-fowner"]


def test_a_read_only_session_folder_is_refused_in_one_line(tmp_path):
    root = tmp_path / "s"
    s = three_segments(root)
    editing.ignore(s, 1)
    s.close()
    before = {p.name: p.read_bytes() for p in root.iterdir() if p.is_file()}
    code = textwrap.dedent(f"""
        import sys
        from ites_agent import editing
        from ites_agent.errors import ItesError
        from ites_agent.session import Session
        try:
            s = Session.open({str(root)!r}, lock=True)
            editing.ignore(s, 2)
        except ItesError as exc:
            sys.exit(f"ites: error: {{exc}}")
    """)
    os.chmod(root, 0o500)
    try:
        r = subprocess.run([*without_root_powers(), sys.executable, "-c", code], cwd=REPO,
                           capture_output=True, text=True, timeout=60)
    finally:
        os.chmod(root, 0o700)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        f"ites: error: {root}: session folder cannot be written (Permission denied); nothing "
        "there was changed"]
    assert {p.name: p.read_bytes() for p in root.iterdir() if p.is_file()} == before
    assert [d.kind for d in Session.open(root).state.decisions] == ["ignore"]


def test_the_task_model_writer_in_a_read_only_folder(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    code = textwrap.dedent(f"""
        import sys
        from ites_agent.errors import ItesError
        from ites_agent.taskmodel import TaskModel
        try:
            TaskModel(rawdata_path="x.webm", tasks=[]).write({str(folder / "m.json")!r})
        except ItesError as exc:
            sys.exit(f"ites: error: {{exc}}")
    """)
    os.chmod(folder, 0o500)
    try:
        r = subprocess.run([*without_root_powers(), sys.executable, "-c", code], cwd=REPO,
                           capture_output=True, text=True, timeout=60)
    finally:
        os.chmod(folder, 0o700)
    assert r.returncode == 1
    assert r.stderr.strip() == (f"ites: error: {folder / 'm.json'}: cannot be written "
                                "(Permission denied); what was saved before is kept")
    assert list(folder.iterdir()) == []


def test_json_of_the_session_is_always_whole(tmp_path):
    """Every save replaces the file whole: what is on disk always parses."""
    s = three_segments(tmp_path / "s")
    for i in (1, 2, 3):
        editing.ignore(s, i)
        json.loads((tmp_path / "s" / SESSION_FILE).read_text())
    assert not list((tmp_path / "s").glob(".*.tmp"))


def test_a_clip_written_on_a_full_disk_keeps_the_old_one(tmp_path, monkeypatch):
    clip = media.write_wav(tmp_path / "audio" / "segment_01.wav", np.full(1600, 0.1, np.float32),
                           16000)
    before = clip.read_bytes()

    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(StorageError, match=r"segment_01\.wav: cannot be written \(No space"):
        media.write_wav(clip, np.zeros(3200, np.float32), 16000)
    monkeypatch.undo()
    assert clip.read_bytes() == before and len(media.read_audio(clip)) == 1600
    assert [p.name for p in clip.parent.iterdir()] == ["segment_01.wav"]
