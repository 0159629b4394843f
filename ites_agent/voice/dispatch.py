"""Carrying out the dialogue manager's actions: one dispatcher by type, and the one loop.

Why by type: the manager answers every event with typed actions (`dialogue.actions`), and each
driver (the app, the voice loop, the live driver, the scripted runner) carries them out. Before
this module there were three ways of doing it, one dispatching on type names as strings. A
`Dispatcher` maps action classes to handlers and looks an action up by its class, then by its
bases (so a subclass is carried out as its parent unless it has a handler of its own); an
action with no handler is an error, not silently dropped.

`drive` is the synchronous event loop of the headless runner and the hands-free loop: it asks
the manager, carries out the actions in order, runs jobs inline and stops when the dialogue
finishes or nobody answers. A `Say` handler may return the user's answer (a barge-in cut the
read-back short): the rest of the read-back is skipped and the answer goes to the manager.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ites_agent.dialogue.actions import (
    Action,
    Emit,
    Finish,
    Listen,
    NoteInstruction,
    Run,
    Save,
    Say,
    Show,
)
from ites_agent.dialogue.events import Event, Started, UtteranceHeard

#: Exit codes of a synchronous dialogue.
EXIT_OK, EXIT_FAILED, EXIT_REPLIES_RAN_OUT, EXIT_NO_END = 0, 1, 3, 4
#: A dialogue that asks more than this many questions is taken to be going round in circles.
MAX_QUESTIONS = 400

Handler = Callable[[Any], Any]


class Dispatcher:
    """Actions carried out by their type: `Dispatcher({Say: speak, Show: show, ...})`."""

    def __init__(self, handlers: Mapping[type[Action], Handler]) -> None:
        self.handlers: dict[type, Handler] = dict(handlers)

    def handler(self, action: Action) -> Handler:
        """The handler of `action`'s class, or of its nearest base that has one."""
        for cls in type(action).__mro__:
            if cls in self.handlers:
                return self.handlers[cls]
        raise TypeError(f"no handler for the action {type(action).__name__}")

    def __call__(self, action: Action) -> Any:
        """Carry out one action; returns what its handler returns."""
        return self.handler(action)(action)


def ignore(_action: Action) -> None:
    """The handler of an action this driver has nothing to do for."""


@dataclass
class RunResult:
    """How a synchronous dialogue ended."""

    code: int
    taskmodel: Path | None = None
    unanswered: str | None = None
    messages: list[str] = field(default_factory=list)


Answerer = Callable[[Listen], "UtteranceHeard | None"]
Executor = Callable[[Action], Event]


class _Stop(Exception):
    def __init__(self, result: RunResult) -> None:
        self.result = result


def drive(
    manager: Any,
    answer: Answerer,
    execute: Executor,
    on_say: Callable[[Say], UtteranceHeard | None] | None = None,
    after_each: Callable[[], None] | None = None,
    start: Event | None = None,
    max_questions: int = MAX_QUESTIONS,
    on_action: Callable[[Action], None] | None = None,
    actions: list[Action] | None = None,
) -> RunResult:
    """Run `manager` (anything with `handle(event) -> list[Action]`) until it finishes or
    `answer` has no reply (returns None).

    Jobs (`Run`, `Emit`) are executed inline by `execute`; `on_say` speaks or prints (and may
    return a barge-in answer); `on_action` sees every action (a screen, a log). `actions`
    continues a dialogue from actions already answered (the review after live teaching)
    instead of starting it with `start`.
    """
    queue: deque[Action] = deque(actions if actions is not None
                                 else manager.handle(start or Started()))
    asked = 0

    def feed(event: Event) -> None:
        queue.extend(manager.handle(event))

    def say(action: Say) -> None:
        barged = on_say(action) if on_say else None
        if barged is not None:
            # the user cut the read-back short: skip the rest of it, up to the question
            while queue and isinstance(queue[0], Say | Show | Save):
                queue.popleft()
            if queue and isinstance(queue[0], Listen):
                queue.popleft()
            feed(barged)

    def listen(action: Listen) -> None:
        nonlocal asked
        asked += 1
        if asked > max_questions:
            raise _Stop(RunResult(EXIT_NO_END, unanswered=action.question, messages=[
                f"the dialogue did not end after {max_questions} questions"]))
        event = answer(action)
        if event is None:
            raise _Stop(RunResult(EXIT_REPLIES_RAN_OUT, unanswered=action.question))
        feed(event)

    def finish(action: Finish) -> None:
        if after_each:
            after_each()
        raise _Stop(RunResult(action.code, action.path, messages=list(action.messages)))

    dispatch = Dispatcher({
        Say: say,
        Listen: listen,
        Run: lambda action: feed(execute(action)),
        Emit: lambda action: feed(execute(action)),
        Finish: finish,
        Show: ignore,
        Save: ignore,
        NoteInstruction: ignore,
    })
    try:
        while True:
            if after_each:
                after_each()
            if not queue:
                return RunResult(EXIT_NO_END, messages=["the dialogue stopped without a question"])
            action = queue.popleft()
            if on_action:
                on_action(action)
            dispatch(action)
    except _Stop as stop:
        return stop.result


__all__ = ["EXIT_FAILED", "EXIT_NO_END", "EXIT_OK", "EXIT_REPLIES_RAN_OUT", "MAX_QUESTIONS",
           "Dispatcher", "RunResult", "drive", "ignore"]
