"""Small text helpers the screens share (paths and numbers that fit 80 columns)."""

from __future__ import annotations

from pathlib import Path


def short_path(path: str | Path | None) -> str:
    """The last two parts of a path: enough to recognize it, short enough for 80 columns."""
    if path is None:
        return "-"
    parts = Path(path).parts
    return str(Path(*parts[-2:])) if len(parts) > 2 else str(path)
