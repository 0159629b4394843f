"""The segments of a session as a table: number, time span, transcript, proposed task, state
(the rows as `tui.view.segment_row` makes them from the session)."""

from __future__ import annotations

from rich.text import Text
from textual.coordinate import Coordinate
from textual.geometry import Region
from textual.widgets import DataTable
from textual.widgets.data_table import RowKey

from ites_agent.tui.view import SegmentRow

UNSURE_STYLE = "underline yellow"
"""How a word heard with a low probability is marked in a transcript cell."""
ASKED_STYLE = "bold black on yellow"
"""How the unsure word the agent asks about now is marked ("did you say ...?")."""


class SegmentTable(DataTable):
    """One row per segment; the row key is the segment number."""

    COLUMNS = (("#", 3), ("time (s)", 11), ("transcript", None), ("task", 8), ("state", 8))

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id, cursor_type="row", zebra_stripes=False)

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        for label, width in self.COLUMNS:
            self.add_column(label, width=width, key=label)

    def show_rows(self, rows: tuple[SegmentRow, ...]) -> None:
        """Show these rows (one per segment), keeping the selected row.

        Segments keep their numbers through every edit, so after the first load the cells are
        updated in place (a rebuild would lay the whole table out again on every answer).
        """
        keys = [str(r.index) for r in rows]
        if self.row_count and [k.value for k in self.rows] == keys:
            for row in rows:
                cells = self._cells(row)
                shown = self.get_row(str(row.index))
                if [(c.plain, str(c.style), c.spans) for c in cells] != [
                        (c.plain, str(c.style), c.spans) for c in shown]:
                    self._replace_row(str(row.index), cells)
            return
        selected = self.selected_segment()
        self.clear()
        for row in rows:
            self.add_row(*self._cells(row), key=str(row.index))
        if selected is not None:
            self.select_segment(selected)

    def _replace_row(self, key: str, cells: tuple[Text, ...]) -> None:
        """New cells for one row, repainting that row only.

        Why not `update_cell`: it bumps a counter that is part of every cached cell and line
        of the table, so one changed cell paints all rows again, which was most of the time
        from an answer to the next question on screen. Here the row's data is replaced and
        only its own cached renders are dropped (the line cache, cheap to rebuild from the
        cached rows, is dropped whole). Relies on DataTable's caches as of Textual 8.2
        (tests/test_tui_view.py reads the painted rows back, so a change there shows).
        """
        row_key = RowKey(key)
        index = self.get_row_index(key)
        for column, cell in zip(self.columns, cells, strict=True):
            self._data[row_key][column] = cell
        for cache in (self._cell_render_cache, self._row_render_cache):
            for cached in [k for k in cache.keys() if k[0] == row_key]:
                cache.discard(cached)
        # the formatted cells of the row, cached by (update count, row index): left there,
        # the row kept painting its old state and task (issue 20)
        for cached in [k for k in self._row_renderable_cache.keys() if k[1] == index]:
            self._row_renderable_cache.discard(cached)
        self._line_cache.clear()
        self.refresh_row(index)

    @staticmethod
    def _cells(row: SegmentRow) -> tuple[Text, ...]:
        """The cells of one row, in the row's style; the transcript cut with "…" and its
        unsure words underlined in yellow (the recognizer heard them with a low probability),
        the one the open question asks about in black on yellow."""
        cells = []
        for i, cell in enumerate(row.cells):
            if i != 2:
                cells.append(Text(cell, style=row.style))
                continue
            text = Text(cell, style=row.style, overflow="ellipsis", no_wrap=True)
            if row.unsure:
                text.highlight_words(row.unsure, style=UNSURE_STYLE)
            if row.asked:
                text.highlight_words([row.asked], style=ASKED_STYLE)
            cells.append(text)
        return tuple(cells)

    def transcript_cell_region(self) -> Region:
        """Where the highlighted row's transcript cell is on the screen (for editing it in
        place); the row is scrolled into view first."""
        row = self.cursor_coordinate.row
        self.scroll_to_region(self._get_row_region(row), animate=False, immediate=True)
        cell = self._get_cell_region(Coordinate(row, 2))
        origin = self.content_region.offset - self.scroll_offset
        return Region(origin.x + cell.x, origin.y + cell.y, cell.width, cell.height)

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
