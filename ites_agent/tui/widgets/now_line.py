"""The "now" line: the open question (or what the agent is doing), always readable.

Why its own widget: a long question ("That makes 6 steps: 1, ...; 6, ... Shall I write the
task model?") wraps to more lines than the screen can spare at 80x24, and cut after three
lines it lost the question itself. Here the text is fitted to the widget's width each time it
or the width changes: as said when it fits, else (for a question) with the asking sentence
first, and cut with "…" after the last line; the whole text is in the conversation panel.
The lines are laid out here, explicitly, so a new text always replaces every line of the old.
"""

from __future__ import annotations

from textual.content import Content
from textual.widgets import Static

from ites_agent.tui.view import question_first


def fit_lines(text: str, width: int, asking: bool, most: int = 3) -> list[str]:
    """`text` wrapped to `width` in at most `most` lines (question first when it must be)."""
    width = max(10, width)

    def wrap(t: str) -> list[str]:
        return [line.plain.rstrip() for line in Content(t).wrap(width)] or [""]

    lines = wrap(text)
    if len(lines) > most and asking:
        lines = wrap(question_first(text))
    if len(lines) > most:
        lines = lines[:most]
        last = lines[-1]
        lines[-1] = (last if len(last) < width else last[: width - 1].rstrip()) + "…"
    return lines


class NowLine(Static):
    """The question or status, fitted to at most `MOST` lines."""

    MOST = 3

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__("", id=id)
        self.text = ""
        self.asking = False
        self.shown: list[str] = []
        """The lines on screen now (what a test reads)."""

    def show(self, text: str, asking: bool) -> None:
        """Show `text` (`asking`: it is an open question)."""
        self.text, self.asking = text, asking
        self._fit()

    def on_resize(self) -> None:
        """Fit the text again to the new width."""
        self._fit()

    def _fit(self) -> None:
        width = self.content_size.width or max(10, self.app.size.width - 2)
        lines = fit_lines(self.text, width, self.asking, self.MOST)
        if lines != self.shown:
            self.shown = lines
            self.update("\n".join(lines), layout=True)  # a full repaint: no line kept over
