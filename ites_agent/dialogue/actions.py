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
class Expect:
    """What the answer to a question may hold: the context the recognizers hear it in.

    Data only (the dialogue knows no recognizer): the voice loop rebuilds the command grammar
    from it for each question and rescores a free reply's hypotheses against it, so a segment
    number that does not exist, or a word foreign to the scene, loses to one that fits.
    """

    segments: int = 0
    """Segment numbers 1..`segments` may be said (0: not known)."""
    answers: tuple[str, ...] = ()
    """What the question asks for: `yesno`, `task`, `instruction`, `command`, `word` (a word
    of the transcript said again: "did you say "Rasp"?" -> "grasp")."""
    tasks: tuple[str, ...] = ()
    """Task names as the user says them ("grasping", "picking up")."""
    words: tuple[str, ...] = ()
    """The scene's words: its objects and the words of its transcripts."""


@dataclass(frozen=True)
class Listen(Action):
    """Wait for the user's answer to the question `question` (the text last said).

    `purpose` picks the recognizer (`command` for short replies, `instruction` for steps);
    `hints` are the scene's object names the recognizer should expect (domain biasing);
    `expect` is what the answer may hold (hearing in context).
    """

    purpose: Purpose
    question: str
    key: str = ""
    hints: tuple[str, ...] = ()
    expect: Expect = field(default_factory=Expect)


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
