"""A teaching session on disk: inputs, segments, transcripts, decisions, tasks, the emitted model.

Why a folder and not memory: review can crash, the user can walk away, an SSH link can drop.
Every change is written at once, atomically (temp file, fsync, rename), so `ites review DIR` or
`ites encode --resume DIR` continues from the last decision and a crash loses nothing. The
folder is private (700, its files 600: it holds a person's voice and video), and a process
that works on it holds its lock (`.lock`, an flock the kernel drops when the process dies), so
a second `ites` on the same session is refused instead of overwriting the first one's work.

Layout of a session folder::

    session.json     the state below (schema version, inputs, stage, segments, decisions, tasks)
    log.jsonl        one JSON line per event (append-only; never holds secrets)
    audio/           instruction clips, 16 kHz WAV, one per segment
    taskmodel.json   the emitted task model (when stage 2 has run)
    .lock            held by the process working on the session; names its pid
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import logging
import os
import tempfile
import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, ValidationError

from ites_agent.config import redact
from ites_agent.errors import SessionBusy, SessionError, StorageError
from ites_agent.private_files import (
    TEMP_SUFFIX,
    append_line,
    atomic_write_text,
    ensure_dir,
    make_private,
    remove_stale_temps,
)

log_ = logging.getLogger(__name__)

SESSION_FILE = "session.json"
LOG_FILE = "log.jsonl"
LOCK_FILE = ".lock"
SCHEMA_VERSION = 1

Stage = Literal["new", "segmented", "transcribed", "reviewed", "recognized", "encoded"]
STAGES: tuple[str, ...] = ("new", "segmented", "transcribed", "reviewed", "recognized", "encoded")
SegmentState = Literal["kept", "ignored", "merged"]


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


class Inputs(BaseModel):
    """The recording a session encodes (absolute paths: the session links, never copies)."""

    video: str | None = None
    audio: str | None = None
    depth: str | None = None
    intrinsics: str | None = None


class SplitPlan(BaseModel):
    """How an under-segmented segment (two instructions, one pause) is cut in two."""

    frame: int
    """The second stop: the stillest moment inside the segment; the second part starts here."""
    first: str
    second: str
    """The transcript's sentences up to the second instruction, and from it on."""


class SegmentRecord(BaseModel):
    """One segment as the user reviews it."""

    index: int
    """Number shown to the user, from 1 in time order."""
    start_frame: int
    end_frame: int
    start_s: float
    end_s: float
    pause: tuple[int, int] | None = None
    """Frames of the instruction pause that begins the segment."""
    audio_file: str | None = None
    """Instruction clip, relative to the session folder."""
    transcript: str | None = None
    transcript_engine: str | None = None
    transcript_confidence: float | None = None
    corrected: bool = False
    """The user corrected the transcript."""
    state: SegmentState = "kept"
    merged_into: int | None = None
    """With state `merged`: the segment (index) this one was joined to."""
    proposal: str | None = None
    """What the agent proposes for review: `ignore`, `merge_next`, `split`..."""
    proposal_reason: str | None = None
    split: SplitPlan | None = None
    """With proposal `split`: where the second stop is and which words go to each part."""
    task: str | None = None
    task_confidence: float | None = None
    task_from_user: bool = False
    object: str | None = None
    attribute: str | None = None


class Decision(BaseModel):
    """A user decision, with the segments as they were before it (so undo restores them)."""

    kind: str
    args: dict[str, Any] = Field(default_factory=dict)
    by: str = "user"
    at: str = Field(default_factory=_now)
    before: list[SegmentRecord] = Field(default_factory=list)


class SessionState(BaseModel):
    """Everything a session knows; `session.json` is this model."""

    schema_version: int = SCHEMA_VERSION
    created_at: str = Field(default_factory=_now)
    updated_at: str = Field(default_factory=_now)
    inputs: Inputs = Field(default_factory=Inputs)
    stage: Stage = "new"
    fps: float | None = None
    n_frames: int | None = None
    frame_size: tuple[int, int] | None = None
    stops: list[int] = Field(default_factory=list)
    segmentation_method: str | None = None
    segments: list[SegmentRecord] = Field(default_factory=list)
    decisions: list[Decision] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)
    taskmodel_file: str | None = None
    extra: dict[str, Any] = Field(default_factory=dict)
    """Stage-specific results (e.g. per-segment skill parameters) keyed by stage name."""


