"""The conversation as a state machine over a session: events in, actions out.

Why derived state: the user may answer any question with any command ("ignore segment 1"
while being asked about segment 4, "undo" at the last question), so the manager does not walk
a fixed script. After every event it looks at the session and asks the first thing still
open, in this order: a review proposal (ignore, merge, split); recognizing the tasks when the
segments changed since the last recognition; an UNKNOWN or low-confidence task; a sequence
warning; and last, whether to write the task model. An answer that changes nothing ("yes,
that task is right") is remembered as an acknowledgement, so the question is not asked again.

Every change goes through `ites_agent.editing`, which records the decision; the session is
saved at once, in one atomic write per answer (`Session.saved_once` around `handle`). Undo
reverts the last *answer*: the session decisions it made (through `Session.undo`) and the
acknowledgements it gave.

Segments are numbered from 1 in time order as shown, and "step N" means the same segment N:
numbers never shift when a segment is ignored or merged, so what the user heard stays true.

The manager knows no screen, device or thread. Its drivers (the Textual app, the voice loop,
the scripted runner) turn the world into `events` and carry out the `actions`.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ites_agent import editing
from ites_agent.config import Settings
from ites_agent.dialogue.actions import (
    Action,
    Emit,
    Expect,
    Finish,
    Listen,
    NoteInstruction,
    Run,
    Save,
    Say,
    Show,
)
from ites_agent.dialogue.events import (
    CommandGiven,
    Event,
    HandMoving,
    HandStopped,
    JobDone,
    KeyPressed,
    SegmentTranscribed,
    Started,
    StepEncoded,
    UtteranceHeard,
)
from ites_agent.dialogue.prompts import Prompts, default_file
from ites_agent.dialogue.unsure import (
    MAX_ANSWER_WORDS,
    answer_word,
    bare,
    changed_word,
    replace_word,
    segments_saying,
    to_ask,
    word_as_it_stands,
)
from ites_agent.errors import SessionError
from ites_agent.language.intents import Phrases, intent_parser, load_phrases
from ites_agent.session import SegmentRecord, Session
from ites_agent.speech.context import unsure_words
from ites_agent.speech.vocabulary import normalize
from ites_agent.taskmodel import NON_TASK_LABELS, TASKS

#: Keys that are commands, on every screen: key -> (intent, merge direction).
KEYMAP: dict[str, tuple[str, str | None]] = {
    "y": ("CONFIRM", None),
    "n": ("REJECT", None),
    "i": ("IGNORE", None),
    "k": ("KEEP", None),
    "m": ("MERGE", "next"),
    "p": ("MERGE", "previous"),
    "u": ("UNDO", None),
    "r": ("REDO", None),
    "h": ("HELP", None),
    "f": ("FINISH", None),
    "s": ("SAVE", None),
}

_NOT_OBJECTS = frozenset({"hand", "previous", "next", "same", "other", "left", "right", "table"})

_KEEP = re.compile(r"\b(keep|bring back|restore|put back|include)\b")

#: Where the acknowledged questions live in the session (`SessionState.extra`).
ACKS_KEY = "dialogue_acknowledged"

@dataclass(frozen=True)
class Command:
    """One thing the user asked for, whether typed, spoken, keyed or built by a screen."""

    intent: str
    segment: int | None = None
    segment2: int | None = None
    new_text: str | None = None
    task: str | None = None
    direction: str | None = None
    text: str = ""


@dataclass(frozen=True)
class Question:
    """An open question: what is asked (`kind`), about which segment(s), in which words."""

    kind: str
    key: str
    text: str
    segment: int | None = None
    other: int | None = None
    token: str = ""
    word: str = ""
    """The transcript word a word question asks about ("Rasp")."""
    probability: float | None = None
    """How sure the recognizer was of that word."""


@dataclass(frozen=True)
class Turn:
    """One line of the dialogue log: who said what (and, for a reply, how it came in)."""

    speaker: str
    text: str
    key: str = ""
    via: str | None = None
    confidence: float | None = None
    source: str | None = None
    engine: str | None = None
    alternatives: tuple[str, ...] = ()
    """What else the recognizer may have heard."""
    confirmation: str | None = None
    """For a spoken reply: `sure` (carried out as heard), `asked` (read back as a question),
    `confirmed` (this "yes" confirmed the read-back), `cancelled` (this "no" dropped it),
    `replaced` (another command was given instead)."""
    word: str | None = None
    """The unsure word a word question asks about ("Did you say "Rasp"?"), on the question
    and on the reply to it, so the log tells which word each answer was about."""
    probability: float | None = None
    """The probability the recognizer heard that word with (on the question)."""
    unsure: tuple[str, ...] = ()
    """Words of a read-back transcript the recognizer was unsure of (marked on screen)."""

    def to_json(self) -> dict[str, Any]:
        """The log line, without empty fields."""
        out: dict[str, Any] = {"speaker": self.speaker, "text": self.text}
        for name in ("key", "via", "confidence", "source", "engine", "confirmation", "word",
                     "probability"):
            value = getattr(self, name)
            if value not in (None, ""):
                out[name] = value
        if self.alternatives:
            out["alternatives"] = list(self.alternatives)
        if self.unsure:
            out["unsure"] = list(self.unsure)
        return out


@dataclass(frozen=True)
class _Mark:
    """What one answer changed, so undo can take it back."""

    decisions: int
    acks: frozenset[str]
    which: int | None
    what_change: bool
    what: str
    word_which: int | None = None


@dataclass(frozen=True)
class _Pending:
    """A command heard by voice below the confirm threshold, read back as a question."""

    cmd: Command
    question: Question | None
    what: str
    asked: int = 1


#: Intents heard by voice that are read back when unsure: everything that does something.
_CONFIRMABLE = frozenset({"CONFIRM", "REJECT", "IGNORE", "KEEP", "MERGE", "CORRECT", "REDO",
                          "UNDO", "SAVE", "SPLIT", "FINISH"})


def sentence(text: str) -> str:
    """A corrected instruction as a transcript reads: "pick up the spam" -> "Pick up the spam."

    Typed and recognized corrections then give the same transcript (whisper adds the full stop
    and capital a typist leaves out).
    """
    text = " ".join(text.strip().strip("\"'").split())
    if not text:
        return text
    text = text[0].upper() + text[1:]
    return text if text[-1] in ".!?" else text + "."


def without_short_tail(text: str) -> str:
    """A spoken correction without the one- or two-word sentences a recognizer may add after
    the speech ends ("Bring the spam. Thank you." -> "Bring the spam."): a correction is one
    instruction, and no instruction is that short after a full one."""
    sentences = re.split(r"(?<=[.!?])\s+", text.strip())
    kept = [sentences[0]] + [x for x in sentences[1:] if len(x.split()) >= 3]
    return " ".join(kept)


def norm(text: str) -> str:
    """A reply as compared: `vocabulary.normalize`'s words, one space between them."""
    return " ".join(normalize(text))


