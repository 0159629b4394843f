"""The headless driver: the dialogue answered by a script of recorded replies (for tests).

`ites teach --source FILE --replies REPLIES --headless -o OUT.json` runs the same manager as the
app, but each time the agent listens it takes the next line of REPLIES, a JSON-lines file:

    {"say": "yes"}                      typed text
    {"wav": "replies/ignore_1.wav"}     recorded speech, through the configured recognizer
    {"say": "yes", "repeat": true}      this answer to every further question

    {"at": 12.3, "say": "yes"}          a timed reply (live replay: seconds of the recording)

Relative WAV paths are read from the REPLIES file's folder. A WAV reply is heard as the
microphone would hear it: played through the voice loop (`voice.loop.VoiceLoop` over a
`voice.sources.Recording`), cut by voice activity, recognized in the question's context. The
run writes the task model and a dialogue log next to it (`OUT.dialogue.jsonl`: one JSON line
per utterance, the agent's and the user's; a hearing with its engine, confidence,
alternatives and whether it was confirmed). When the replies run out before the dialogue ends
it stops with exit code 3, the session saved (every decision already is), naming the
unanswered question.

The event loop itself is `voice.dispatch.drive` (jobs inline), the one the voice loop uses.
"""

from __future__ import annotations

import datetime as _dt
import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from ites_agent.config import Settings, redact
from ites_agent.dialogue.actions import Action, Listen
from ites_agent.dialogue.events import Event, UtteranceHeard
from ites_agent.dialogue.jobs import run_job
from ites_agent.dialogue.manager import DialogueManager, Turn
from ites_agent.errors import ItesError
from ites_agent.private_files import append_line, atomic_write_text, ensure_dir
from ites_agent.session import Session
from ites_agent.voice.dispatch import (
    EXIT_FAILED,
    EXIT_NO_END,
    EXIT_OK,
    EXIT_REPLIES_RAN_OUT,
    MAX_QUESTIONS,
    RunResult,
    drive,
)
from ites_agent.voice.hearing import Hearing
from ites_agent.voice.loop import VoiceLoop
from ites_agent.voice.sources import Recording

Executor = Callable[[Action], Event]


class RepliesError(ItesError):
    """A REPLIES file that cannot be read; names the file and line."""


@dataclass(frozen=True)
class Reply:
    """One scripted answer."""

    say: str | None = None
    wav: Path | None = None
    repeat: bool = False
    line: int = 0
    at: float | None = None
    """When to answer, in seconds of the recording (timed replies of a live replay)."""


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
        unknown = set(raw) - {"say", "wav", "repeat", "at"}
        if unknown:
            raise RepliesError(f"{path}:{number}: unknown key {sorted(unknown)[0]!r}"
                               " (use say, wav, repeat, at)")
        at = raw.get("at")
        if at is not None and (isinstance(at, bool) or not isinstance(at, (int, float))
                               or at < 0):
            raise RepliesError(f"{path}:{number}: \"at\" must be a number of seconds >= 0")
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
        replies.append(Reply(raw.get("say"), wav, bool(raw.get("repeat", False)), number,
                             None if at is None else float(at)))
    return replies


class DialogueLog:
    """The dialogue log file: one JSON line per utterance, appended as the dialogue goes.

    Private (mode 600: it holds what the user said) and crash-safe: each line is one write,
    so a process killed mid-dialogue never leaves half a line (`ites_agent.private_files`).
    """

    def __init__(self, path: Path, append: bool = False) -> None:
        self.path = Path(path)
        ensure_dir(self.path.parent)
        if not append or not self.path.exists():
            atomic_write_text(self.path, "")
        self._written = 0

    def write_new(self, turns: list[Turn]) -> None:
        """Append the turns not written yet (each at once: a crash loses nothing)."""
        new = turns[self._written:]
        if not new:
            return
        stamp = _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")
        for turn in new:
            line = json.dumps({"at": stamp, **turn.to_json()}, ensure_ascii=False)
            append_line(self.path, redact(line))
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


class ScriptedAnswers:
    """Answers each `Listen` with the next reply; a WAV is heard through the voice loop."""

    def __init__(self, replies: list[Reply], settings: Settings,
                 hearing: Hearing | None = None) -> None:
        self.replies = list(replies)
        self.settings = settings
        self._next = 0
        self._repeat: Reply | None = None
        self.hearing = hearing or Hearing(self.settings)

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
        """Hear a recorded reply as the live app would: the recording as the microphone of
        the voice loop, cut by voice activity, recognized in the question's context."""
        loop = VoiceLoop(Recording.from_wav(wav, room=False), self.hearing,
                         settings=self.settings)
        heard = loop.hear(listen)
        if heard is None:
            return UtteranceHeard("", confidence=0.0, via="speech", source=str(wav))
        return replace(heard, source=str(wav))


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
    """Run the whole dialogue on `session` with scripted replies; writes the dialogue log.

    `settings`: the command's (None: the built-in ones); the manager, the hearing of WAV
    replies and the jobs all use them."""
    settings = settings if settings is not None else Settings()
    if not isinstance(replies, list):
        replies = load_replies(replies)
    manager = manager or DialogueManager(session, output=output, settings=settings)
    answers = answers or ScriptedAnswers(replies, settings)
    log = DialogueLog(log_path or dialogue_log_path(output, session))
    execute = execute or (lambda action: run_job(action, session, settings))
    result = drive(manager, answers, execute, after_each=lambda: log.write_new(manager.turns))
    log.write_new(manager.turns)
    session.save()
    session.log("dialogue_ended", code=result.code, unanswered=result.unanswered)
    return result


__all__ = ["EXIT_FAILED", "EXIT_NO_END", "EXIT_OK", "EXIT_REPLIES_RAN_OUT", "MAX_QUESTIONS",
           "DialogueLog", "RepliesError", "Reply", "RunResult", "ScriptedAnswers",
           "dialogue_log_path", "load_replies", "read_dialogue_log", "run_script"]