class _Locks:
    """The session locks this process holds: one flock per folder, shared by its Session objects.

    Why per process and not per object: a process opens one session several times (the app
    and its worker, a test and the code it drives); only another process must be refused.
    The kernel releases an flock when its process dies, so a lock left by `kill -9` is stale
    at once: the next process takes it over and says so.
    """

    def __init__(self) -> None:
        self._held: dict[Path, list[int]] = {}
        """Folder (resolved) -> [descriptor, how many Session objects hold it]."""
        self._mutex = threading.Lock()

    def acquire(self, root: Path) -> Path:
        key = root.resolve()
        with self._mutex:
            if key in self._held:
                self._held[key][1] += 1
                return key
            fd = self._open(root)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_pid(fd)
                os.close(fd)
                who = f" (pid {holder})" if holder else ""
                raise SessionBusy(f"{root}: in use by another ites process{who}; close it there "
                                  "first (two at once would overwrite each other's decisions)"
                                  ) from None
            stale = _read_pid(fd)
            if stale and stale != os.getpid():
                log_.info("%s: lock of pid %s, which has ended, taken over", root, stale)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            self._held[key] = [fd, 1]
            return key

    def release(self, key: Path) -> None:
        with self._mutex:
            held = self._held.get(key)
            if held is None:
                return
            held[1] -= 1
            if held[1] <= 0:
                del self._held[key]
                os.close(held[0])  # closing the descriptor drops the flock

    @staticmethod
    def _open(root: Path) -> int:
        try:
            return os.open(root / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o600)
        except OSError as exc:
            raise StorageError(f"{root}: session folder cannot be written "
                               f"({exc.strerror}); nothing there was changed") from None


def _check_writable(root: Path) -> None:
    """StorageError now, when the folder cannot take a file, rather than at the first decision.

    A probe file and not `os.access`: access() answers for the real uid, and a read-only mount,
    a full disk's reserved blocks or dropped capabilities only show when a file is made.
    """
    try:
        fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=TEMP_SUFFIX, dir=root)
    except OSError as exc:
        raise StorageError(f"{root}: session folder cannot be written ({exc.strerror}); "
                           "nothing there was changed") from None
    os.close(fd)
    os.unlink(probe)


def _read_pid(fd: int) -> int | None:
    try:
        return int(os.pread(fd, 32, 0).decode("ascii", "replace").strip() or 0) or None
    except (OSError, ValueError):
        return None


_locks = _Locks()


