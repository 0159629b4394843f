"""The teaching screen: what to do now, the motion meter, the steps heard, the conversation.

Replies are typed into the line at the bottom (enter sends) or spoken with the push-to-talk
key; ctrl+r opens the review, ctrl+t the task model, escape goes back to the review.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Input, Label, ProgressBar, Static
from textual.widgets.data_table import ColumnKey

from ites_agent.tui.screens.base import ViewScreen
from ites_agent.tui.view import AppView
from ites_agent.tui.widgets.conversation import ConversationLog
from ites_agent.tui.widgets.key_bar import KeyBar
from ites_agent.tui.widgets.motion_meter import MotionMeter
from ites_agent.tui.widgets.now_line import NowLine

REPLY_HINT = "type your answer, enter sends"
"""The answer line's placeholder (after what the app does about the question)."""
#: Widths of the steps table's number and task columns; the instruction gets the rest.
NUMBER_CELLS, TASK_CELLS = 3, 7

class TeachScreen(ViewScreen):
    """Stop-and-go teaching, and stage 1 working on a recorded demonstration."""

    BINDINGS = [Binding("escape", "app.show_view('review')", "review", show=False)]

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        yield Static("", id="title")
        yield NowLine(id="now")
        with Horizontal(id="progress-row"):
            yield MotionMeter(id="meter")
            yield ProgressBar(total=None, show_eta=False, id="progress")
        with Horizontal(id="teach-body"):
            with Vertical(id="steps-pane"):
                yield Label("steps heard", classes="pane-title")
                yield DataTable(id="steps", cursor_type="row", show_cursor=False)
            with Vertical(id="log-pane"):
                yield Label("conversation", classes="pane-title")
                yield ConversationLog(id="log")
        yield Input(placeholder=REPLY_HINT, id="reply", compact=True)
        yield KeyBar()

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        steps = self.query_one("#steps", DataTable)
        steps.add_column("#", width=NUMBER_CELLS, key="n")
        steps.add_column("instruction", key="text")
        steps.add_column("task", width=TASK_CELLS, key="task")
        self._rows: tuple = ()
        self.query_one("#reply", Input).cursor_blink = self.app.cursor_blink
        super().on_mount()
        self.query_one("#reply", Input).focus()

    def on_screen_resume(self) -> None:
        """In front again: typing goes to the answer line."""
        super().on_screen_resume()
        self.query_one("#reply", Input).focus()

    def draw(self, view: AppView) -> None:
        """The question, the steps heard, the conversation and the progress of `view`."""
        self.draw_header(view, REPLY_HINT)
        self.query_one("#log", ConversationLog).sync(list(view.turns))
        steps = self.query_one("#steps", DataTable)
        # the instruction gets the pane's width less the other columns and each column's
        # padding (two cells): at 80x24 a long one pushed the task column out of view
        room = steps.size.width - NUMBER_CELLS - TASK_CELLS - 3 * 2 * steps.cell_padding - 1
        if (view.steps, room) != self._rows:  # rebuilt only when a step or the width changed
            self._rows = (view.steps, room)
            if room >= 4:  # a fixed width: an auto width only grows (clear() keeps it)
                column = steps.columns[ColumnKey("text")]
                column.auto_width, column.width = False, room
            steps.clear()
            for step in view.steps:
                steps.add_row(str(step.index), _fit(step.text, room), step.task,
                              key=str(step.index))
        session = self.app.session
        signal = session.state.extra.get("segmentation", {}).get("signal") if session else None
        if signal and len(signal) != getattr(self, "_signal_len", 0):
            self._signal_len = len(signal)
            self.query_one(MotionMeter).show_signal(signal)
        bar = self.query_one("#progress", ProgressBar)
        bar.display = view.progress is not None
        if view.progress is not None:
            stage, done, total = view.progress
            bar.update(total=total or None, progress=done)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """A typed reply."""
        if event.input.id == "reply":
            self.app.reply(event.value)
            event.input.value = ""


def _fit(text: str, room: int) -> str:
    """`text` cut to `room` cells with an ellipsis (as it is when there is no room yet: the
    table is laid out after its first rows)."""
    if room < 4 or len(text) <= room:
        return text
    return text[: room - 1].rstrip() + "\u2026"
