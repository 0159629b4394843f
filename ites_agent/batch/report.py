"""What a person sees of a batch on stderr: a progress bar while it runs, a table at the end.

Why separate from the run: the run hands each settled result to a callback and returns a report;
this module draws them with rich on stderr (stdout carries the JSON summary), and draws plain
lines when stderr is not a terminal (a log file, CI).
"""

from __future__ import annotations

import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ites_agent.batch.jobs import JobResult
from ites_agent.batch.run import BatchReport

_STYLE = {"done": "green", "skipped": "cyan", "failed": "bold red"}


class BatchProgress:
    """A context manager whose `update` is the batch's `on_result` callback."""

    def __init__(self, total: int, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        self.total = total
        self._bar: Progress | None = None
        self._task = None

    def __enter__(self) -> BatchProgress:
        if self.console.is_terminal:
            self._bar = Progress(TextColumn("ites batch"), BarColumn(), MofNCompleteColumn(),
                                 TimeElapsedColumn(), TextColumn("{task.description}"),
                                 console=self.console, transient=True)
            self._bar.start()
            self._task = self._bar.add_task("", total=self.total)
        return self

    def update(self, result: JobResult, finished: int, total: int) -> None:
        """Advance the bar (or write a line) for one settled recording."""
        name = Path(result.video).name
        if self._bar is not None:
            self._bar.update(self._task, completed=finished, description=f"{result.status} {name}")
        else:
            sys.stderr.write(f"ites: batch {finished}/{total} {result.status} {name}"
                             + (f": {result.error}" if result.error else "") + "\n")

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()


def summary_table(report: BatchReport) -> Table:
    """One row per recording: status, attempts, tasks, seconds, error."""
    counts = report.counts()
    table = Table(title=f"ites batch: {counts['done']} done, {counts['skipped']} skipped, "
                        f"{counts['failed']} failed in {report.seconds:.1f} s "
                        f"({report.runner}, {report.workers} workers)")
    for column in ("recording", "status", "tries", "tasks", "s", "error"):
        table.add_column(column, overflow="fold")
    for r in report.results:
        table.add_row(Path(r.video).name, f"[{_STYLE[r.status]}]{r.status}[/]", str(r.attempts),
                      str(r.n_tasks if r.n_tasks is not None else "-"), f"{r.seconds:.1f}",
                      r.error or "")
    return table


def print_summary(report: BatchReport, console: Console | None = None) -> None:
    """The table on stderr, and where the dataset and summary are."""
    console = console or Console(stderr=True)
    console.print(summary_table(report))
    console.print(f"dataset: {report.dataset}", highlight=False)
