"""The segments of a session as a table: number, time span, transcript, proposed task, state."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import DataTable

from ites_agent.session import SegmentRecord, Session

_STATE_STYLE = {"kept": "green", "ignored": "dim", "merged": "dim italic"}


def proposal_text(seg: SegmentRecord) -> str:
    """The proposal as a short word for the table."""
    return {"ignore": "ignore?", "merge_next": "merge?", "merge_previous": "merge?",
            "split": "split?"}.get(seg.proposal or "", seg.proposal or "")


class SegmentTable(DataTable):
    """One row per segment; the row key is the segment number."""

    COLUMNS = (("#", 3), ("time (s)", 11), ("transcript", None), ("task", 8), ("state", 8))

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id, cursor_type="row", zebra_stripes=False)

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        for label, width in self.COLUMNS:
            self.add_column(label, width=width, key=label)

    def load(self, session: Session) -> None:
        """Show the session's segments, keeping the selected row.

        Segments keep their numbers through every edit, so after the first load the cells are
        updated in place (a rebuild would lay the whole table out again on every answer).
        """
        keys = [str(s.index) for s in session.state.segments]
        if self.row_count and [k.value for k in self.rows] == keys:
            for seg in session.state.segments:
                for column, cell in zip(self.columns, self._cells(seg), strict=True):
                    old = self.get_cell(str(seg.index), column)
                    if (old.plain, str(old.style)) != (cell.plain, str(cell.style)):
                        self.update_cell(str(seg.index), column, cell)
            return
        selected = self.selected_segment()
        self.clear()
        for seg in session.state.segments:
            self.add_row(*self._cells(seg), key=str(seg.index))
        if selected is not None:
            self.select_segment(selected)

    @staticmethod
    def _cells(seg: SegmentRecord) -> tuple[Text, ...]:
        """The row of one segment."""
        style = _STATE_STYLE.get(seg.state, "")
        state = seg.state if seg.state != "merged" else f"→{seg.merged_into}"
        if seg.state == "kept" and seg.proposal:
            state = proposal_text(seg)
            style = "bold yellow"
        text = (seg.transcript or "").strip() or "(no speech)"
        task = seg.task or ("" if seg.state != "kept" else "?")
        if seg.task_from_user:
            task += "*"
        return (
            Text(str(seg.index), style=style),
            Text(f"{seg.start_s:5.1f}-{seg.end_s:5.1f}", style=style),
            Text(text, style=style, overflow="ellipsis", no_wrap=True),
            Text(task, style=style),
            Text(state, style=style),
        )

    def selected_segment(self) -> int | None:
        """The segment number of the highlighted row."""
        if self.row_count == 0:
            return None
        try:
            key = self.coordinate_to_cell_key(self.cursor_coordinate).row_key
        except Exception:  # no cursor yet
            return None
        return int(key.value) if key and key.value is not None else None

    def select_segment(self, index: int) -> None:
        """Move the cursor to segment `index` (when it is in the table)."""
        try:
            row = self.get_row_index(str(index))
        except Exception:
            return
        self.move_cursor(row=row)
