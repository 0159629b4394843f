"""The headless driver: the dialogue answered by a script of recorded replies (for tests).

`ites teach --source FILE --replies REPLIES --headless -o OUT.json` runs the same manager as the
app, but each time the agent listens it takes the next line of REPLIES, a JSON-lines file:

    {"say": "yes"}                      typed text
    {"wav": "replies/ignore_1.wav"}     recorded speech, through the configured recognizer
    {"say": "yes", "repeat": true}      this answer to every further question

Relative WAV paths are read from the REPLIES file's folder. The run writes the task model and a
dialogue log next to it (`OUT.dialogue.jsonl`: one JSON line per utterance, the agent's and the
user's). When the replies run out before the dialogue ends it stops with exit code 3, the
session saved (every decision already is), naming the unanswered question.

`drive()` is the synchronous event loop shared with the voice driver: jobs run inline.
"""

from __future__ import annotations

import datetime as _dt
import json
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ites_agent.config import Settings, get_settings, redact
from ites_agent.dialogue.actions import Action, Emit, Finish, Listen, Run, Say
from ites_agent.dialogue.events import Event, Started, UtteranceHeard
from ites_agent.dialogue.jobs import run_job
from ites_agent.dialogue.manager import DialogueManager, Turn
from ites_agent.errors import ItesError
from ites_agent.session import Session

#: Exit codes of a scripted run.
EXIT_OK, EXIT_FAILED, EXIT_REPLIES_RAN_OUT, EXIT_NO_END = 0, 1, 3, 4
#: A dialogue that asks more than this many questions is taken to be going round in circles.
MAX_QUESTIONS = 400


class RepliesError(ItesError):
    """A REPLIES file that cannot be read; names the file and line."""


@dataclass(frozen=True)
class Reply:
    """One scripted answer."""

    say: str | None = None
    wav: Path | None = None
    repeat: bool = False
    line: int = 0


