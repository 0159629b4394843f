"""What the agent said and what it heard, as a scrolling log."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import RichLog

from ites_agent.dialogue.manager import Turn


class ConversationLog(RichLog):
    """One line per turn: `agent:` in the accent colour, `you:` plain."""

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id, wrap=True, markup=False, highlight=False, auto_scroll=True)
        self.shown = 0

    def sync(self, turns: list[Turn]) -> None:
        """Append the turns not shown yet."""
        for turn in turns[self.shown:]:
            line = Text()
            if turn.speaker == "agent":
                line.append("agent: ", style="bold cyan")
            else:
                via = f" ({turn.via})" if turn.via and turn.via != "typed" else ""
                line.append(f"you{via}: ", style="bold green")
            line.append(turn.text)
            self.write(line)
        self.shown = len(turns)
