"""A batch job's key: what decides whether an earlier output can be reused.

Why each part: a lab re-runs a batch after a crash, after adding recordings, after a model
improved or after updating the code. An output is reused only when encoding again would give
the same task model, so the key covers everything that decides it:
- the recording and its reply script, by content (`batch.jobs.make_jobs`);
- the settings that change what an encoding says (`settings_fingerprint`), with the files they
  name hashed by content (the task recognizer, the reply phrases) or, for a whisper model
  folder of gigabytes, by its files' names, sizes and times;
- the code (`code_fingerprint`): the package's version, the content of its own source and data
  files, the reply-intent model, and the installed version of every dependency it pins (the
  engines and the models they ship: MediaPipe's graphs, whisper's weights, MiniLM, spaCy's
  pipeline, silero-vad). A new version of the code, even one not yet renumbered, or another
  engine release, encodes everything again into new folders; the old outputs stay.
Settings that only change speed (threads, workers) and where files go are left out.
"""

from __future__ import annotations

import hashlib
import json
import re
from functools import cache
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from ites_agent import __version__
from ites_agent.config import Settings
from ites_agent.digests import file_sha256
from ites_agent.language.intents import MODEL_FILE as INTENT_MODEL_FILE

PACKAGE_DIR = Path(__file__).resolve().parents[1]
"""The installed `ites_agent` package, whose source is part of the key."""
SOURCE_SUFFIXES = (".py", ".toml", ".json")
"""The package's files that can change an encoding (code, the task catalogue, schemas)."""
_REQUIREMENT_NAME = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)")

#: Settings sections that change what an encoding says; the rest (paths, voice, capture,
#: dialogue, secrets) cannot change a `--yes` or scripted encoding's task model.
_KEY_SECTIONS = ("asr", "segmentation", "perception", "camera", "language")
#: Fields inside those sections that change only speed.
_SPEED_ONLY = {("asr", "whisper_threads"), ("perception", "workers"),
               ("perception", "prefetch"), ("asr", "microphone")}


def _content(path: Path | None) -> str | None:
    return file_sha256(path) if path is not None and Path(path).is_file() else None


def folder_stamp(folder: Path | None) -> list[list] | None:
    """Names, sizes and modification times of a model folder's files (a content hash of
    gigabytes of weights at every batch start would cost more than it guards)."""
    if folder is None or not Path(folder).is_dir():
        return None
    root = Path(folder)
    return [[str(p.relative_to(root)), p.stat().st_size, p.stat().st_mtime_ns]
            for p in sorted(root.rglob("*")) if p.is_file()]


def settings_fingerprint(settings: Settings) -> str:
    """SHA-256 of the settings that decide an encoding's result and of the files they name."""
    plain = settings.model_dump(mode="json", include=set(_KEY_SECTIONS))
    for section, name in _SPEED_ONLY:
        plain.get(section, {}).pop(name, None)
    language = settings.language
    plain["language"]["model_file"] = _content(Path(language.model_file))
    plain["language"]["intents_file"] = _content(Path(language.intents_file))
    plain["asr"]["whisper_model_dir"] = folder_stamp(settings.asr.whisper_model_dir)
    plain["ites_version"] = __version__
    return hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest()


def source_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 of the package's source and data files (names and content, in a stable order)."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*")):
        if path.suffix in SOURCE_SUFFIXES and "__pycache__" not in path.parts and path.is_file():
            digest.update(str(path.relative_to(package_dir)).encode() + b"\0")
            digest.update(file_sha256(path).encode())
    return digest.hexdigest()


def dependency_versions(dist: str = "ites-agent") -> dict[str, str | None]:
    """The installed version of every dependency the package pins (extras left out); None
    for one that is missing. Empty when the package itself is not installed."""
    try:
        requires = distribution(dist).requires or []
    except PackageNotFoundError:
        return {}
    out: dict[str, str | None] = {}
    for line in requires:
        name = _REQUIREMENT_NAME.match(line)
        if name is None or re.search(r";.*\bextra\b", line):  # an extra's (dev, kinect)
            continue
        try:
            out[name.group(1)] = distribution(name.group(1)).version
        except PackageNotFoundError:
            out[name.group(1)] = None
    return dict(sorted(out.items()))


@cache
def code_fingerprint() -> str:
    """SHA-256 of the code that encodes: the package's version and source, the reply-intent
    model, and the installed dependencies (once per process: the code does not change under
    a running batch)."""
    plain = {
        "version": __version__,
        "source": source_digest(),
        "intent_model": _content(INTENT_MODEL_FILE),
        "dependencies": dependency_versions(),
    }
    return hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest()
