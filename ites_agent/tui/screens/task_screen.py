"""The task screen: the task sequence with objects, each task's skill parameters (filled, or
empty with the reason), and the sequence warnings; s writes the task model.
"""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import DataTable, Static

from ites_agent.taskmodel import TASKS, TaskModel
from ites_agent.tui.formatting import short_path
from ites_agent.tui.screens.confirm_modal import ConfirmModal
from ites_agent.tui.widgets.key_bar import KeyBar


def _short(value: object, width: int = 34) -> str:
    if isinstance(value, float):
        text = f"{value:.3g}"
    elif isinstance(value, list) and value and isinstance(value[0], list):
        text = f"{len(value)} points"
    elif isinstance(value, list):
        text = "[" + ", ".join(f"{v:.2f}" if isinstance(v, float) else str(v) for v in value) + "]"
    elif isinstance(value, dict):
        text = ", ".join(f"{k}={v}" for k, v in value.items())
    else:
        text = str(value)
    return text if len(text) <= width else text[: width - 1] + "…"


class TaskScreen(Screen):
    """The task model as it is (read from its file once written)."""

    BINDINGS = [
        Binding("s", "save", "save"),
        Binding("escape", "app.show_view('review')", "review"),
    ]

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        yield Static("", id="title")
        yield Static("", id="task-status")
        yield DataTable(id="tasks", cursor_type="row")
        yield DataTable(id="params", cursor_type="row")
        yield Static("", id="warnings")
        yield KeyBar()

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        tasks = self.query_one("#tasks", DataTable)
        for label, width in (("#", 3), ("task", 22), ("object", 10), ("instruction", None)):
            tasks.add_column(label, width=width, key=label)
        params = self.query_one("#params", DataTable)
        for label, width in (("parameter", 24), ("value", 30), ("note", None)):
            params.add_column(label, width=width, key=label)
        self.sync()
        tasks.focus()

    def on_screen_resume(self) -> None:
        """Redraw when this screen comes to the front again."""
        self.sync()

    def sync(self) -> None:
        """Redraw from the written task model, or from the session's steps before stage 2."""
        app = self.app
        self.query_one("#title", Static).update(app.title_line())
        model = app.task_model()
        tasks = self.query_one("#tasks", DataTable)
        tasks.clear()
        self._model = model
        if model is not None:
            self.query_one("#task-status", Static).update(
                f"task model: {short_path(app.taskmodel_path())}  ({len(model.tasks)} tasks)")
            for i, task in enumerate(model.tasks, start=1):
                obj = task.parameters.get("target_object_name")
                tasks.add_row(str(i), f"{task.task} {app.task_name(task.task)}",
                              (obj.value if obj and obj.value else "-"),
                              task.verbal_input or "", key=str(i))
        elif app.session is not None:
            self.query_one("#task-status", Static).update(
                "not written yet: press s to extract the skill parameters and write it")
            for seg in app.session.kept_segments():
                tasks.add_row(str(seg.index), f"{seg.task or '?'} {app.task_name(seg.task)}",
                              seg.object or "-", seg.transcript or "", key=str(seg.index))
        warnings = app.warnings()
        self.query_one("#warnings", Static).update(
            "warnings: " + "; ".join(warnings) if warnings else "no sequence warnings")
        self._show_params()

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        """Handle the data table row highlighted message."""
        if event.data_table.id == "tasks":
            self._show_params()

    def _show_params(self) -> None:
        params = self.query_one("#params", DataTable)
        params.clear()
        model: TaskModel | None = getattr(self, "_model", None)
        tasks = self.query_one("#tasks", DataTable)
        if tasks.row_count == 0:
            return
        if model is None or not model.tasks:  # before stage 2: what will be extracted
            kept = self.app.session.kept_segments() if self.app.session else []
            if not kept:
                return
            label = kept[min(tasks.cursor_row, len(kept) - 1)].task
            if label in TASKS:
                for name, template in TASKS[label].parameters.items():
                    params.add_row(name, Text("-", style="dim"),
                                   Text(f"not extracted yet ({template.description})",
                                        style="dim"))
            return
        row = min(tasks.cursor_row, len(model.tasks) - 1)
        for name, param in model.tasks[row].parameters.items():
            if param.value is None:
                params.add_row(name, Text("empty", style="yellow"),
                               Text(param.reason or "", style="dim"))
            else:
                note = param.source or ""
                if param.coordinate_system:
                    note = f"{note} ({param.coordinate_system})".strip()
                params.add_row(name, _short(param.value), Text(note, style="dim"))

    def action_save(self) -> None:
        """Write the task model after a confirmation."""

        def answered(yes: bool | None) -> None:
            if yes:
                self.app.give_command("SAVE")

        self.app.push_screen(ConfirmModal(self.app.save_question()), answered)