def load_replies(path: str | Path) -> list[Reply]:
    """Parse a REPLIES file; every problem is one line naming the file and line number."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise RepliesError(f"{path}: replies file not found") from None
    except UnicodeDecodeError:
        raise RepliesError(f"{path}: not a text file") from None
    replies = []
    for number, line in enumerate(lines, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            raw = json.loads(line)
        except json.JSONDecodeError as exc:
            raise RepliesError(f"{path}:{number}: not valid JSON ({exc.msg})") from None
        if not isinstance(raw, dict):
            raise RepliesError(f"{path}:{number}: expected an object like {{\"say\": \"yes\"}}")
        unknown = set(raw) - {"say", "wav", "repeat"}
        if unknown:
            raise RepliesError(f"{path}:{number}: unknown key {sorted(unknown)[0]!r}"
                               " (use say, wav, repeat)")
        if ("say" in raw) == ("wav" in raw):
            raise RepliesError(f"{path}:{number}: give exactly one of \"say\" or \"wav\"")
        if "say" in raw and not isinstance(raw["say"], str):
            raise RepliesError(f"{path}:{number}: \"say\" must be a string")
        wav = None
        if "wav" in raw:
            if not isinstance(raw["wav"], str) or not raw["wav"]:
                raise RepliesError(f"{path}:{number}: \"wav\" must be a file path")
            wav = Path(raw["wav"])
            wav = wav if wav.is_absolute() else path.parent / wav
            if not wav.is_file():
                raise RepliesError(f"{path}:{number}: {wav}: WAV file not found")
        replies.append(Reply(raw.get("say"), wav, bool(raw.get("repeat", False)), number))
    return replies


class DialogueLog:
    """The dialogue log file: one JSON line per utterance, appended as the dialogue goes."""

    def __init__(self, path: Path, append: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not append or not self.path.exists():
            self.path.write_text("", encoding="utf-8")
        self._written = 0

    def write_new(self, turns: list[Turn]) -> None:
        """Append the turns not written yet (flushed at once: a crash loses nothing)."""
        new = turns[self._written:]
        if not new:
            return
        stamp = _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")
        with open(self.path, "a", encoding="utf-8") as f:
            for turn in new:
                line = json.dumps({"at": stamp, **turn.to_json()}, ensure_ascii=False)
                f.write(redact(line) + "\n")
            f.flush()
        self._written = len(turns)


def read_dialogue_log(path: str | Path) -> list[dict]:
    """The lines of a dialogue log."""
    return [json.loads(line) for line in Path(path).read_text(encoding="utf-8").splitlines()
            if line.strip()]


def dialogue_log_path(output: Path | None, session: Session) -> Path:
    """`OUT.dialogue.jsonl` beside the task model, or `dialogue.jsonl` in the session."""
    if output is None:
        return session.path("dialogue.jsonl")
    return Path(output).with_name(Path(output).stem + ".dialogue.jsonl")


@dataclass
class RunResult:
    """How a synchronous dialogue ended."""

    code: int
    taskmodel: Path | None = None
    unanswered: str | None = None
    messages: list[str] = field(default_factory=list)


Answerer = Callable[[Listen], "UtteranceHeard | None"]
Executor = Callable[[Action], Event]


def drive(
    manager: DialogueManager,
    answer: Answerer,
    execute: Executor,
    on_say: Callable[[Say], None] | None = None,
    after_each: Callable[[], None] | None = None,
    start: Event | None = None,
    max_questions: int = MAX_QUESTIONS,
) -> RunResult:
    """Run the manager until it finishes or `answer` has no reply (returns None).

    Jobs (`Run`, `Emit`) are executed inline by `execute`; `on_say` speaks or prints.
    """
    queue: deque[Action] = deque(manager.handle(start or Started()))
    asked = 0
    while True:
        if after_each:
            after_each()
        if not queue:
            return RunResult(EXIT_NO_END, messages=["the dialogue stopped without a question"])
        action = queue.popleft()
        if isinstance(action, Say):
            if on_say:
                on_say(action)
        elif isinstance(action, (Run, Emit)):
            queue.extend(manager.handle(execute(action)))
        elif isinstance(action, Listen):
            asked += 1
            if asked > max_questions:
                return RunResult(EXIT_NO_END, unanswered=action.question, messages=[
                    f"the dialogue did not end after {max_questions} questions"])
            event = answer(action)
            if event is None:
                return RunResult(EXIT_REPLIES_RAN_OUT, unanswered=action.question)
            queue.extend(manager.handle(event))
        elif isinstance(action, Finish):
            if after_each:
                after_each()
            return RunResult(action.code, action.path, messages=list(action.messages))


class ScriptedAnswers:
    """Answers each `Listen` with the next reply; a WAV goes through the recognizer."""

    def __init__(self, replies: list[Reply], settings: Settings | None = None,
                 recognizers=None) -> None:
        from ites_agent.dialogue.voice import Recognizers

        self.replies = list(replies)
        self.settings = settings or get_settings()
        self._next = 0
        self._repeat: Reply | None = None
        self.recognizers = recognizers or Recognizers(self.settings)

    def __call__(self, listen: Listen) -> UtteranceHeard | None:
        """Answer one `Listen` with the next reply (None when they have run out)."""
        if self._repeat is not None:
            reply = self._repeat
        elif self._next < len(self.replies):
            reply = self.replies[self._next]
            self._next += 1
            if reply.repeat:
                self._repeat = reply
        else:
            return None
        if reply.say is not None:
            return UtteranceHeard(reply.say, confidence=1.0, via="typed")
        return self.transcribe(reply.wav, listen)

    def transcribe(self, wav: Path, listen: Listen) -> UtteranceHeard:
        """Recognize a recorded reply as the live app would: cut by voice activity, then
        heard by the recognizer the question's purpose calls for."""
        from dataclasses import replace

        from ites_agent import media
        from ites_agent.dialogue.voice import cut_reply

        speech = cut_reply(media.read_audio(wav, 16000), self.settings)
        if not speech.size:
            return UtteranceHeard("", confidence=0.0, via="speech", source=str(wav))
        return replace(self.recognizers.hear(speech, listen), source=str(wav))


def run_script(
    session: Session,
    replies: list[Reply] | str | Path,
    output: Path | None = None,
    settings: Settings | None = None,
    manager: DialogueManager | None = None,
    answers: ScriptedAnswers | None = None,
    log_path: Path | None = None,
    execute: Executor | None = None,
) -> RunResult:
    """Run the whole dialogue on `session` with scripted replies; writes the dialogue log."""
    settings = settings or get_settings()
    if not isinstance(replies, list):
        replies = load_replies(replies)
    manager = manager or DialogueManager(session, output=output)
    answers = answers or ScriptedAnswers(replies, settings)
    log = DialogueLog(log_path or dialogue_log_path(output, session))
    execute = execute or (lambda action: run_job(action, session, settings))
    result = drive(manager, answers, execute, after_each=lambda: log.write_new(manager.turns))
    log.write_new(manager.turns)
    session.save()
    session.log("dialogue_ended", code=result.code, unanswered=result.unanswered)
    return result
