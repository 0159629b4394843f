"""Pick a task from the catalogue for a segment (`ModalScreen[str | None]`: the label)."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Label, OptionList
from textual.widgets.option_list import Option

from ites_agent.taskmodel import TASKS
from ites_agent.tui.widgets.key_bar import KeyBar


class TaskPickerModal(ModalScreen[str | None]):
    """The 14 tasks (and NONE, no step); enter picks, escape cancels."""

    BINDINGS = [Binding("escape", "cancel", "cancel")]

    def __init__(self, segment: int, current: str | None = None) -> None:
        super().__init__()
        self.segment = segment
        self.current = current

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        options = [Option(f"{spec.name}  ({label})", id=label) for label, spec in TASKS.items()]
        options.append(Option("no step, only talk  (NONE)", id="NONE"))
        with Vertical(id="picker-box"):
            yield Label(f"Which task is segment {self.segment}?", id="picker-title")
            yield OptionList(*options, id="picker-list")
        yield KeyBar()

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        picker = self.query_one(OptionList)
        labels = [*TASKS, "NONE"]
        if self.current in labels:
            picker.highlighted = labels.index(self.current)
        picker.focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        """Close with the chosen label."""
        self.dismiss(event.option.id)

    def action_cancel(self) -> None:
        """Close without a choice."""
        self.dismiss(None)