def task_from_words(text: str) -> str | None:
    """A task label from a reply that names one: "grasping", "it is picking", "PTG12"."""
    words = norm(text)
    if not words:
        return None
    for label in TASKS:
        if re.search(rf"\b{label.lower()}\b", words):
            return label
    by_name = sorted(TASKS.values(), key=lambda t: -len(t.name))
    for spec in by_name:
        if re.search(rf"\b{re.escape(spec.name)}\b", words):
            return spec.label
    for spec in TASKS.values():
        for word in sorted(spec.words, key=len, reverse=True):
            if re.search(rf"\b{re.escape(word)}(s|es|ed|ing)?\b", words):
                return spec.label
    return None


class DialogueManager:
    """The teaching and review conversation over one session.

    `handle(event)` returns the actions to carry out, in order. `question` is the question
    open now (None while a job runs or before the start); `turns` is the dialogue so far.
    """

    def __init__(
        self,
        session: Session,
        prompts: Prompts | None = None,
        output: Path | None = None,
        confirm_below: float | None = None,
        parse: Callable[[str], Any] | None = None,
        live: bool = False,
        settings: Settings | None = None,
    ) -> None:
        self.session = session
        # the drivers pass the command's settings (None: the built-in ones), which give the
        # prompts, the reply parser's phrase file and the confirm threshold
        self.settings = settings if settings is not None else Settings()
        self.prompts = prompts or Prompts.load(default_file(self.settings.paths.prompts_dir))
        self.output = Path(output) if output else None
        if confirm_below is None:
            confirm_below = self.settings.dialogue.confirm_below
        self.confirm_below = confirm_below
        self._parse = parse
        self.live = live
        self.phase = "new"
        """new, working, live, review, done"""
        self.question: Question | None = None
        self.turns: list[Turn] = []
        self.job: str | None = None
        self.finished: Finish | None = None
        self.warnings: list[str] = list(session.state.extra.get("sequence_warnings", []))
        self._stale = True
        self._told_tasks = False
        self._acks: set[str] = set(session.state.extra.get(ACKS_KEY, []))
        """Questions answered "leave it as it is"; kept in the session, so a reopened session
        does not ask them again."""
        self._which: int | None = None
        self._steps_said: str | None = None
        """The steps the save question last read out in full. Asked again with the same steps
        (after "correct 2", a failed edit, help, a reply not understood) it is short: the full
        read-back after every answer buried the answer itself at 80x24 and kept a voice user
        waiting through all the steps again. "Say again" reads them in full."""
        self._word_which: int | None = None
        """The segment whose unsure word was answered "no": asked next which word it is."""
        self._same_word: tuple[str, str, int] | None = None
        """(word, new word, segment) of the last correction that changed one word which other
        kept segments say as well ("spam" -> "spoon"): asked next whether to change it there
        too. A word misheard once (an object's name) is usually misheard throughout."""
        self._what_change = False
        self._history: list[_Mark] = []
        self._declined: set[str] = set()
        """Warnings set aside by a "no" (change something) since the last recognition: the
        next question is what to change, not the same (or the next) warning."""
        self._live_step = 0
        self._acknowledged: set[str] = set()
        """Live instructions already said back ("Got it: ..."), not to be read back twice."""
        self._pending: _Pending | None = None
        """A spoken command read back ("Did you mean: ...?"), done only on yes."""
        self._parse_takes_segments: bool | None = None

    # -- the one entry point ---------------------------------------------------------------

    def handle(self, event: Event) -> list[Action]:
        """Answer one event with the actions to carry out.

        Whatever the answer changed (the decisions, the acknowledgements, several decisions
        undone at once) is written in one atomic save before the actions are returned.
        """
        with self.session.saved_once():
            return self._handle(event)

    def _handle(self, event: Event) -> list[Action]:
        if isinstance(event, Started):
            return self._start(event)
        if isinstance(event, JobDone):
            return self._job_done(event)
        if isinstance(event, UtteranceHeard):
            self.turns.append(Turn("user", event.text, key=self.question.key if self.question
                                   else "", via=event.via, confidence=event.confidence,
                                   source=event.source, engine=event.engine,
                                   alternatives=tuple(event.alternatives),
                                   word=self._asked_word()))
            return self._utterance(event)
        if isinstance(event, KeyPressed):
            return self._key(event)
        if isinstance(event, CommandGiven):
            cmd = Command(event.intent, event.segment, event.segment2, event.new_text,
                          event.task, event.direction, text=_describe(event))
            self.turns.append(Turn("user", cmd.text, via="screen"))
            return self._command(cmd)
        if isinstance(event, HandStopped):
            return self._hand_stopped()
        if isinstance(event, HandMoving):
            return [Show("teach")] if self.phase == "live" else []
        if isinstance(event, SegmentTranscribed):
            return self._segment_transcribed(event)
        if isinstance(event, StepEncoded):
            return self._step_encoded(event)
        raise TypeError(f"unknown event {event!r}")

    # -- speaking --------------------------------------------------------------------------

    def _say(self, key: str, **fields: object) -> Say:
        text = self.prompts.say(key, **fields)
        self.turns.append(Turn("agent", text, key=key))
        return Say(text, key)

    def _listen(self, q: Question, purpose: str = "command") -> Listen:
        return Listen(purpose, q.text, q.key, self.object_hints(),  # type: ignore[arg-type]
                      expect=self.expect(q.kind))

    def expect(self, kind: str) -> Expect:
        """What the answer to a question of `kind` may hold (hearing in context): the segment
        numbers that exist, the task names, the scene's words, the kind of answer."""
        answers = {"instruction": ("instruction",), "what_change": ("command",),
                   "task_unknown": ("yesno", "task"), "task_which": ("yesno", "task"),
                   "word": ("yesno", "word"), "word_which": ("yesno", "word"),
                   }.get(kind, ("yesno",))
        words: dict[str, None] = dict.fromkeys(self.object_hints(most=8))
        for seg in self.session.state.segments:
            for word in re.findall(r"[a-z]+", (seg.transcript or "").lower()):
                if len(word) > 2:
                    words[word] = None
        tasks = tuple(dict.fromkeys(self.prompts.task_name(label) for label in TASKS))
        return Expect(len(self.session.state.segments), answers, tasks, tuple(words)[:60])

    def object_hints(self, most: int = 3) -> tuple[str, ...]:
        """The scene's object names, for the recognizer's domain biasing ("the spam").

        The recognized objects once there are any; before that the word after "the" in the
        instructions heard, most frequent first (instructions name their object so).
        """
        counts: dict[str, int] = {}
        for s in self.session.state.segments:
            names = [s.object] if s.object else re.findall(r"\bthe ([a-z]+)\b",
                                                           (s.transcript or "").lower())
            for name in names:
                if name and name not in _NOT_OBJECTS:
                    counts[name] = counts.get(name, 0) + 1
        return tuple(sorted(counts, key=lambda n: (-counts[n], n))[:most])

    # -- start and jobs --------------------------------------------------------------------

    def _start(self, event: Started) -> list[Action]:
        self.live = self.live or event.live
        if self.live:
            self.phase = "live"
            out: list[Action] = [Show("teach"), self._say("intro_live")]
            q = Question("instruction", "prompt_first_step", "")
            say = self._say("prompt_first_step")
            self.question = Question(q.kind, q.key, say.text)
            return [*out, say, Listen("instruction", say.text, q.key, hints=self.object_hints())]
        seg = self.session.state
        if not seg.segments or not self.session.reached("transcribed"):
            return self._run("stage1", [Show("teach"), self._say("working_stage1")])
        return self._begin_review(reopened=bool(seg.decisions) or self.session.reached("encoded"))

    def _run(self, job: str, before: list[Action] | None = None) -> list[Action]:
        self.job = job
        self.question = None
        self.phase = "working" if job == "stage1" else self.phase
        return [*(before or []), Run(job)]  # type: ignore[arg-type]

    def _begin_review(self, reopened: bool = False) -> list[Action]:
        self.phase = "review"
        segs = self.session.state.segments
        if reopened:
            out: list[Action] = [self._say("intro_review", n=len(segs),
                                           name=self.session.root.name)]
        else:
            video = Path(self.session.state.inputs.video or self.session.root).name
            out = [self._say("intro_batch", n=len(segs), video=video)]
            for s in segs:
                out.append(self._readback(s))
        out.append(Show("review", segs[0].index if segs else None))
        return out + self._next()

    def _readback(self, s: SegmentRecord) -> Say:
        span = {"n": s.index, "start": f"{s.start_s:.1f}", "end": f"{s.end_s:.1f}"}
        if s.transcript and s.transcript.strip():
            say = self._say("readback_segment", text=" ".join(s.transcript.split()), **span)
            unsure = unsure_words(self.session.state.extra, s.index, s.transcript)
            if unsure:  # marked in the read-back as in the table
                self.turns[-1] = replace(self.turns[-1], unsure=tuple(unsure))
            return say
        return self._say("readback_segment_silent", **span)

    def _job_done(self, event: JobDone) -> list[Action]:
        self.job = None
        if event.error:
            out: list[Action] = [self._say("save_failed" if event.job == "stage2" else
                                           "job_failed", error=event.error)]
            if event.job in ("recognize", "stage2"):
                # the session is intact: the user can fix the cause and try again
                self.phase = "review"
                self._what_change = True
            else:
                self.phase = "done"
            self.finished = Finish(1, messages=(event.error,))
            return out + [self.finished]
        if event.job == "stage1":
            return self._begin_review()
        if event.job == "recognize":
            self._stale = False
            self.warnings = list(event.warnings)
            self._declined.clear()
            out = [Save("tasks")]
            if not self._told_tasks:
                self._told_tasks = True
                heard = self._steps_text()
                out.append(self._say("tasks_heard", steps=heard))
                if heard == self._steps_text(only_steps=True):  # the same list: not twice
                    self._steps_said = heard
            return out + self._next()
        # stage 2: the task model is written
        self.phase = "done"
        k = len([s for s in self.session.kept_segments() if s.task in TASKS])
        out = [self._say("saved", k=k, path=str(event.path)), Save("taskmodel"),
               Show("tasks")]
        self.finished = Finish(0, path=event.path)
        self.question = None
        return out + [self.finished]

    # -- deciding what to ask next ---------------------------------------------------------

    def _next(self) -> list[Action]:
        """Ask the first open question (or start the job that must come first)."""
        if self.phase == "live":
            return []
        q = self._open_question()
        if q is None:
            return self._run("recognize")
        self.question = q
        say = Say(q.text, q.key)
        self.turns.append(Turn("agent", q.text, key=q.key, word=q.word or None,
                               probability=q.probability))
        return [say, Show("review", q.segment), self._listen(q)]

    def _open_question(self) -> Question | None:
        p = self.prompts
        session = self.session
        same = self._same_word_question()
        if same is not None:
            return same
        for s in session.state.segments:
            if s.state != "kept" or not s.proposal:
                continue
            if s.proposal == "ignore":
                return Question("ignore", "q_ignore", p.say(
                    "q_ignore", n=s.index, reason=s.proposal_reason or "no instruction",
                    start=f"{s.start_s:.1f}", end=f"{s.end_s:.1f}"), s.index)
            if s.proposal in ("merge_next", "merge_previous"):
                direction = "next" if s.proposal == "merge_next" else "previous"
                try:
                    other = editing.neighbour(session, s.index, direction)
                except SessionError:
                    s.proposal = None  # as accept_proposals does: nothing to merge with
                    session.save()
                    continue
                a, b = sorted((s.index, other))
                text = " ".join(t.strip() for t in (session.segment(a).transcript,
                                                    session.segment(b).transcript) if t)
                return Question("merge", "q_merge", p.say("q_merge", n=a, m=b,
                                                         text=_end(text or "no speech")), a, b)
            return Question("split", "q_split", p.say("q_split", n=s.index,
                                                     text=_end(s.transcript or "")), s.index)
        word_q = self._word_question()
        if word_q is not None:
            return word_q
        if self._stale:
            return None
        for s in session.kept_segments():
            text = (s.transcript or "").strip() or "no speech"
            token = f"{s.index}:{s.task}:{s.transcript}"
            if self._which == s.index:
                return Question("task_which", "q_task_which", p.say("q_task_which", n=s.index),
                                s.index)
            if s.task_from_user:
                continue
            if s.task in (None, "UNKNOWN"):
                if "unknown:" + token not in self._acks:
                    return Question("task_unknown", "q_task_unknown",
                                    p.say("q_task_unknown", n=s.index, text=_end(text)), s.index,
                                    token="unknown:" + token)
            elif s.task == "NONE":
                if "none:" + token not in self._acks:
                    return Question("task_none", "q_task_none",
                                    p.say("q_task_none", n=s.index, text=_mid(text)), s.index,
                                    token="none:" + token)
            elif (s.task_confidence is not None and s.task_confidence < self.confirm_below
                  and "unsure:" + token not in self._acks):
                return Question("task_unsure", "q_task_unsure", p.say(
                    "q_task_unsure", n=s.index, text=_mid(text), task=p.task_name(s.task),
                    confidence=f"{s.task_confidence:.2f}"), s.index, token="unsure:" + token)
        for w in self.warnings:
            if "warning:" + w not in self._acks and "warning:" + w not in self._declined:
                return Question("warning", "q_warning", p.say("q_warning", warning=_cap(w)),
                                _segment_in(w), token="warning:" + w)
        if self._what_change:
            return Question("what_change", "q_what_change", p.say("q_what_change"))
        k = len([s for s in session.kept_segments() if s.task in TASKS])
        steps = self._steps_text(only_steps=True)
        if steps == self._steps_said:  # heard in full already: the answer stays in view
            return Question("save", "q_save", p.say("q_save_again", k=k))
        self._steps_said = steps
        return Question("save", "q_save", p.say("q_save", k=k, steps=steps))

    def _steps_text(self, only_steps: bool = False) -> str:
        items = []
        for s in self.session.kept_segments():
            if only_steps and s.task not in TASKS:
                continue
            name = self.prompts.task_name(s.task)
            if s.transcript and s.transcript.strip():
                items.append(self.prompts.say("step_item", n=s.index,
                                              text=s.transcript.strip().rstrip("."), task=name))
            else:
                items.append(self.prompts.say("step_item_silent", n=s.index, task=name))
        return "; ".join(items)

    # -- replies ---------------------------------------------------------------------------

    def _utterance(self, event: UtteranceHeard) -> list[Action]:
        text = event.text.strip()
        if self.job is not None:
            return [self._say("busy")]
        if not text and self._pending is not None:  # silence after "Did you mean ...?"
            pending = self._pending
            if pending.asked < 2:
                return [self._say("not_understood_silence"),
                        *self._read_back(pending.cmd, asked=pending.asked + 1)]
            self._pending = None
            self.question = pending.question
            return [self._say("confirm_cancelled"), *self._reask()]
        if not text:
            return [self._say("not_understood_silence"), *self._reask()]
        if self.phase == "live" or (self.question and self.question.kind == "instruction"):
            if norm(text) in {norm(f) for f in self.prompts.finish_phrases}:
                return self._command(Command("FINISH", text=text))
        intent = self._parse_reply(text)
        cmd = Command(
            getattr(intent, "intent", "UNKNOWN"), getattr(intent, "segment", None),
            getattr(intent, "segment2", None), getattr(intent, "new_text", None),
            getattr(intent, "task", None), getattr(intent, "direction", None), text=text,
        )
        if event.via == "speech" and cmd.new_text:
            cmd = replace(cmd, new_text=without_short_tail(cmd.new_text))
        # typed replies are trusted; a spoken one is as sure as its hearing and its reading
        sure = 1.0 if event.via != "speech" else (
            (1.0 if event.confidence is None else float(event.confidence))
            * float(getattr(intent, "confidence", 1.0) or 0.0))
        if self._pending is not None:
            answered = self._answer_readback(cmd, sure)
            if answered is not None:
                return answered
        if self.phase == "live":
            # while teaching live, what is said is the next step's instruction, unless it is
            # one of the few commands that make sense mid-demonstration
            if cmd.intent in ("UNDO", "REDO", "HELP", "REPEAT"):
                return self._checked(cmd, event, sure)
            return self._live_instruction(event)
        if cmd.intent == "UNKNOWN" and cmd.segment is not None and _KEEP.search(text.lower()):
            cmd = Command("KEEP", cmd.segment, text=text)  # "keep segment 2", "bring back 2"
        if cmd.intent == "UNKNOWN" and self.question and self.question.kind in (
                "task_which", "task_unknown"):
            label = cmd.task or task_from_words(text)
            if label:
                cmd = Command("CORRECT", self.question.segment, task=label, text=text)
        if self.question and self.question.kind in ("word", "word_which"):
            cmd, sure = self._word_reply(cmd, event, sure)
        return self._checked(cmd, event, sure)

    def _checked(self, cmd: Command, event: UtteranceHeard, sure: float) -> list[Action]:
        """Carry out a reply only when it can be: a segment it names must exist, and a
        command heard by voice below the confirm threshold is read back first."""
        missing = self._missing_segment(cmd)
        if missing is not None:
            self._mark_hearing("not done")
            return [self._say("no_such_segment", n=missing,
                              count=len(self.session.state.segments)), *self._reask()]
        if event.via == "speech":
            if sure < self.confirm_below and cmd.intent in _CONFIRMABLE:
                return self._read_back(cmd)
            self._mark_hearing("sure")
        return self._command(cmd)

    def _parse_reply(self, text: str) -> Any:
        """The reply parser's reading, told how many segments there are when it can use it."""
        parse = self._parser()
        if self._parse_takes_segments is not False:
            try:
                intent = parse(text, segments=len(self.session.state.segments))
                self._parse_takes_segments = True
                return intent
            except TypeError:
                self._parse_takes_segments = False
        return parse(text)

    def _missing_segment(self, cmd: Command) -> int | None:
        """A segment number the command names that does not exist (never carried out)."""
        indices = {s.index for s in self.session.state.segments}
        for n in (cmd.segment, cmd.segment2):
            if n is not None and n not in indices:
                return n
        return None

    def _mark_hearing(self, how: str) -> None:
        """Record in the log line of the reply just heard what became of it."""
        if self.turns and self.turns[-1].speaker == "user":
            self.turns[-1] = replace(self.turns[-1], confirmation=how)

    def _read_back(self, cmd: Command, asked: int = 1) -> list[Action]:
        """Ask "Did you mean: ...?" instead of doing a command heard without certainty."""
        original = self._pending.question if self._pending is not None else self.question
        what = self._what(cmd, original)
        self._pending = _Pending(cmd, original, what, asked)
        self._mark_hearing("asked")
        say = self._say("confirm_heard" if asked == 1 else "confirm_again", what=what)
        self.question = Question("confirm", say.key, say.text,
                                 self._target(cmd) if cmd.intent not in ("UNDO", "SAVE") else None)
        return [say, Listen("command", say.text, say.key, self.object_hints(),
                            expect=self.expect("confirm"))]

    def _answer_readback(self, cmd: Command, sure: float) -> list[Action] | None:
        """The answer to "Did you mean ...?": yes does the command, no drops it, another
        command replaces it (None: go on with it as a new command)."""
        pending = self._pending
        assert pending is not None
        plain = cmd.segment is None and not cmd.new_text and not cmd.task
        if cmd.intent == "CONFIRM" and plain:
            if sure < self.confirm_below / 2 and pending.asked < 2:
                return self._read_back(pending.cmd, asked=pending.asked + 1)
            self._pending = None
            self._mark_hearing("confirmed")
            self.question = pending.question
            return self._command(pending.cmd)
        if cmd.intent == "REJECT" and plain:
            self._pending = None
            self._mark_hearing("cancelled")
            self.question = pending.question
            return [self._say("confirm_cancelled"), *self._reask()]
        if cmd.intent in ("REPEAT", "HELP", "UNKNOWN") and not cmd.segment:
            if cmd.intent == "HELP" or pending.asked >= 2:
                self._pending = None
                self.question = pending.question
                self._mark_hearing("cancelled")
                return [self._say("help"), *self._reask()] if cmd.intent == "HELP" else [
                    self._say("confirm_cancelled"), *self._reask()]
            return self._read_back(pending.cmd, asked=pending.asked + 1)
        self._pending = None  # another command instead: it replaces the one read back
        self.question = pending.question
        self._mark_hearing("replaced")
        return None

    def _what(self, cmd: Command, q: Question | None) -> str:
        """A command as a read-back says it: "ignore segment 1", "yes, join segments 3 and 4"."""
        n = cmd.segment if cmd.segment is not None else (q.segment if q else None)
        seg = f"segment {n}" if n is not None else "this segment"
        intent = cmd.intent
        if intent == "IGNORE":
            return f"leave {seg} out"
        if intent == "KEEP":
            return f"bring {seg} back"
        if intent == "MERGE":
            if cmd.segment2 is not None and n is not None:
                a, b = sorted((n, cmd.segment2))
                return f"join segments {a} and {b}"
            if cmd.direction:
                return f"join {seg} with the {cmd.direction} one"
            if q is not None and q.kind == "merge" and q.other is not None:
                return f"join segments {q.segment} and {q.other}"
            return f"join {seg} with the next one"
        if intent == "CORRECT":
            parts = []
            if cmd.new_text:
                parts.append(f"{seg} says \"{_mid(sentence(cmd.new_text))}\"")
            if cmd.task:
                parts.append(f"{seg} is {self.prompts.task_name(cmd.task)}")
            return " and ".join(parts) or cmd.text
        if intent == "REDO":
            return f"show {seg} again"
        if intent == "UNDO":
            return "undo " + (self._history[-1].what if self._history else "the last change")
        if intent == "SAVE":
            return "write the task model now"
        if intent == "SPLIT":
            return f"split {seg} in two"
        if intent == "FINISH":
            return "end the demonstration"
        if intent in ("CONFIRM", "REJECT") and q is not None:
            yes = intent == "CONFIRM"
            m = q.other
            said = f'"{bare(q.word)}"'
            effect = {
                "ignore": (f"leave {seg} out", f"keep {seg}"),
                "merge": (f"join segments {n} and {m}", f"keep segments {n} and {m} apart"),
                "split": (f"keep {seg} as one step", f"{seg} holds two steps"),
                "warning": ("keep the steps as they are", "change the steps"),
                "save": ("write the task model", "change something first"),
                "what_change": ("write the task model as it is", "change something first"),
                "word": (f"you said {said}", f"you did not say {said}"),
                "word_which": (f"keep {said}", f"you did not say {said}"),
                "same_word": (f"change \"{self._same_word[0]}\" there too" if self._same_word
                              else "change it there too", "leave the other segments as they are"),
            }.get(q.kind, (f"the task of {seg} is right", f"the task of {seg} is wrong"))
            return ("yes, " if yes else "no, ") + effect[0 if yes else 1]
        return _mid(cmd.text) or intent.lower()

    def _key(self, event: KeyPressed) -> list[Action]:
        key = event.key.lower()
        if key not in KEYMAP:
            return []
        intent, direction = KEYMAP[key]
        segment = event.segment
        if intent in ("CONFIRM", "REJECT"):
            segment = None
        self.turns.append(Turn("user", f"[{key}] {intent.lower()}"
                               + (f" segment {segment}" if segment else ""), via="key",
                               key=self.question.key if self.question else "",
                               word=self._asked_word()))
        if self.job is not None:
            return [self._say("busy")]
        return self._command(Command(intent, segment, direction=direction, text=f"[{key}]"))

    def _phrases(self) -> Phrases:
        """The reply parser's phrase file of the settings (cached by `load_phrases`)."""
        return load_phrases(self.settings.language.intents_file)

    def _parser(self) -> Callable[[str], Any]:
        if self._parse is None:
            self._parse = intent_parser(self.settings)
        return self._parse

    def _reask(self) -> list[Action]:
        if self.phase == "done" and self.finished is not None and self.finished.code == 0:
            return []
        if self.phase == "live" and self.question is not None:
            say = Say(self.question.text, self.question.key)
            self.turns.append(Turn("agent", say.text, key=say.key))
            return [say, Listen("instruction", say.text, self.question.key,
                                hints=self.object_hints())]
        return self._next()

    def _command(self, cmd: Command) -> list[Action]:
        """Carry out one command in the context of the open question."""
        if self.job is not None:
            return [self._say("busy")]
        q = self.question
        intent = cmd.intent
        if intent == "HELP":
            return [self._say("help"), *self._reask()]
        if intent == "REPEAT":  # "say again": the open question, once more, in full
            self._steps_said = None
            return self._reask()
        if intent == "UNDO":
            return self._undo()
        if intent == "FINISH":
            return self._finish_live() if self.phase == "live" else self._reask()
        if intent == "REDO":
            return self._redo(cmd)
        if intent == "SAVE":  # a screen's "write it now", whatever is still asked
            return self._emit()
        if intent in ("CONFIRM", "REJECT") and cmd.new_text and intent == "REJECT":
            intent = "CORRECT"
        if intent in ("CONFIRM", "REJECT"):
            if q is None:
                return self._reask()
            return self._answer(q, intent == "CONFIRM")
        if intent in ("IGNORE", "KEEP", "MERGE", "CORRECT", "SPLIT"):
            return self._edit(cmd)
        if cmd.task and (cmd.segment or (q and q.segment)):
            return self._edit(Command("CORRECT", cmd.segment, task=cmd.task, text=cmd.text))
        return [self._say("not_understood", text=_end(cmd.text or intent)), *self._reask()]

    # -- answers to the open question ------------------------------------------------------

    def _mark(self, what: str) -> None:
        self._history.append(_Mark(len(self.session.state.decisions), frozenset(self._acks),
                                   self._which, self._what_change, what, self._word_which))

    def _answer(self, q: Question, yes: bool) -> list[Action]:
        n = q.segment
        if q.kind == "instruction":
            return self._reask()
        if q.kind == "ignore":
            return self._edit(Command("IGNORE", n)) if yes else self._dismiss(n)
        if q.kind == "merge":
            return self._edit(Command("MERGE", n, q.other)) if yes else self._dismiss(n)
        if q.kind == "split":
            if yes:
                return self._dismiss(n)
            return [self._say("redo_recorded", n=n), *self._reask()]
        if q.kind in ("task_unknown", "task_unsure", "task_none", "warning"):
            self._mark(f"your answer about {f'segment {n}' if n else 'the warning'}")
            if yes:
                self._acks.add(q.token)
                self._save_acks()
                return [self._say("done_ack"), *self._next()]
            if q.kind == "warning":
                self._what_change = True
                self._declined.update("warning:" + w for w in self.warnings)
            else:
                self._which = n
            return self._next()
        if q.kind in ("word", "word_which"):
            return self._answer_word(q, yes)
        if q.kind == "same_word":
            return self._answer_same_word(yes)
        if q.kind == "task_which":
            if not yes:
                return [self._say("need_task", n=n), *self._reask()]
            # "yes": leave the task as it was recognized
            self._mark(f"your answer about segment {n}")
            self._which = None
            seg = self.session.segment(n) if n else None
            if seg is not None:
                token = f"{seg.index}:{seg.task}:{seg.transcript}"
                self._acks.update({"unknown:" + token, "unsure:" + token, "none:" + token})
                self._save_acks()
            return [self._say("done_ack"), *self._next()]
        if q.kind in ("save", "what_change"):
            if yes:
                return self._emit()
            self._mark("your answer to the last question")
            self._what_change = True
            return self._next()
        return self._reask()

    def _answer_word(self, q: Question, yes: bool) -> list[Action]:
        """Yes to "did you say X?": the word stays and is not asked again; no: which word
        it is, then (the word itself answers, `_word_reply`)."""
        n = q.segment
        if not yes and q.kind == "word_which":
            return self._reask()
        self._mark(f"your answer about segment {n}")
        if not yes:
            self._word_which = n
            return self._next()
        self._word_which = None
        self._acks.add(q.token)
        self._save_acks()
        return [self._say("done_ack"), *self._next()]

    def _same_word_question(self) -> Question | None:
        """The question right after a correction of one word (`_same_word`) while other kept
        segments say it too: '"spam" is also in segments 3, 4, 5 and 6. Shall I change it to
        "spoon" there too?'."""
        if self._same_word is None:
            return None
        word, new, n = self._same_word
        where = segments_saying(self.session, word, n)
        if not where:
            self._same_word = None
            return None
        return Question("same_word", "q_same_word", self.prompts.say(
            "q_same_word", word=word, new=new, segments=_segments_text(where)), where[0])

    def _answer_same_word(self, yes: bool) -> list[Action]:
        """Yes: the word changed in every other kept segment that says it, as one change (one
        undo takes it all back); no: they stay as they are."""
        assert self._same_word is not None
        word, new, n = self._same_word
        self._same_word = None
        if not yes:
            return [self._say("done_ack"), *self._next()]
        where = segments_saying(self.session, word, n)
        segments = _segments_text(where)
        before = len(self.session.state.decisions)
        self._mark(f'changing "{word}" to "{new}" in {segments}')
        try:
            for i in where:
                text = self.session.segment(i).transcript or ""
                editing.correct(self.session, i,
                                replace_word(text, word_as_it_stands(text, word) or word, new))
        except SessionError as exc:
            self._rollback(before)
            return [self._say("edit_failed", reason=str(exc)), *self._reask()]
        self._stale = True
        return [self._say("done_same_word", word=word, new=new, segments=segments),
                Save("correct"), *self._next()]

    def _word_question(self) -> Question | None:
        """The first open word question (`dialogue.unsure`): "Segment 1: did you say "Rasp"
        in "Rasp the juice"?", or after a no, which word it is."""
        words = to_ask(self.session, self._acks, self._phrases())
        if not words:
            return None
        u = next((w for w in words if w.segment == self._word_which), words[0])
        seg = self.session.segment(u.segment)
        fields = {"n": u.segment, "word": u.bare}
        if self._word_which == u.segment:
            return Question("word_which", "q_word_which", self.prompts.say(
                "q_word_which", **fields), u.segment, token=u.token, word=u.word,
                probability=u.probability)
        return Question("word", "q_word", self.prompts.say(
            "q_word", text=_mid(seg.transcript or ""), **fields), u.segment, token=u.token,
            word=u.word, probability=u.probability)

    def _asked_word(self) -> str | None:
        q = self.question
        return q.word if q is not None and q.kind in ("word", "word_which") else None

    def _word_reply(self, cmd: Command, event: UtteranceHeard,
                    sure: float) -> tuple[Command, float]:
        """A reply to a word question read as the word said: "door", "no, door", "I said
        door" become the correction of that word in the transcript ("drawer" or "yes,
        drawer" a yes; "no, grasp" the word "grasp", not the task). Only replies the reply
        parser reads as a yes, a no, a correction or nothing else; any other command ("ignore
        segment 2", "undo") stays what it is, and so does a whole new transcript ("no, it
        says open the door"). A spoken word is as sure as its hearing: the reply parser
        cannot know a word, only that it is no command."""
        q = self.question
        assert q is not None and q.segment is not None
        if (cmd.intent not in ("CONFIRM", "REJECT", "CORRECT", "UNKNOWN")
                or cmd.segment not in (None, q.segment) or cmd.segment2 is not None
                or (cmd.task and cmd.segment is not None)):  # "step 1 is grasping"
            return cmd, sure
        if cmd.new_text and len(cmd.new_text.split()) > MAX_ANSWER_WORDS:
            return cmd, sure
        word = answer_word(event.text, q.word, self._phrases())
        if word is None:
            return cmd, sure
        heard = 1.0 if event.via != "speech" or event.confidence is None else float(
            event.confidence)
        if word.lower() == bare(q.word).lower():
            return Command("CONFIRM", text=cmd.text), heard
        transcript = self.session.segment(q.segment).transcript or ""
        return Command("CORRECT", q.segment, new_text=replace_word(transcript, q.word, word),
                       text=cmd.text), heard

    def _save_acks(self) -> None:
        self.session.state.extra[ACKS_KEY] = sorted(self._acks)
        self.session.save()

    def _dismiss(self, n: int | None) -> list[Action]:
        assert n is not None
        self._mark(f"keeping segment {n} as it was")
        try:
            editing.dismiss_proposal(self.session, n)
        except SessionError as exc:
            self._history.pop()
            return [self._say("edit_failed", reason=str(exc)), *self._reask()]
        self._stale = True
        return [self._say("done_dismiss", n=n), Save("dismiss"), *self._next()]

    def _emit(self) -> list[Action]:
        self.job = "stage2"
        self.question = None
        return [self._say("working_stage2"), Emit(self.output)]

    # -- edits -----------------------------------------------------------------------------

    def _target(self, cmd: Command) -> int | None:
        if cmd.segment is not None:
            return cmd.segment
        return self.question.segment if self.question else None

    def _edit(self, cmd: Command) -> list[Action]:
        q = self.question
        n = self._target(cmd)
        if n is None:
            example = {"IGNORE": "ignore segment 2", "KEEP": "keep segment 2",
                       "MERGE": "merge 2 and 3", "SPLIT": "split segment 3",
                       }.get(cmd.intent, "segment 3 says close the fridge")
            return [self._say("need_segment", example=example), *self._reask()]
        before = len(self.session.state.decisions)
        out: list[Action] = []
        self._same_word = None
        try:
            if cmd.intent == "IGNORE":
                self._mark(f"leaving out segment {n}")
                editing.ignore(self.session, n)
                out.append(self._say("done_ignore", n=n))
            elif cmd.intent == "KEEP":
                self._mark(f"bringing back segment {n}")
                editing.keep(self.session, n)
                out.append(self._say("done_keep", n=n))
            elif cmd.intent == "MERGE":
                if cmd.segment2 is not None:
                    other = cmd.segment2
                elif (cmd.segment is None and cmd.direction is None and q is not None
                      and q.kind == "merge"):
                    other = q.other  # "merge them" while asked about a merge
                else:
                    other = editing.neighbour(self.session, n, cmd.direction or "next")
                assert other is not None
                a, b = sorted((n, other))
                self._mark(f"joining segments {a} and {b}")
                editing.merge(self.session, a, b)
                text = self.session.segment(a).transcript or ""
                out.append(self._say("done_merge", a=a, b=b, text=_end(text)))
            elif cmd.intent == "SPLIT":  # "split 3": cut it at the second stop it proposes
                self._mark(f"splitting segment {n}")
                second = editing.split(self.session, n)
                out.append(self._say("done_split", n=n, m=second))
            else:  # CORRECT: a new transcript, a task, or both
                if not cmd.new_text and not cmd.task:  # "correct 2": which change, then?
                    return [self._say("need_correction", n=n), *self._reask()]
                self._mark(f"the change to segment {n}")
                if cmd.new_text:
                    text = sentence(cmd.new_text)
                    old = self.session.segment(n).transcript or ""
                    editing.correct(self.session, n, text)
                    changed = changed_word(old, text)
                    if changed is not None:
                        self._same_word = (*changed, n)
                    if self._word_which == n:
                        self._word_which = None
                    out.append(self._say("done_correct", n=n, text=text))
                if cmd.task:
                    editing.set_task(self.session, n, cmd.task)
                    if self._which == n:
                        self._which = None
                    out.append(self._say("done_set_task", n=n,
                                         task=self.prompts.task_name(cmd.task)))
        except SessionError as exc:
            self._rollback(before)
            return [self._say("edit_failed", reason=str(exc)), *self._reask()]
        self._stale = True
        self._what_change = False
        if self.phase == "done":
            self.phase, self.finished = "review", None
        return [*out, Save(cmd.intent.lower()), *self._next()]

    def _rollback(self, decisions_before: int) -> None:
        """An edit failed half-way: take back what it did and forget its undo mark."""
        while len(self.session.state.decisions) > decisions_before:
            self.session.undo()
        if self._history and self._history[-1].decisions == decisions_before:
            self._history.pop()

    def _undo(self) -> list[Action]:
        if self._history:
            mark = self._history.pop()
            while len(self.session.state.decisions) > mark.decisions:
                self.session.undo()
            self._acks = set(mark.acks)
            self._save_acks()
            self._which, self._what_change = mark.which, mark.what_change
            self._word_which = mark.word_which
            self._same_word = None
            self._declined.clear()  # a warning answered "no" is asked again after its undo
            what = mark.what
        else:
            decision = self.session.undo()
            if decision is None:
                return [self._say("nothing_to_undo"), *self._reask()]
            what = _describe_decision(decision.kind, decision.args)
        self._stale = True
        if self.phase == "done":
            self.phase = "review"
            self.finished = None
        out: list[Action] = [self._say("done_undo", what=what), Save("undo")]
        if self.phase == "live":
            return out + self._reask()
        return out + self._next()

    def _redo(self, cmd: Command) -> list[Action]:
        if self.phase == "live":
            kept = self.session.kept_segments()
            if kept:
                self._mark(f"leaving out segment {kept[-1].index} to show it again")
                try:
                    editing.ignore(self.session, kept[-1].index)
                except SessionError:
                    self._history.pop()
            say = self._say("redo_live")
            self.question = Question("instruction", "redo_live", say.text)
            return [say, Save("redo"), Listen("instruction", say.text, "redo_live",
                                              hints=self.object_hints())]
        n = self._target(cmd)
        if n is None:
            return [self._say("need_segment", example="redo segment 2"), *self._reask()]
        return [self._say("redo_recorded", n=n), *self._reask()]

    # -- live stop-and-go teaching -----------------------------------------------------------

    def _hand_stopped(self) -> list[Action]:
        if self.phase != "live":
            return []
        say = self._say("prompt_step")
        self.question = Question("instruction", "prompt_step", say.text)
        return [Show("teach"), say, Listen("instruction", say.text, "prompt_step",
                                           hints=self.object_hints())]

    def _live_instruction(self, event: UtteranceHeard) -> list[Action]:
        self._live_step += 1
        self._acknowledged.add(norm(event.text))
        if event.earlier:
            # the previous step's words, recognized after the agent asked for the next one:
            # "show me" would be stale, and the next step's question still stands
            say = self._say("got_instruction_earlier", text=_end(event.text))
        else:
            say = self._say("got_instruction", text=_end(event.text))
            self.question = None
        return [NoteInstruction(event.text.strip(), event.confidence), say]

    def _segment_transcribed(self, event: SegmentTranscribed) -> list[Action]:
        """A segment was cut: read its instruction back, unless it was just acknowledged
        (said back as "Got it") or is not known yet (the live driver sends the segment again
        when its recognizer answers; a segment that stays silent is asked about in review)."""
        out: list[Action] = [Save("segment"), Show("teach", event.index)]
        text = (event.text or "").strip()
        if text and norm(text) not in self._acknowledged:
            out.insert(0, self._say("readback_step", n=event.index, text=_end(text)))
        return out

    def _step_encoded(self, event: StepEncoded) -> list[Action]:
        self._stale = True
        return [self._say("readback_task", n=event.index,
                          task=self.prompts.task_name(event.task)), Save("task")]

    def _finish_live(self) -> list[Action]:
        self.phase = "review"
        self.live = False
        out: list[Action] = [self._say("live_finished")]
        segs = self.session.state.segments
        out.append(Show("review", segs[0].index if segs else None))
        return out + self._next()


