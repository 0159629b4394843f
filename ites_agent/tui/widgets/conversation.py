"""What the agent said and what it heard, as a scrolling log that re-wraps to its width.

Why not RichLog: RichLog wraps a line once, at the width it has when the line is written, so
lines written while the screen is still being laid out stay cut. Here the whole conversation
is one Text that Textual wraps at draw time; it is short (a few hundred lines at most).
"""

from __future__ import annotations

import re

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import VerticalScroll
from textual.widgets import Static

from ites_agent.dialogue.manager import Turn
from ites_agent.dialogue.unsure import bare
from ites_agent.tui.widgets.segment_table import ASKED_STYLE, UNSURE_STYLE


def turn_text(turn: Turn) -> Text:
    """One turn: `agent:` in the accent colour, `you:` (and how it came in) in green; the
    unsure words of a read-back and the word a word question asks about marked as the
    table marks them."""
    line = Text()
    if turn.speaker == "agent":
        line.append("agent: ", style="bold cyan")
    else:
        via = f" ({turn.via})" if turn.via and turn.via != "typed" else ""
        line.append(f"you{via}: ", style="bold green")
    start = len(line)
    line.append(turn.text)
    if turn.speaker == "agent":  # marked as in the table: the unsure words of a read-back,
        for word in turn.unsure:  # the word a question asks about
            mark_word(line, word, UNSURE_STYLE, start)
        if turn.word:
            mark_word(line, f'"{bare(turn.word)}"', ASKED_STYLE, start)
    return line


def mark_word(line: Text, word: str, style: str, start: int = 0) -> None:
    """Style each whole-word occurrence of `word` in `line` after `start` ("the" is not
    marked inside "then")."""
    pattern = rf"(?<![\w]){re.escape(word)}(?![\w])"
    for m in re.finditer(pattern, line.plain[start:]):
        line.stylize(style, start + m.start(), start + m.end())


class ConversationLog(VerticalScroll):
    """The turns of the dialogue, newest at the bottom (scrolled into view)."""

    DEFAULT_CSS = """
    ConversationLog { overflow-x: hidden; }
    ConversationLog > Static { width: 1fr; }
    """

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.shown = 0

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        yield Static("", id="conversation-text")

    def on_mount(self) -> None:
        """Stay scrolled to the newest turn as turns come (Textual's anchor). Why not
        `scroll_end` after each update: it could run against the height of a layout that was
        about to re-wrap the text, and leave the panel scrolled past its end, blank."""
        self.anchor()

    def sync(self, turns: list[Turn]) -> None:
        """Show `turns` (redrawn only when there are new ones)."""
        if len(turns) == self.shown:
            return
        self.query_one("#conversation-text", Static).update(
            Text("\n").join(turn_text(t) for t in turns))
        self.shown = len(turns)
