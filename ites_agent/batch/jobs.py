"""One recording's job in a batch: its key, its folder, and encoding it inside a worker.

Why a key: a lab re-runs the same batch after a crash, after adding recordings, or after a model
or the code improved. A job's key is the SHA-256 of the recording's content, of its reply
script, of the settings that change what an encoding says and of the code that encodes
(`batch.keys`), so a done output is skipped only when it would come out the same, and a changed
setting, model or code encodes everything again into new folders (the old outputs stay).

A job's folder is `OUT/recordings/<stem>-<key12>/`: `session/` (the session the encode path
writes, every file atomic), `taskmodel.json`, and `result.json`, written last, atomically: a
folder without it is not done, and a retry starts its session afresh.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import socket
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from ites_agent import taskmodel
from ites_agent.batch.inputs import Recording
from ites_agent.batch.keys import code_fingerprint, settings_fingerprint
from ites_agent.config import Settings, install_redaction, redact
from ites_agent.digests import file_sha256
from ites_agent.errors import ItesError
from ites_agent.private_files import append_line, atomic_write_text, ensure_dir

log = logging.getLogger(__name__)

RECORDINGS_DIR = "recordings"
RESULT_FILE = "result.json"
ATTEMPTS_FILE = "attempts.log"
"""One line per attempt a worker started on the job (host:pid and time), appended first."""
TASKMODEL_FILE = "taskmodel.json"
SESSION_DIR = "session"

Status = Literal["done", "failed", "skipped"]


@dataclass(frozen=True)
class Job:
    """A recording, its key and where its outputs go (plain data: sent to other processes)."""

    video: str
    replies: str | None
    key: str
    folder: str

    @property
    def name(self) -> str:
        """The job's folder name (recording stem and key prefix)."""
        return Path(self.folder).name


@dataclass
class JobResult:
    """What became of one job (one attempt, or the last one)."""

    video: str
    key: str
    folder: str
    status: Status
    attempts: int = 1
    seconds: float = 0.0
    taskmodel: str | None = None
    n_tasks: int | None = None
    tasks: list[str] = field(default_factory=list)
    error: str | None = None
    worker: str | None = None

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (result.json, the summary, rows sent back by Ray)."""
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> JobResult:
        """Read `to_json`'s output (unknown keys ignored)."""
        return cls(**{k: v for k, v in data.items() if k in cls.__dataclass_fields__})


def make_jobs(recordings: list[Recording], out: Path, settings: Settings) -> list[Job]:
    """One job per recording, keyed on its content, its reply script, the settings and the
    code (`batch.keys`).

    Two recordings with the same name and content (a copy in another folder) would share a
    folder: the copy is left out, since its task model is the first one's."""
    fingerprint = settings_fingerprint(settings) + code_fingerprint()
    jobs: list[Job] = []
    folders: set[Path] = set()
    for rec in recordings:
        digest = hashlib.sha256()
        digest.update(file_sha256(rec.video).encode())
        digest.update(file_sha256(rec.replies).encode() if rec.replies else b"--yes")
        digest.update(fingerprint.encode())
        key = digest.hexdigest()
        folder = out / RECORDINGS_DIR / f"{rec.video.stem}-{key[:12]}"
        if folder in folders:
            log.warning("%s: the same recording as one given before; encoded once", rec.video)
            continue
        folders.add(folder)
        jobs.append(Job(video=str(rec.video), replies=str(rec.replies) if rec.replies else None,
                        key=key, folder=str(folder)))
    return jobs


def done_result(job: Job) -> JobResult | None:
    """The result of a job finished earlier (same key), else None."""
    path = Path(job.folder) / RESULT_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    if data.get("key") != job.key or data.get("status") != "done":
        return None
    return JobResult.from_json(data)


def attempts(job: Job) -> int:
    """How many attempts workers started on this job's folder so far (this run and earlier)."""
    try:
        text = (Path(job.folder) / ATTEMPTS_FILE).read_text(encoding="utf-8")
    except FileNotFoundError:
        return 0
    return sum(1 for line in text.splitlines() if line.strip())


def one_line(exc: BaseException) -> str:
    """An error as one line: our errors already are; others get their type in front."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    line = text if isinstance(exc, ItesError) else f"{type(exc).__name__}: {text}".rstrip(": ")
    return redact(line)


def _encode(job: Job, settings: Settings) -> Path:
    """The job's task model through the same public path as `ites encode --yes` (or, with a
    reply script, as `ites teach FILE --headless --replies`)."""
    # deferred: the encode path pulls the pipeline's, the recognizers' and the dialogue's
    # libraries (0.3 s more for `ites batch --help`, which imports this module for its flags)
    from ites_agent import pipeline
    from ites_agent.drivers.script import load_replies, run_script
    from ites_agent.pipeline.encode import encode_recording

    folder = Path(job.folder)
    output = folder / TASKMODEL_FILE
    session_dir = folder / SESSION_DIR
    if job.replies is None:
        path, _session = encode_recording(
            Path(job.video), output=output, session_dir=session_dir, settings=settings,
        )
        return path
    session = pipeline.open_or_create_session(video=Path(job.video), session_dir=session_dir,
                                              settings=settings)
    result = run_script(session, load_replies(Path(job.replies)), output=output,
                        settings=settings)
    if result.code or result.taskmodel is None:
        why = "; ".join(result.messages) or f"unanswered question: {result.unanswered}"
        raise ItesError(f"{job.replies}: the reply script did not finish ({why})")
    return Path(result.taskmodel)


def run_job(job: Job, settings: Settings) -> JobResult:
    """Encode one job in this process; never raises for the recording's own problems.

    A folder left by an earlier attempt without its result is started afresh (its session
    may stop mid-way in any stage); the result is written last, atomically.
    """
    started = time.perf_counter()
    folder = Path(job.folder)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    ensure_dir(folder)
    append_line(folder / ATTEMPTS_FILE, f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {worker}")
    shutil.rmtree(folder / SESSION_DIR, ignore_errors=True)
    try:
        path = _encode(job, settings)
        model = taskmodel.read(path)
    except Exception as exc:  # noqa: BLE001 - reported per file, the batch goes on
        return JobResult(video=job.video, key=job.key, folder=job.folder, status="failed",
                         seconds=round(time.perf_counter() - started, 2), error=one_line(exc),
                         worker=worker)
    result = JobResult(
        video=job.video, key=job.key, folder=job.folder, status="done",
        seconds=round(time.perf_counter() - started, 2), taskmodel=str(path),
        n_tasks=len(model.tasks), tasks=[t.task for t in model.tasks], worker=worker,
    )
    atomic_write_text(folder / RESULT_FILE, json.dumps(result.to_json(), indent=2) + "\n")
    return result


def warm_up(settings: Settings) -> None:
    """Load the models a job needs once per worker process (whisper, the task recognizer), so
    the first job of each worker does not pay for them and no job loads them twice.

    A model that fails to load here is not fatal: the job that needs it reports the failure
    with its one-line error (a pool whose initializer raises would only say it broke).
    """
    from ites_agent import pipeline  # deferred: see _encode
    from ites_agent.pipeline.stage1 import instruction_recognizer  # deferred: see _encode

    # A worker process is an edge like the command line: its log lines and errors are
    # scrubbed of the batch's secrets (a spawned worker did not load the settings itself).
    install_redaction(settings)
    try:
        instruction_recognizer(settings)  # the one stage 1 hears with (its own threads)
        pipeline.task_recognizer(settings)
    except Exception as exc:  # noqa: BLE001 - see above
        log.warning("worker %s: models not loaded ahead (%s)", os.getpid(), one_line(exc))
