"""A yes/no question as a small modal that returns its answer (`ModalScreen[bool]`)."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Label

from ites_agent.tui.widgets.key_bar import KeyBar


class ConfirmModal(ModalScreen[bool]):
    """Ask `question`; y answers True, n or escape False."""

    BINDINGS = [
        Binding("y", "answer(True)", "yes"),
        Binding("n", "answer(False)", "no"),
        Binding("escape", "answer(False)", "cancel", show=False),
    ]

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        with Vertical(id="confirm-box"):
            yield Label(self.question, id="confirm-question")
            yield Label("y yes   n no", id="confirm-keys")
        yield KeyBar()

    def action_answer(self, value: bool) -> None:
        """Close with the answer."""
        self.dismiss(value)
