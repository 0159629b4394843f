"""Which recordings a batch encodes: files, folders, globs and list files, expanded in order.

Why here and not in the shell: a lab points `ites batch` at a folder of a thousand recordings or
at a list written by another tool; a glob must work the same when the shell did not expand it
(quoted, or from a list file). Each recording is named once (its resolved path), so a file named
twice is encoded once. A reply script for a recording is `REPLIES_DIR/<stem>.jsonl`.
"""

from __future__ import annotations

import glob
from dataclasses import dataclass
from pathlib import Path

from ites_agent.errors import ItesError

#: What a folder or a glob picks up: the containers OpenCV/PyAV decode that we record to.
VIDEO_SUFFIXES = (".webm", ".mp4", ".mkv", ".mov", ".avi")
#: A list file: one input per line (a file, folder or glob); `#` starts a comment.
LIST_SUFFIXES = (".txt", ".list", ".lst")
REPLIES_SUFFIX = ".jsonl"


@dataclass(frozen=True)
class Recording:
    """One recording to encode, and the reply script that answers its questions (if any)."""

    video: Path
    replies: Path | None = None


def _videos_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*")
                  if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES)


def _expand_one(item: str, base: Path, seen_lists: set[Path]) -> list[Path]:
    path = (base / item).expanduser() if not Path(item).expanduser().is_absolute() else Path(item)
    path = path.expanduser()
    if path.is_dir():
        found = _videos_in(path)
        if not found:
            raise ItesError(f"{path}: a folder with no recordings ({', '.join(VIDEO_SUFFIXES)})")
        return found
    if path.is_file() and path.suffix.lower() in LIST_SUFFIXES:
        return _read_list(path, seen_lists)
    if path.is_file():
        return [path]
    if glob.has_magic(item):
        found = sorted(Path(p) for p in glob.glob(str(path), recursive=True) if Path(p).is_file())
        if not found:
            raise ItesError(f"{item}: the pattern matches no file")
        return found
    raise ItesError(f"{item}: no such file, folder or pattern")


def _read_list(path: Path, seen_lists: set[Path]) -> list[Path]:
    real = path.resolve()
    if real in seen_lists:
        raise ItesError(f"{path}: the list file includes itself")
    seen_lists = seen_lists | {real}
    out: list[Path] = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            out.extend(_expand_one(line, path.parent, seen_lists))
    return out


def expand_inputs(items: list[str], replies_dir: Path | None = None) -> list[Recording]:
    """The recordings named by `items`, each once, in the order given; raise on a name that
    matches nothing (one line naming it) before anything is encoded."""
    if not items:
        raise ItesError("no inputs given (files, folders, globs or a list file)")
    if replies_dir is not None and not replies_dir.is_dir():
        raise ItesError(f"{replies_dir}: --replies-dir is not a folder")
    seen: set[Path] = set()
    out: list[Recording] = []
    for item in items:
        for video in _expand_one(item, Path.cwd(), set()):
            real = video.resolve()
            if real in seen:
                continue
            seen.add(real)
            replies = None
            if replies_dir is not None:
                candidate = replies_dir / f"{real.stem}{REPLIES_SUFFIX}"
                replies = candidate.resolve() if candidate.is_file() else None
            out.append(Recording(video=real, replies=replies))
    return out
