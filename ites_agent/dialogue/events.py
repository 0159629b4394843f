"""What happens to the dialogue: the typed events its drivers feed the manager.

Why typed events: the Textual app, the hands-free voice loop and the scripted runner all drive
the same `DialogueManager`, and each turns its own world (a key press, a microphone, a line of a
JSON script, a camera's stop detector) into these few frozen dataclasses. The manager never
sees a widget or a device, so it can be tested by feeding events and reading the actions out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np


@dataclass(frozen=True)
class Event:
    """Base of every event."""


@dataclass(frozen=True)
class Started(Event):
    """The driver is ready: a session is open. `live` when a camera drives stop-and-go teaching."""

    live: bool = False


@dataclass(frozen=True)
class HandStopped(Event):
    """The live stop detector saw the hand stop (a step ended, an instruction may follow)."""

    t_s: float | None = None
    frame: int | None = None


@dataclass(frozen=True)
class HandMoving(Event):
    """The hand moves again after a stop (the demonstrator is showing the step)."""

    t_s: float | None = None
    frame: int | None = None


@dataclass(frozen=True)
class UtteranceHeard(Event):
    """The user answered: typed (`via="typed"`), or spoken and recognized (`via="speech"`)."""

    text: str
    confidence: float | None = None
    audio: np.ndarray | None = field(default=None, compare=False, repr=False)
    via: Literal["typed", "speech"] = "typed"
    engine: str | None = None
    source: str | None = None
    """Where the reply came from (a WAV path of a script), for the dialogue log."""
    alternatives: tuple[str, ...] = ()
    """What else the recognizer may have heard (its other hypotheses), for the log."""
    earlier: bool = False
    """Live teaching: said in a pause before the one the agent has prompted since (a slow
    recognizer answered after the hand stopped again). Acknowledged briefly; the question of
    the pause now stays open."""


@dataclass(frozen=True)
class KeyPressed(Event):
    """A command key (see `KEYMAP` in manager.py); `segment` is the row selected on screen."""

    key: str
    segment: int | None = None


@dataclass(frozen=True)
class SegmentTranscribed(Event):
    """Live teaching: the driver cut segment `index` and transcribed its instruction."""

    index: int
    text: str | None
    confidence: float | None = None


@dataclass(frozen=True)
class StepEncoded(Event):
    """Live teaching: the task of segment `index` was recognized."""

    index: int
    task: str
    confidence: float | None = None
    object: str | None = None


@dataclass(frozen=True)
class JobDone(Event):
    """A blocking job the manager asked for (a `Run` or `Emit` action) has finished.

    `error` is the one-line message of an `ItesError` when it failed.
    """

    job: str
    warnings: tuple[str, ...] = ()
    path: Path | None = None
    error: str | None = None
    result: Any = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class CommandGiven(Event):
    """A command a screen built directly (an inline transcript edit, the task picker, a key).

    `intent` is one of the reply intents (IGNORE, MERGE, CORRECT...) or KEEP / FINISH.
    """

    intent: str
    segment: int | None = None
    segment2: int | None = None
    new_text: str | None = None
    task: str | None = None
    direction: str | None = None
