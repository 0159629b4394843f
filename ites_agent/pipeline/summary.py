"""The summary a person reads after encoding: one line per segment."""

from __future__ import annotations

from ites_agent.session import Session
from ites_agent.taskmodel import TASKS, TaskModel


def summary_lines(session: Session, model: TaskModel | None = None) -> list[str]:
    """One line per step: span, transcript, task, object, parameters that stayed empty and why."""
    lines = []
    tasks = iter(model.tasks) if model else iter(())
    for seg in session.state.segments:
        span = f"{seg.start_s:6.2f}-{seg.end_s:6.2f}s"
        said = f'"{seg.transcript}"' if seg.transcript else "(no speech)"
        if seg.state != "kept":
            lines.append(f"{seg.index:2d} {span} {said} -> {seg.state}")
            continue
        if seg.task not in TASKS:
            lines.append(f"{seg.index:2d} {span} {said} -> not encoded ({seg.task or 'no task'})")
            continue
        task = next(tasks, None)
        empty = []
        if task is not None:
            empty = [f"{n} ({p.reason})" for n, p in task.parameters.items()
                     if p.value is None and n != "target_object_attribute"]
        obj = seg.object or "-"
        conf = f"{seg.task_confidence:.2f}" if seg.task_confidence is not None else "?"
        line = f"{seg.index:2d} {span} {said} -> {seg.task} ({conf}) object={obj}"
        if empty:
            line += "; empty: " + "; ".join(empty)
        lines.append(line)
    return lines
