"""The review screen: the open question first, the segments as a table, the selected one's
first and last frames beside the conversation, and a key for every command (footer).

Keys act on the highlighted row: i ignore, k keep, m merge with the next, p merge with the
previous, e edit its transcript (in its cell, enter saves, escape cancels), t pick its task,
r redo; y / n answer the question; u undo; h help; s write the task model; a type an answer.
Escape leaves the line being typed.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import DataTable, Input, Static

from ites_agent.tui.screens.base import ViewScreen
from ites_agent.tui.screens.confirm_modal import ConfirmModal
from ites_agent.tui.screens.task_picker_modal import TaskPickerModal
from ites_agent.tui.view import AppView
from ites_agent.tui.widgets.conversation import ConversationLog
from ites_agent.tui.widgets.frame_preview import FramePreview
from ites_agent.tui.widgets.key_bar import KeyBar
from ites_agent.tui.widgets.now_line import NowLine
from ites_agent.tui.widgets.segment_table import SegmentTable

REPLY_HINT = "press a to type an answer"
"""The answer line's placeholder (after what the app does about the question)."""

class ReviewScreen(ViewScreen):
    """Confirm, ignore, merge and correct the segments."""

    BINDINGS = [
        Binding("y", "key('y')", "yes"),
        Binding("n", "key('n')", "no"),
        Binding("i", "key('i')", "ignore"),
        Binding("k", "key('k')", "keep"),
        Binding("m", "key('m')", "merge+"),
        Binding("p", "key('p')", "merge-"),
        Binding("e", "edit", "edit"),
        Binding("t", "pick_task", "task"),
        Binding("u", "key('u')", "undo"),
        Binding("r", "key('r')", "redo"),
        Binding("h", "key('h')", "help"),
        Binding("s", "save", "save"),
        Binding("a", "answer", "answer"),
        Binding("escape", "leave_input", "back", show=False),
    ]

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        yield Static("", id="title")
        yield NowLine(id="question")
        yield SegmentTable(id="segments")
        with Horizontal(id="review-bottom"):
            yield FramePreview(id="preview")
            yield ConversationLog(id="said")
        yield Input(id="edit", compact=True)
        yield Input(placeholder=REPLY_HINT, id="reply", compact=True)
        yield KeyBar()

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        for box in self.query(Input):
            box.cursor_blink = self.app.cursor_blink
        self.query_one("#edit").display = False
        super().on_mount()
        self.table.focus()

    def on_resize(self) -> None:
        """A taller terminal gets a bigger preview (7 rows at 24 lines, up to 16)."""
        self.query_one("#review-bottom").styles.height = max(7, min(16, self.size.height // 3))

    @property
    def table(self) -> SegmentTable:
        """The segment table."""
        return self.query_one(SegmentTable)

    def draw(self, view: AppView) -> None:
        """The title, the question, the rows, the conversation and the preview of `view`."""
        self.draw_header(view, REPLY_HINT)
        self.table.show_rows(view.rows)
        self.query_one(ConversationLog).sync(list(view.turns))
        focus = self.app.take_focus_segment()
        if focus is not None:
            self.table.select_segment(focus)
        self.update_preview()

    def select(self, segment: int | None) -> None:
        """Highlight `segment` (the one the dialogue talks about)."""
        if segment is not None:
            self.table.select_segment(segment)
            self.update_preview()

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        """Another row is highlighted: its frames."""
        self.update_preview()

    def update_preview(self) -> None:
        """Show the highlighted segment's first and last frames."""
        app = self.app
        n = self.table.selected_segment()
        if app.session is None or n is None:
            return
        seg = app.session.segment(n)
        first, last = app.thumbnail(seg.start_frame), app.thumbnail(seg.end_frame)
        self.query_one(FramePreview).show(
            [(f"{n}: first, frame {seg.start_frame}", first),
             (f"{n}: last, frame {seg.end_frame}", last)],
            message="loading frames...")

    # -- actions ---------------------------------------------------------------------------

    def action_key(self, key: str) -> None:
        """A command key on the highlighted segment."""
        self.app.press_command(key, self.table.selected_segment())

    def action_edit(self) -> None:
        """Edit the highlighted segment's transcript in place: the edit line lies over the
        row's transcript cell (enter saves, escape cancels)."""
        n = self.table.selected_segment()
        if n is None or self.app.session is None:
            return
        box = self.query_one("#edit", Input)
        cell = self.table.transcript_cell_region()
        box.styles.offset = (cell.x, cell.y)
        box.styles.width = cell.width
        box.display = True
        box.value = (self.app.session.segment(n).transcript or "").strip()
        box.cursor_position = len(box.value)
        box.focus()
        self._editing = n

    def action_pick_task(self) -> None:
        """Choose the highlighted segment's task from the catalogue."""
        n = self.table.selected_segment()
        if n is None or self.app.session is None:
            return

        def picked(label: str | None) -> None:
            if label:
                self.app.give_command("CORRECT", segment=n, task=label)

        self.app.push_screen(TaskPickerModal(n, self.app.session.segment(n).task), picked)

    def action_save(self) -> None:
        """Write the task model after a confirmation."""

        def answered(yes: bool | None) -> None:
            if yes:
                self.app.give_command("SAVE")

        self.app.push_screen(ConfirmModal(self.app.save_question()), answered)

    def action_answer(self) -> None:
        """Type an answer to the open question."""
        self.query_one("#reply", Input).focus()

    def action_leave_input(self) -> None:
        """Back to the table (an edit in progress is dropped)."""
        self.query_one("#edit").display = False
        self.table.focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Enter in the reply line sends it; in the edit line it corrects the transcript."""
        if event.input.id == "reply":
            text = event.value
            event.input.value = ""
            self.table.focus()
            self.app.reply(text)
        elif event.input.id == "edit":
            n = getattr(self, "_editing", None)
            event.input.display = False
            self.table.focus()
            if n is not None and event.value.strip():
                self.app.give_command("CORRECT", segment=n, new_text=event.value)
