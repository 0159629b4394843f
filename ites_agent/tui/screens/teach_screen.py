"""The teaching screen: what to do now, the motion meter, the steps heard, the conversation.

Replies are typed into the line at the bottom (enter sends) or spoken with the push-to-talk
key; ctrl+r opens the review, ctrl+t the task model.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import DataTable, Input, Label, ProgressBar, Static

from ites_agent.tui.formatting import show_text
from ites_agent.tui.widgets.conversation import ConversationLog
from ites_agent.tui.widgets.key_bar import KeyBar
from ites_agent.tui.widgets.motion_meter import MotionMeter


class TeachScreen(Screen):
    """Stop-and-go teaching, and stage 1 working on a recorded demonstration."""

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        yield Static("", id="title")
        yield Static("Starting...", id="now")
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
        yield Input(placeholder="type your answer, enter sends", id="reply", compact=True)
        yield KeyBar()

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        steps = self.query_one("#steps", DataTable)
        steps.add_column("#", width=3, key="n")
        steps.add_column("instruction", key="text")
        steps.add_column("task", width=7, key="task")
        self.query_one("#reply", Input).cursor_blink = self.app.cursor_blink
        self.query_one("#reply", Input).focus()
        self.sync()

    def on_screen_resume(self) -> None:
        """Redraw when this screen comes to the front again."""
        self.sync()
        self.query_one("#reply", Input).focus()

    def sync(self) -> None:
        """Redraw from the app's session and dialogue."""
        app = self.app
        show_text(self.query_one("#title", Static), app.title_line())
        show_text(self.query_one("#now", Static), app.now_text())
        self.query_one("#log", ConversationLog).sync(app.turns())
        if app.session is not None:
            rows = [(str(seg.index), (seg.transcript or "").strip() or "-", seg.task or "")
                    for seg in app.session.kept_segments()]
            if rows != getattr(self, "_rows", None):  # rebuilt only when a step changed
                self._rows = rows
                steps = self.query_one("#steps", DataTable)
                steps.clear()
                for row in rows:
                    steps.add_row(*row, key=row[0])
            signal = app.session.state.extra.get("segmentation", {}).get("signal")
            if signal:
                self.query_one(MotionMeter).show_signal(signal)
        bar = self.query_one("#progress", ProgressBar)
        bar.display = app.progress is not None
        if app.progress is not None:
            stage, done, total = app.progress
            bar.update(total=total or None, progress=done)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """A typed reply."""
        if event.input.id == "reply":
            self.app.reply(event.value)
            event.input.value = ""
