"""Small text helpers the screens share (paths and numbers that fit 80 columns)."""

from __future__ import annotations

from pathlib import Path

from textual.content import Content
from textual.widgets import Static


def short_path(path: str | Path | None) -> str:
    """The last two parts of a path: enough to recognize it, short enough for 80 columns."""
    if path is None:
        return "-"
    parts = Path(path).parts
    return str(Path(*parts[-2:])) if len(parts) > 2 else str(path)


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
