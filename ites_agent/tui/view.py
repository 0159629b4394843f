"""What the screens show, as one value derived from the session and the dialogue.

Why one derived value (after Posting, whose widgets follow reactive state): the screens used
to read pieces of the app's state whenever something told them to redraw, and a screen that
was not told (under a modal, in the background, after an answer that started a job) kept
showing rows, a status or a question that were no longer true. Here `build_view` computes
everything a screen shows from the session, the manager and the app's own status after every
event; the app holds the result in a reactive attribute, and each screen draws it whenever it
changes and when it comes to the front. Nothing is shown that is not in the session or the
dialogue, and no screen keeps a copy of its own.

Numbering: a step is called by its segment number everywhere (the table, the steps pane, the
task screen, the agent's read-back): numbers never shift when a segment is left out.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from ites_agent.dialogue.manager import DialogueManager, Turn
from ites_agent.session import SESSION_FILE, SegmentRecord, Session
from ites_agent.speech.context import unsure_words
from ites_agent.taskmodel import TaskModel


class ViewSource(Protocol):
    """What the view is derived from (the app provides it; the view never imports the app)."""

    session: Session | None
    manager: DialogueManager | None
    video: Path | None
    status: str
    progress: tuple[str, int, int] | None

_PROPOSAL_WORD = {"ignore": "ignore?", "merge_next": "merge?", "merge_previous": "merge?",
                  "split": "split?"}
_STATE_STYLE = {"kept": "green", "ignored": "dim", "merged": "dim italic"}
_SENTENCE_END = re.compile(r'(?<=[.!?])\s+|(?<=[.!?]")\s+')


@dataclass(frozen=True)
class SegmentRow:
    """One row of the review table: the cells as shown and the row's style."""

    index: int
    cells: tuple[str, str, str, str, str]
    style: str
    unsure: tuple[str, ...] = ()
    """Words of the transcript the recognizer was unsure of (marked in the cell)."""
    asked: str = ""
    """The unsure word the open question asks about ("did you say ...?"), marked apart."""

    @property
    def task(self) -> str:
        """The task cell."""
        return self.cells[3]

    @property
    def state(self) -> str:
        """The state cell."""
        return self.cells[4]


@dataclass(frozen=True)
class StepRow:
    """A kept segment as a step: its segment number, instruction and task."""

    index: int
    text: str
    task: str


@dataclass(frozen=True)
class AppView:
    """Everything the screens show; equal values draw the same screen."""

    title: str
    now: str
    """The open question, or what the agent is doing, or the last thing it said."""
    asking: bool
    """`now` is an open question (shown question first when it does not fit)."""
    note: str = ""
    """What the app does about the open question ("listening..."), shown in the answer line
    so that it never hides the question."""
    rows: tuple[SegmentRow, ...] = ()
    steps: tuple[StepRow, ...] = ()
    turns: tuple[Turn, ...] = ()
    warnings: tuple[str, ...] = ()
    progress: tuple[str, int, int] | None = None
    taskmodel: str | None = None
    """This session's task model file, once written."""


def segment_row(seg: SegmentRecord, unsure: tuple[str, ...] = (), asked: str = "") -> SegmentRow:
    """The row of one segment: number, time span, transcript, task, state (and the words
    of the transcript heard with a low probability, to mark; the one asked about now)."""
    style = _STATE_STYLE.get(seg.state, "")
    state = seg.state if seg.state != "merged" else f"→{seg.merged_into}"
    if seg.state == "kept" and seg.proposal:
        state = _PROPOSAL_WORD.get(seg.proposal, seg.proposal)
        style = "bold yellow"
    text = " ".join((seg.transcript or "").split()) or "(no speech)"
    task = seg.task or ("" if seg.state != "kept" else "?")
    if seg.task_from_user:
        task += "*"
    return SegmentRow(seg.index, (str(seg.index), f"{seg.start_s:5.1f}-{seg.end_s:5.1f}", text,
                                  task, state), style, unsure, asked)