def _load_state(file: Path) -> SessionState:
    """Parse session.json; every way it can be damaged is one SessionError line naming it."""
    try:
        raw = json.loads(file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SessionError(f"{file}: damaged, not valid JSON ({_one_line(exc)})") from None
    except RecursionError:
        raise SessionError(f"{file}: damaged, nested too deep to be a session") from None
    except OSError as exc:
        raise SessionError(f"{file}: cannot be read ({exc.strerror})") from None
    if not isinstance(raw, dict):
        raise SessionError(f"{file}: damaged, expected a JSON object")
    version = raw.get("schema_version")
    if version != SCHEMA_VERSION:
        raise SessionError(f"{file}: session schema {_one_line(repr(version))}, this ites reads "
                           f"{SCHEMA_VERSION}")
    try:
        return SessionState.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        raise SessionError(f"{file}: damaged at {_one_line(where)}: {_one_line(err['msg'])}"
                           ) from None
    except RecursionError:
        raise SessionError(f"{file}: damaged, nested too deep to be a session") from None


def _one_line(value: object, limit: int = 80) -> str:
    """`value` as text on one line, cut to `limit` (a damaged file can hold anything)."""
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


class Session:
    """A session folder and its state; call `save()` (or a method that saves) after a change."""

    def __init__(self, root: Path, state: SessionState) -> None:
        self.root = Path(root)
        self.state = state
        self._hold = threading.local()
        """Per thread: how deep in `saved_once` it is, and whether a save waits for its end (a
        worker thread saving meanwhile is not held back by the screen's block)."""
        self._unlock: weakref.finalize | None = None

    # -- the lock: one process at a time ---------------------------------------------------

    def lock(self) -> Session:
        """Hold the session's lock until `close()`, this object's end or the process's.

        SessionBusy (one line, naming the other process) when another process holds it;
        StorageError when the folder is read-only. Leftover temp files of a killed writer are
        removed and the folder is made private once the lock is held.
        """
        if self._unlock is None or not self._unlock.alive:
            key = _locks.acquire(self.root)
            self._unlock = weakref.finalize(self, _locks.release, key)
            try:
                _check_writable(self.root)
            except StorageError:
                self.close()
                raise
            for folder in (self.root, self.root / "audio"):
                if folder.is_dir():
                    remove_stale_temps(folder)
            make_private(self.root)
        return self

    def close(self) -> None:
        """Release the lock (if held); the session can still be read, and locked again."""
        if self._unlock is not None:
            self._unlock()

    @property
    def locked(self) -> bool:
        """Whether this object holds the session's lock."""
        return self._unlock is not None and self._unlock.alive

    # -- creation and loading -------------------------------------------------------------

    @classmethod
    def create(cls, root: str | Path, inputs: Inputs | None = None,
               lock: bool = False) -> Session:
        """A new session in `root` (created private; must be empty or absent).

        With `lock`, the new session's lock is held (see `lock()`).
        """
        root = Path(root)
        if (root / SESSION_FILE).exists():
            raise SessionError(f"{root}: already holds a session (use --resume or another folder)")
        if root.exists() and not root.is_dir():
            raise SessionError(f"{root}: exists and is not a folder")
        try:
            ensure_dir(root)
        except OSError as exc:
            raise StorageError(f"{root}: cannot create the session folder ({exc.strerror})"
                               ) from None
        session = cls(root, SessionState(inputs=inputs or Inputs()))
        if lock:
            session.lock()
        session.save()
        session.log("session_created", inputs=session.state.inputs.model_dump())
        return session

    @classmethod
    def open(cls, root: str | Path, lock: bool = False) -> Session:
        """Load a saved session; a folder that is not one, or a damaged file, is a SessionError.

        Loading never writes: a damaged file stays as it is for the user to look at. With
        `lock`, the session's lock is taken first (SessionBusy when another process has it).
        """
        root = Path(root)
        file = root / SESSION_FILE
        if not root.is_dir():
            raise SessionError(f"{root}: no such session folder")
        if not file.is_file():
            raise SessionError(f"{root}: not a session folder (no {SESSION_FILE})")
        session = cls(root, _load_state(file))
        if lock:
            session.lock()
            session.state = _load_state(file)  # as saved by whoever held the lock before
        return session

    # -- persistence ----------------------------------------------------------------------

    def save(self) -> None:
        """Write session.json atomically (inside `saved_once`: once, when it ends)."""
        if getattr(self._hold, "depth", 0):
            self._hold.unsaved = True
            return
        self._hold.unsaved = False
        self.state.updated_at = _now()
        atomic_write_text(self.root / SESSION_FILE, self.state.model_dump_json(indent=2) + "\n")
        make_private(self.root)  # files that other writers (recorder, dialogue log) created

    @contextmanager
    def saved_once(self) -> Iterator[None]:
        """Changes made inside are written in one atomic save when the block ends.

        Why: one decision is several steps (record it, change the segments, remember the
        dialogue's acknowledgements; undo may revert several), and each step saving on its
        own costs an fsync apiece, 5-20 ms each, on the way from a typed answer to the next
        question. The block still ends with the save, before its caller goes on, so every
        decision is on disk at once; nested blocks save when the outermost one ends.
        """
        hold = self._hold
        hold.depth = getattr(hold, "depth", 0) + 1
        try:
            yield
        finally:
            hold.depth -= 1
            if not hold.depth and getattr(hold, "unsaved", False):
                self.save()

    def log(self, event: str, **data: Any) -> None:
        """Append one event to log.jsonl (flushed at once)."""

        line = json.dumps({"at": _now(), "event": event, **data}, ensure_ascii=False, default=str)
        append_line(self.root / LOG_FILE, redact(line))

    def private_dir(self, relative: str) -> Path:
        """A folder inside the session, created 700 (for clips, recordings...)."""
        return ensure_dir(self.root / relative)

    def path(self, relative: str) -> Path:
        """A path inside the session folder."""
        return self.root / relative

    # -- state helpers --------------------------------------------------------------------

    def reached(self, stage: str) -> bool:
        """Whether the session has got at least as far as `stage`."""
        return STAGES.index(self.state.stage) >= STAGES.index(stage)

    def advance(self, stage: Stage) -> None:
        """Mark `stage` done (never moves backwards) and save."""
        if STAGES.index(stage) > STAGES.index(self.state.stage):
            self.state.stage = stage
        self.save()
        self.log("stage", stage=stage)

    def segment(self, index: int) -> SegmentRecord:
        """The segment numbered `index` (from 1); SessionError if there is none."""
        for seg in self.state.segments:
            if seg.index == index:
                return seg
        raise SessionError(f"no segment {index} (there are {len(self.state.segments)})")

    def kept_segments(self) -> list[SegmentRecord]:
        """Segments that become steps, in time order."""
        return [s for s in self.state.segments if s.state == "kept"]

    def record_decision(self, kind: str, by: str = "user", **args: Any) -> Decision:
        """Remember the segments as they are now, so the decision can be undone; save.

        Call it *before* changing the segments.
        """
        decision = Decision(
            kind=kind, args=args, by=by,
            before=[s.model_copy(deep=True) for s in self.state.segments],
        )
        self.state.decisions.append(decision)
        self.save()
        self.log("decision", kind=kind, by=by, **args)
        return decision

    def undo(self) -> Decision | None:
        """Revert the last decision (segments back as they were); None if there is none."""
        if not self.state.decisions:
            return None
        decision = self.state.decisions.pop()
        self.state.segments = decision.before
        self.save()
        self.log("undo", kind=decision.kind, **decision.args)
        return decision
