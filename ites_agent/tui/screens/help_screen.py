"""Help as a screen: what can be said and typed, and the keys of the screen it was opened on.

Why a screen and not only the spoken help: over SSH the agent's voice plays on the remote
machine, and a help that is said and then replaced by the re-asked question was never seen.
It opens for `h` and for a spoken or typed "help" (the dialogue's help answer); escape, h or
q closes it, and the question asked before is on the screen below, unchanged.
"""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Label, Static

HOW = ("Answer the question at the top: y or n, or press a and type a reply (enter "
       "sends), or press ctrl+g and say it (push to talk). Keys act on the highlighted row; "
       "escape leaves a typed line or a window, or goes back to the review.")


def help_text(said: str, keys: list[tuple[str, str]]) -> Text:
    """The help: what the agent understands (`said`), how to answer, and the keys."""
    out = Text()
    out.append("What you can say or type\n", style="bold")
    out.append(said.strip() + "\n\n")
    out.append("How to answer\n", style="bold")
    out.append(HOW + "\n\n")
    out.append("Keys on this screen\n", style="bold")
    width = max((len(k) for k, _ in keys), default=1)
    cell = width + 2 + max((len(d) for _, d in keys), default=1) + 3
    for i, (key, desc) in enumerate(keys):  # three to a line: all keys fit 80x24
        out.append(f"  {key.ljust(width)} ", style="bold cyan")
        out.append(desc.ljust(cell - width - 3) if i % 3 < 2 else desc + "\n")
    if len(keys) % 3:
        out.append("\n")
    return out


class HelpScreen(ModalScreen[None]):
    """The help over the screen it was opened on; escape, h or q closes it."""

    BINDINGS = [
        Binding("escape", "close", "close"),
        Binding("h", "close", "close", show=False),
        Binding("q", "close", "close", show=False),
    ]

    def __init__(self, said: str, keys: list[tuple[str, str]]) -> None:
        super().__init__()
        self.said = said
        self.keys = keys

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        with Vertical(id="help-box"):
            yield Label("Help  (escape closes)", id="help-title")
            with VerticalScroll(id="help-scroll"):
                yield Static(help_text(self.said, self.keys), id="help-text")

    def on_mount(self) -> None:
        """The text scrolls with the arrow keys."""
        self.query_one("#help-scroll").focus()

    def action_close(self) -> None:
        """Back to the screen below."""
        self.dismiss(None)