def question_first(text: str) -> str:
    """A question with its asking sentence first: "Shall I write the task model? That makes
    5 steps: ..." (the sentences after the question, such as "Say yes to leave it as it is.",
    stay right after it). Used when the whole question does not fit its lines."""
    sentences = [s for s in _SENTENCE_END.split(text.strip()) if s]
    for i, sentence in enumerate(sentences):
        if sentence.rstrip('"').endswith("?"):
            return " ".join(sentences[i:] + sentences[:i])
    return text


def taskmodel_path(session: Session) -> Path | None:
    """The session's task model file, if one was written.

    A session folder copied elsewhere still records the original folder's file; a path that
    lies inside another session folder is read inside this one instead (so a copy never
    shows, or overwrites, the original's task model)."""
    stored = session.state.taskmodel_file
    if not stored:
        return None
    path = Path(stored)
    root = session.root.resolve()
    for parent in path.parents:
        if (parent / SESSION_FILE).is_file():
            if parent.resolve() != root:
                return root / path.relative_to(parent)
            break
    return path


def task_numbers(session: Session | None, model: TaskModel) -> list[int | None]:
    """The segment number of each task of a written model (found by its first frame), so
    the task screen numbers steps as the review and the agent do; None where no segment
    of the session starts there."""
    starts = {s.start_frame: s.index for s in session.state.segments} if session else {}
    return [starts.get(t.segment.start_frame) if t.segment is not None else None
            for t in model.tasks]


def now_text(app: ViewSource) -> tuple[str, bool]:
    """What the user should read now, and whether it is an open question: the question while
    one is open (a status such as "listening..." is then a note beside it), else the status,
    the job at work, or the last thing the agent said."""
    m = app.manager
    if m is not None and m.job is None and m.question is not None and m.question.text:
        return m.question.text, True
    if app.status:
        return app.status, False
    if m is None:
        return "Starting...", False
    if m.job is not None:
        stage = app.progress[0] if app.progress else m.job
        if app.progress and app.progress[2]:
            stage += f" {app.progress[1]}/{app.progress[2]}"
        return f"Working ({m.job}): {stage}...", False
    agent = [t for t in m.turns if t.speaker == "agent"]
    return (agent[-1].text if agent else ""), False


def title_line(app: ViewSource) -> str:
    """Session, video and segment count for the top line.

    A video the session records itself (live teaching, a replay) is named by the session alone:
    its file is always `recording/color.mkv`, which says nothing the session name does not, and
    it has none before the recording starts."""
    if app.session is None:
        return "ITES" + (f" · {app.video.name}" if app.video else "")
    root = app.session.root
    video = Path(app.session.state.inputs.video or "")
    own = not video.name or video.resolve().parent.parent == root.resolve()
    shown = "" if own else f" · {video.name}"
    n = len(app.session.state.segments)
    kept = len(app.session.kept_segments())
    return f"ITES{shown} · session {root.name} · {n} segments, {kept} kept"


def build_view(app: ViewSource) -> AppView:
    """The screens' content now, from the session, the dialogue and the app's status."""
    now, asking = now_text(app)
    note = app.status if asking else ""
    session = app.session
    if session is None:
        return AppView(title=title_line(app), now=now, asking=asking, note=note,
                       progress=app.progress)
    extra = session.state.extra
    q = app.manager.question if app.manager is not None and app.manager.job is None else None
    asked = (q.segment, q.word) if q is not None and q.word else (None, "")
    rows = tuple(segment_row(s, tuple(unsure_words(extra, s.index, s.transcript)),
                             asked[1] if s.index == asked[0] else "")
                 for s in session.state.segments)
    steps = tuple(StepRow(s.index, " ".join((s.transcript or "").split()) or "-",
                          s.task or "") for s in session.kept_segments())
    path = taskmodel_path(session)
    return AppView(
        title=title_line(app), now=now, asking=asking, note=note, rows=rows, steps=steps,
        turns=tuple(app.manager.turns) if app.manager else (),
        warnings=tuple(app.manager.warnings) if app.manager else (),
        progress=app.progress,
        taskmodel=str(path) if path is not None and path.is_file() else None,
    )