def _segments_text(indices: tuple[int, ...]) -> str:
    """"segment 3", "segments 3 and 4", "segments 3, 4 and 6"."""
    if len(indices) == 1:
        return f"segment {indices[0]}"
    return "segments " + ", ".join(map(str, indices[:-1])) + f" and {indices[-1]}"


def _end(text: str) -> str:
    """Quoted text that ends a sentence: with its own full stop."""
    text = " ".join(text.split())
    return text if not text or text[-1] in ".!?" else text + "."


def _mid(text: str) -> str:
    """Quoted text inside a sentence: no full stop of its own."""
    return " ".join(text.split()).rstrip(".!")


def _cap(text: str) -> str:
    text = text.strip().rstrip(".")
    return text[:1].upper() + text[1:]


def _segment_in(text: str) -> int | None:
    m = re.search(r"\bsegment (\d+)", text)
    return int(m.group(1)) if m else None


def _describe(event: CommandGiven) -> str:
    parts = [event.intent.lower()]
    if event.segment is not None:
        parts.append(f"segment {event.segment}")
    if event.segment2 is not None:
        parts.append(f"and {event.segment2}")
    if event.direction:
        parts.append(f"with the {event.direction}")
    if event.new_text:
        parts.append(f'says "{event.new_text}"')
    if event.task:
        parts.append(f"is {event.task}")
    return " ".join(parts)


def _describe_decision(kind: str, args: dict[str, Any]) -> str:
    if "segments" in args:
        return f"{kind} segments {' and '.join(map(str, args['segments']))}"
    if "segment" in args:
        return f"{kind} segment {args['segment']}"
    return kind


__all__ = ["KEYMAP", "Command", "DialogueManager", "Question", "Turn",
           "sentence", "task_from_words", "NON_TASK_LABELS"]
