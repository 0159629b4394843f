"""The task screen: the task sequence with objects, each task's skill parameters (filled, or
empty with the reason), the highlighted parameter in full, and the sequence warnings; s writes
the task model, escape goes back to the review.

Steps are numbered by their segment, as on the review screen and in what the agent says.
"""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.widgets import DataTable, Static

from ites_agent.taskmodel import TASKS, TaskModel
from ites_agent.tui.formatting import short_path, show_text
from ites_agent.tui.screens.base import ViewScreen
from ites_agent.tui.screens.confirm_modal import ConfirmModal
from ites_agent.tui.view import AppView, task_numbers
from ites_agent.tui.widgets.key_bar import KeyBar


def value_text(value: object) -> str:
    """A parameter value as a person reads it: numbers to 3 digits, a Labanotation object as
    `segment direction` pairs, nothing missing shown as "-" (never Python's `None`)."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list) and value and isinstance(value[0], list):
        return f"{len(value)} points"
    if isinstance(value, list):
        return "[" + ", ".join(value_text(v) if isinstance(v, float) else str(v)
                               for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k.replace('_', ' ')} {value_text(v)}" for k, v in value.items())
    return str(value)


class TaskScreen(ViewScreen):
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
        yield Static("", id="param-detail")
        yield Static("", id="warnings")
        yield KeyBar()

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        tasks = self.query_one("#tasks", DataTable)
        for label, width in (("#", 3), ("task", 22), ("object", 10), ("instruction", None)):
            tasks.add_column(label, width=width, key=label)
        params = self.query_one("#params", DataTable)
        for label, width in (("parameter", 22), ("value", 30), ("note", None)):
            params.add_column(label, width=width, key=label)
        self._model: TaskModel | None = None
        self._numbers: list[int] = []
        self._shown: tuple | None = None
        super().on_mount()
        tasks.focus()

    def draw(self, view: AppView) -> None:
        """The task model of `view` (or the steps before it is written) and the warnings."""
        app = self.app
        self.draw_header(view)
        model = app.task_model()
        key = (view.taskmodel, id(model), view.steps)
        if key != self._shown:  # the tables are rebuilt only when what they show changed
            self._shown = key
            self._fill(view, model)
        show_text(self.query_one("#warnings", Static),
                  "warnings: " + "; ".join(view.warnings) if view.warnings
                  else "no sequence warnings")

    def _fill(self, view: AppView, model: TaskModel | None) -> None:
        app = self.app
        tasks = self.query_one("#tasks", DataTable)
        row = tasks.cursor_row
        tasks.clear()
        self._model = model
        self._numbers = []
        status = self.query_one("#task-status", Static)
        if model is not None:
            status.update(f"task model: {short_path(view.taskmodel, 60)}  "
                          f"({len(model.tasks)} tasks)")
            numbers = task_numbers(app.session, model)
            for i, task in enumerate(model.tasks):
                obj = task.parameters.get("target_object_name")
                n = numbers[i]
                self._numbers.append(n)
                tasks.add_row(str(n) if n else "-", f"{task.task} {app.task_name(task.task)}",
                              (obj.value if obj and obj.value else "-"),
                              task.verbal_input or "", key=str(i))
        else:
            status.update("not written yet: press s to extract the skill parameters and write it")
            for step in view.steps:
                self._numbers.append(step.index)
                name = f"{step.task or '?'} {app.task_name(step.task or None)}"
                tasks.add_row(str(step.index), name, "-", step.text, key=str(step.index))
        if tasks.row_count:
            tasks.move_cursor(row=min(row, tasks.row_count - 1))
        self._show_params()

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        """Another task or parameter is highlighted."""
        if event.data_table.id == "tasks":
            self._show_params()
        else:
            self._show_detail()

    def _show_params(self) -> None:
        params = self.query_one("#params", DataTable)
        params.clear()
        self._rows: list[tuple[str, str, str]] = []
        model = self._model
        tasks = self.query_one("#tasks", DataTable)
        if tasks.row_count == 0:
            self._show_detail()
            return
        row = min(tasks.cursor_row, tasks.row_count - 1)
        if model is None or not model.tasks:  # before stage 2: what will be extracted
            kept = self.app.session.kept_segments() if self.app.session else []
            label = kept[row].task if row < len(kept) else None
            if label in TASKS:
                for name, template in TASKS[label].parameters.items():
                    note = f"not extracted yet ({template.description})"
                    self._rows.append((name, "-", note))
                    params.add_row(name, Text("-", style="dim"), Text(note, style="dim"))
            self._show_detail()
            return
        for name, param in model.tasks[min(row, len(model.tasks) - 1)].parameters.items():
            if param.value is None:
                note = param.reason or ""
                self._rows.append((name, "empty", note))
                params.add_row(name, Text("empty", style="yellow"), Text(note, style="dim"))
            else:
                note = param.source or ""
                if param.coordinate_system:
                    note = f"{note} ({param.coordinate_system})".strip()
                value = value_text(param.value)
                self._rows.append((name, value, note))
                params.add_row(name, Text(value, overflow="ellipsis", no_wrap=True),
                               Text(note, style="dim", overflow="ellipsis", no_wrap=True))
        self._show_detail()

    def _show_detail(self) -> None:
        """The highlighted parameter in full (a cell cuts long values and notes)."""
        params = self.query_one("#params", DataTable)
        rows = getattr(self, "_rows", [])
        text = ""
        if rows and params.row_count:
            name, value, note = rows[min(params.cursor_row, len(rows) - 1)]
            text = f"{name}: {value}" + (f"  ({note})" if note else "")
        show_text(self.query_one("#param-detail", Static), text)

    def action_save(self) -> None:
        """Write the task model after a confirmation."""

        def answered(yes: bool | None) -> None:
            if yes:
                self.app.give_command("SAVE")

        self.app.push_screen(ConfirmModal(self.app.save_question()), answered)
