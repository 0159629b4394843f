"""What the dialogue manager asks its driver to do: the typed actions it answers events with.

Why actions and not calls: the manager knows no screen, speaker or pipeline thread. The Textual
app shows a `Say` in its log and speaks it, the voice loop speaks it, the scripted runner writes
it to the dialogue log; a `Run` is done in a worker thread by the app and inline by the
scripted runner, each answering with a `JobDone` event.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

Purpose = Literal["command", "instruction"]
View = Literal["teach", "review", "tasks"]
JobName = Literal["stage1", "recognize", "stage2"]


@dataclass(frozen=True)
class Action:
    """Base of every action."""


@dataclass(frozen=True)
class Say(Action):
    """Speak (and show) `text`; `key` names the prompt in prompts/dialogue.toml it came from."""

    text: str
    key: str = ""


@dataclass(frozen=True)
class Show(Action):
    """Bring `view` forward; `segment` is the one the dialogue talks about (a row to select)."""

    view: View
    segment: int | None = None


@dataclass(frozen=True)
class Listen(Action):
    """Wait for the user's answer to the question `question` (the text last said).

    `purpose` picks the recognizer (`command` for short replies, `instruction` for steps);
    `hints` are the scene's object names the recognizer should expect (domain biasing).
    """

    purpose: Purpose
    question: str
    key: str = ""
    hints: tuple[str, ...] = ()


@dataclass(frozen=True)
class Save(Action):
    """The session was changed and saved (editing.py saves every decision); redraw from it."""

    what: str = ""


@dataclass(frozen=True)
class Run(Action):
    """Do blocking pipeline work (`stage1`, `recognize`) and answer with `JobDone(job)`."""

    job: JobName


@dataclass(frozen=True)
class Emit(Action):
    """Compile the task model (stage 2) into `path` and answer with `JobDone("stage2")`."""

    path: Path | None = None


@dataclass(frozen=True)
class NoteInstruction(Action):
    """Live teaching: `text` is the instruction of the step that begins now (the live driver
    stores it with the segment it cuts at the next stop)."""

    text: str
    confidence: float | None = None


@dataclass(frozen=True)
class Finish(Action):
    """The dialogue is over; `code` 0 when the task model was written, 1 when it failed."""

    code: int = 0
    path: Path | None = None
    messages: tuple[str, ...] = field(default=())
