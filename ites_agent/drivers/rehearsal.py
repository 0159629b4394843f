"""A live teaching session rehearsed without a screen: a recording replayed as the camera and
microphone, the user's answers from a script of timed replies.

Why: live stop-and-go teaching (prompt at each stop, listening at each pause, read-back at the
end) is the main use, and without this it is reached only with hardware in front of a person.
`rehearse()` runs the live driver (`drivers.live.LiveTeaching`) on a source exactly as for a
Kinect or a webcam. The demonstrator's own voice on the recording answers the agent at each
pause. A REPLIES file (JSON lines, the format of `drivers.script`) adds the user's answers:

    {"at": 12.3, "say": "redo"}     said at 12.3 s of the recording (during the demonstration)
    {"at": 40, "wav": "yes.wav"}    a recorded answer, heard by the recognizer
    {"say": "yes", "repeat": true}  no time: answers the review's questions in order

A timed reply whose time comes while the recording plays is given to the dialogue then, as if
spoken at that moment (an instruction for the step of its pause, or a command); the others answer
the questions of the review that follows, in file order. Every decision is saved as it is made
(the live driver saves each segment it cuts, the manager each answer), and the dialogue log is
appended line by line, so a crash loses nothing said so far.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ites_agent.capture.recorder import RECORDING_DIR
from ites_agent.config import Settings
from ites_agent.dialogue.actions import Listen
from ites_agent.dialogue.events import Started, UtteranceHeard
from ites_agent.dialogue.jobs import run_job
from ites_agent.dialogue.manager import DialogueManager
from ites_agent.drivers.live import LiveTeaching
from ites_agent.drivers.script import DialogueLog, ScriptedAnswers, dialogue_log_path
from ites_agent.voice.dispatch import drive


@dataclass
class Rehearsal:
    """How a rehearsal ended: the live part (`live`) and the review's `RunResult` (`review`)."""

    live: Any
    review: Any
    log_path: Path
    said: list[tuple[str, str]] = field(default_factory=list)
    """(speaker, text) of the conversation, in order (`agent` / `user`)."""

    @property
    def code(self) -> int:
        return self.review.code


class TurnEcho:
    """Passes each new turn of the conversation to `show(speaker, text)` once, and writes it to
    the dialogue log at once: both read the manager's turns, the one record of what was said."""

    def __init__(self, manager, log, show: Callable[[str, str], None] | None) -> None:
        self.manager = manager
        self.log = log
        self.show = show
        self._shown = 0
        self.said: list[tuple[str, str]] = []

    def __call__(self, *_: Any) -> None:
        turns = self.manager.turns
        for turn in turns[self._shown:]:
            self.said.append((turn.speaker, turn.text))
            if self.show is not None:
                self.show(turn.speaker, turn.text)
        self._shown = len(turns)
        self.log.write_new(turns)


def reply_time(reply) -> float | None:
    """A reply's time in the recording (`"at"`), or None for a review answer."""
    at = getattr(reply, "at", None)
    return None if at is None else float(at)


def rehearse(
    source,
    session,
    replies: list,
    *,
    output: Path | None = None,
    settings: Settings,
    show: Callable[[str, str], None] | None = None,
    on_event: Callable[[Any], None] | None = None,
    record: bool = True,
    log_path: Path | None = None,
    recognizer=None,
    manager=None,
    review_replies: Callable[[Any], list] | None = None,
) -> Rehearsal:
    """Rehearse live teaching on `source` (opened or not) into `session`, answered by `replies`
    (`Reply`s of the script format, with an optional `at`); the task model goes to `output`.

    `show(speaker, text)` sees every line of the conversation as it is said.
    `review_replies(session)`, when given, adds replies made once the demonstration is over
    (a scripted user who reads the steps on screen before answering). The result's
    `code` is the script's exit code (0: the task model was written; 3: the replies ran out,
    the session saved and resumable with `ites review`)."""
    log_file = log_path or dialogue_log_path(output, session)
    answers = ScriptedAnswers([], settings)
    if session.reached("transcribed"):
        # resumed after its demonstration: only the review is left, answered by the replies
        # that have no time (the timed ones were said during the demonstration)
        manager = manager or DialogueManager(session, output=output, settings=settings)
        echo = TurnEcho(manager, DialogueLog(log_file, append=True), show)
        result = None
        answers.replies = [r for r in replies if reply_time(r) is None]
        pending = manager.handle(Started())
    else:
        if session.state.segments or (Path(session.root) / RECORDING_DIR).exists():
            _set_aside(session)  # a replay that stopped mid-way: played again from the start
        manager = manager or DialogueManager(session, output=output, live=True,
                                             settings=settings)
        echo = TurnEcho(manager, DialogueLog(log_file, append=True), show)
        live = LiveTeaching(source, session, manager=manager, settings=settings, record=record,
                            on_event=on_event, on_action=echo, recognizer=recognizer)
        for number, reply in enumerate(replies):
            at = reply_time(reply)
            if at is not None:
                live.schedule(at, _reply_event(reply, answers, live), tag=number)
        result = live.run()
        echo()
        spent = set(result.spent)
        answers.replies = [r for i, r in enumerate(replies) if i not in spent]
        pending = result.pending
    if review_replies is not None:
        answers.replies = answers.replies + list(review_replies(session))
    review = drive(manager, answers,
                   lambda action: run_job(action, session, settings),
                   after_each=echo, actions=pending)
    echo()
    session.save()
    session.log("rehearsal_ended", code=review.code, unanswered=review.unanswered,
                live=result.reason if result is not None else "resumed")
    return Rehearsal(live=result, review=review, log_path=log_file, said=echo.said)


def _set_aside(session) -> None:
    """A session whose replay stopped before the demonstration ended (a crash): what it cut is
    set aside, not deleted (`recording/` renamed `recording.stopped-N/`, the segments logged),
    so the demonstration plays again from its start into the same session."""
    root = Path(session.root)
    old = root / RECORDING_DIR
    if old.exists():
        n = 1
        while (root / f"{RECORDING_DIR}.stopped-{n}").exists():
            n += 1
        old.rename(root / f"{RECORDING_DIR}.stopped-{n}")
    session.log("replay_restarted", segments=len(session.state.segments))
    session.state.segments = []
    session.state.stops = []
    session.save()


def _reply_event(reply, answers, live) -> Callable[[], Any]:
    """The event a timed reply becomes when its time comes: typed text as typed, a WAV heard
    by the recognizer the current question calls for."""
    def make():
        if reply.say is not None:
            return UtteranceHeard(reply.say, confidence=1.0, via="typed")
        listen = live.last_listen or Listen("instruction", "")
        return answers.transcribe(reply.wav, listen)

    return make
