"""Small text helpers the screens share (paths and numbers that fit 80 columns)."""

from __future__ import annotations

from pathlib import Path

from textual.content import Content
from textual.widgets import Static


def short_path(path: str | Path | None, width: int = 48) -> str:
    """A path that fits `width` columns: the whole path when it fits, else "…/" and as many
    of its last parts as fit (at least the file name). An absolute path keeps its leading
    slash, so it never reads as a relative one."""
    if path is None:
        return "-"
    text = str(path)
    if len(text) <= width:
        return text
    parts = Path(text).parts
    tail = parts[-1]
    for part in reversed(parts[1:-1]):
        if len(part) + 1 + len(tail) + 2 > width:
            break
        tail = f"{part}/{tail}"
    return f"…/{tail}"


def show_text(widget: Static, text: str, *, layout: bool | None = None) -> bool:
    """Put `text` in a Static only when it differs from what the Static shows.

    Why: `Static.update` always repaints, and with a layout pass it lays the whole screen out
    and paints every widget again (tens of milliseconds on a busy CPU); answering a question
    redraws every field from the app's state, and most have not changed. `layout=None` lays
    out only when the new text wraps to another number of lines than the old (so a field of
    automatic height grows or shrinks as it must). True when the text changed.
    """
    old = widget.content
    if old == text:
        return False
    if layout is None:
        width = widget.content_size.width
        layout = not width or not isinstance(old, str) or (
            len(Content(old).wrap(width)) != len(Content(text).wrap(width)))
    widget.update(text, layout=layout)
    return True
