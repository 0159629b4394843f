"""Writing a session's files so that a crash leaves the old or the new, and no one else reads them.

Why one module: session.json, the task model, the instruction clips, the event and dialogue
logs and the recorder's files are written by different layers, and each used to choose its own
way (some atomic, some not; some 600, most 644). A session holds a person's voice and video, and
a lab machine is shared: every file here is created 600 and every folder 700 whatever writes
it, a whole file is replaced by rename after fsync (a `kill -9` in the middle leaves the old
one), and an appended line goes out in one `write` call on an O_APPEND descriptor.

A write that fails (disk full, read-only folder) is a `StorageError` naming the file; what was
on disk before stays as it was.
"""

from __future__ import annotations

import os
import stat
import tempfile
import threading
from pathlib import Path

from ites_agent.errors import StorageError

FILE_MODE = 0o600
DIR_MODE = 0o700
TEMP_SUFFIX = ".tmp"
"""Temp files are `.NAME.XXXX.tmp` beside their target; a killed writer may leave one behind."""
WRITING = threading.Lock()
"""Held while a whole file is written and renamed: a process that must leave at once while
worker threads still run (`ites teach` quit in the middle of a job) takes it first, so no save
is cut half-way."""


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` so that a reader sees the old file or the new, never half."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to a private temp file beside `path`, fsync it, rename it over `path`."""
    path = Path(path)
    try:
        ensure_dir(path.parent)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    except OSError as exc:
        raise _failed(path, exc) from None
    try:
        with WRITING:
            try:
                os.fchmod(fd, FILE_MODE)  # mkstemp makes 600 already; said here for the reader
                _write_all(fd, data)
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _failed(path, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def append_line(path: str | Path, line: str) -> None:
    """Append one line (a newline is added) in a single write on an O_APPEND descriptor.

    Why one write: a process killed between two writes of a buffered file leaves half a line
    that a reader of the log cannot parse; one `write` of a few kilobytes on a local file is
    all or nothing in practice, and readers skip a last line that is not complete anyway.
    """
    path = Path(path)
    data = (line.rstrip("\n") + "\n").encode("utf-8")
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, FILE_MODE)
    except OSError as exc:
        raise _failed(path, exc) from None
    try:
        _write_all(fd, data)
    except OSError as exc:
        raise _failed(path, exc) from None
    finally:
        os.close(fd)


def ensure_dir(path: str | Path) -> Path:
    """Create `path` (and missing parents) as 700 folders; an existing folder is left as it is."""
    path = Path(path)
    if path.is_dir():
        return path
    missing = []
    at = path
    while not at.exists():
        missing.append(at)
        at = at.parent
    path.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)
    for folder in missing:  # the umask may have taken bits away; never adds any
        os.chmod(folder, DIR_MODE)
    return path


def make_private(root: str | Path) -> int:
    """Make `root`, every folder in it 700 and every file 600; returns how many were changed.

    Why a sweep as well as private writers: a file written by a library that opens its own
    files (a video container, a recorder's raw stream) is created with the umask's 644; the
    session sweeps its folder when it is opened and at every save. Symbolic links are left
    alone (their target is not the session's).
    """
    root = Path(root)
    changed = 0
    for folder, dirs, files in os.walk(root):
        changed += _chmod(Path(folder), DIR_MODE)
        for name in files:
            changed += _chmod(Path(folder) / name, FILE_MODE)
        dirs[:] = [d for d in dirs if not (Path(folder) / d).is_symlink()]
    return changed


def not_private(root: str | Path) -> list[Path]:
    """Files and folders under `root` that others can read, write or enter (tests, benchmarks)."""
    found = []
    for folder, _dirs, files in os.walk(root):
        for p in [Path(folder), *(Path(folder) / f for f in files)]:
            st = p.lstat()
            if not stat.S_ISLNK(st.st_mode) and st.st_mode & 0o077:
                found.append(p)
    return found


def remove_stale_temps(folder: str | Path) -> list[Path]:
    """Delete temp files a killed writer left in `folder` (only while holding its lock)."""
    removed = []
    for p in Path(folder).glob(f".*{TEMP_SUFFIX}"):
        if p.is_file():
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def _chmod(path: Path, mode: int) -> int:
    try:
        st = path.lstat()
        if stat.S_ISLNK(st.st_mode) or stat.S_IMODE(st.st_mode) == mode:
            return 0
        os.chmod(path, mode)
    except OSError:  # a file removed meanwhile, or one we do not own: nothing to change
        return 0
    return 1


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _failed(path: Path, exc: OSError) -> StorageError:
    reason = exc.strerror or exc.__class__.__name__
    return StorageError(f"{path}: cannot be written ({reason}); what was saved before is kept")
