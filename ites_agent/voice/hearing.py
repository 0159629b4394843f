"""Hearing a reply in the dialogue's context: which recognizer, which grammar, how sure.

Why context: a recognizer that may answer anything answers the nearest phrase it knows, and
the nearest phrase may name segment 9 of 7, or "door" in a drawer scene. What the dialogue
expects (`Listen.expect`: the segment count, the task names, the scene's words, the kind of
answer asked for) narrows it:
- the pocketsphinx command grammar is rebuilt for each question, with the numbers 1..N only
  and the task names (a few ms: each grammar is compiled once and kept);
- whisper's n-best reply hypotheses (its beam search makes them anyway) are rescored: a
  hypothesis naming a segment that does not exist is all but ruled out, one the reply parser
  cannot understand (or reads only with little confidence) loses, a correction in the scene's
  words wins over one foreign to it; a word foreign to the context is also tried snapped to
  the nearest scene word or segment number ("put down the stamp" -> "the spam", "ive" ->
  "five"), at a lower confidence, so that what it decides is read back.

How sure (`UtteranceHeard.confidence`): whisper's confidence of the chosen hypothesis (its mean
token probability, discounted by the no-speech probability), times the share of the n-best's
probability mass that means the same action ("ignore segment five" and "Ignore segment 5."
agree; "ignore segment five" and "ignore segment nine" do not). With the grammar engine
configured (`asr.command_engine = "pocketsphinx"`) both engines hear a reply, at the same
time (the grammar pass in a second thread, whisper's in the caller's): when the
grammar's reading means the same action as whisper's, the reply is as sure as whisper says;
when they disagree the confidence is halved, and the dialogue reads the command back before
doing it. Pocketsphinx's own lattice posterior does not tell a right number from a wrong one
(0.33 for "ignore segment two" heard right, 0.28 for "five" forced onto "one"), so it is not
used as the confidence.

Why whisper's pass is never skipped, though it is most of the wait for the answer: a grammar
reading alone cannot be trusted. Checked against a free phone loop (the grammar path's score
minus the phone loop's, per frame), replies outside the grammar fit as well as replies in it
("open the drawer" heard as "okay": 4.6, "help" as "do": 3.1; right readings: median 2.3),
and numbers never separate ("six" forced onto "three": 5.8). Skipping whisper at any fit
that keeps most right readings would carry out wrong actions.
"""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from difflib import SequenceMatcher
from typing import Any

import numpy as np

from ites_agent.config import Settings
from ites_agent.dialogue.actions import Expect, Listen
from ites_agent.dialogue.events import UtteranceHeard
from ites_agent.speech.audio import RATE
from ites_agent.speech.recognizers.base import NUMBER_WORDS

#: n-best hypotheses kept from whisper's beam for a reply.
HYPOTHESES = 5
#: Score (log-probability units) taken off a hypothesis naming a segment that does not exist.
NO_SUCH_SEGMENT = 6.0
#: ... off one the reply parser cannot understand.
NOT_UNDERSTOOD = 1.5
#: ... added for each word of a correction that the scene knows (its objects, transcripts).
SCENE_WORD = 0.3
#: Confidence factor when the grammar engine and whisper disagree on the action.
DISAGREE = 0.5


@dataclass(frozen=True)
class Hypothesis:
    """One reading of a reply, scored in context."""

    text: str
    confidence: float
    score: float
    action: tuple


def action_key(intent: Any) -> tuple:
    """What a parsed reply would do: the same key means the same action."""
    text = getattr(intent, "new_text", None)
    norm = " ".join("".join(c for c in text.lower() if c.isalnum() or c == " ").split()) \
        if text else None
    return (getattr(intent, "intent", "UNKNOWN"), getattr(intent, "segment", None),
            getattr(intent, "segment2", None), norm, getattr(intent, "task", None),
            getattr(intent, "direction", None))


def named_segments(intent: Any) -> list[int]:
    """The segment numbers a parsed reply names."""
    return [n for n in (getattr(intent, "segment", None), getattr(intent, "segment2", None))
            if n is not None]


#: Confidence factor of a hypothesis made by snapping words to the context.
SNAPPED = 0.8
#: How alike (difflib ratio) a heard word must be to a scene word / a number word to snap.
SNAP_WORD, SNAP_NUMBER = 0.5, 0.75
#: Words never snapped: the reply vocabulary itself.
_KEEP_WORDS = frozenset("""a an the it is to of and or no not yes segment step says say it's
that this with previous next one them merge ignore keep undo redo help split save again
please put pick place grasp release bring move open close wipe pour hold cut down up on in
into off from here there your hand""".split())


def _snap(word: str, vocabulary: Sequence[str], least: float) -> str | None:
    best, ratio = None, least
    for candidate in vocabulary:
        r = SequenceMatcher(None, word, candidate).ratio()
        if r >= ratio and candidate != word:
            best, ratio = candidate, r
    return best


def snapped(text: str, expect: Expect) -> str | None:
    """`text` with words foreign to the context replaced by the nearest words it knows: the
    scene's words for a heard object ("the stamp" -> "the spam"; only after an article, where
    an object is named, so a new verb such as "grab" stays), number words up to the segment
    count for a heard "ive"; None when nothing was replaced. Only ever a hypothesis: it is
    read back when it decides the action."""
    scene = [w.lower() for w in expect.words if len(w) > 2]
    numbers = NUMBER_WORDS[: expect.segments or len(NUMBER_WORDS)]
    tasks = {w for t in expect.tasks for w in t.lower().split()}
    out, changed, before = [], False, ""
    for token in text.split():
        core = token.strip(".,!?;:\"'").lower()
        tail = token[len(token.rstrip(".,!?;:\"'")):]
        new = None
        if len(core) >= 3 and core.isalpha() and core not in _KEEP_WORDS and \
                core not in scene and core not in numbers and core not in tasks and \
                not core.endswith("ing"):
            new = _snap(core, numbers, SNAP_NUMBER)
            if new is None and before in ("the", "a", "an"):  # an object's place
                new = _snap(core, scene, SNAP_WORD)
        before = core
        if new:
            out.append(new + tail)
            changed = True
        else:
            out.append(token)
    return " ".join(out) if changed else None


#: ... off one where a number should follow "segment" or "merge" but a non-word does.
UNREAD_NUMBER = 1.0
_NUMBER_PLACE = re.compile(r"\b(?:segments?|steps?|merge)\s+([a-z]+)\b")
_NOT_NUMBERS = frozenset({"with", "them", "it", "the", "this", "that", "is", "says", "and",
                          "to", "please", "number", "one", "again"})


def _unread_number(text: str) -> bool:
    """Whether a number's place holds a word that is no number ("ignore segment ive")."""
    for m in _NUMBER_PLACE.finditer(text.lower()):
        word = m.group(1)
        if word not in NUMBER_WORDS and word not in _NOT_NUMBERS and not word.isdigit():
            return True
    return False


def rescore(alternatives: list[tuple[str, float]], expect: Expect,
            parse: Callable[[str], Any]) -> list[Hypothesis]:
    """The hypotheses (text, confidence), and their snapped forms (`snapped`), ordered by
    their fit to the context, each with the share of probability mass of its action folded
    into its confidence."""
    scene = {w.lower() for w in expect.words}
    scored: list[tuple[str, float, float, tuple]] = []
    extended = list(alternatives)
    for text, confidence in alternatives:
        fixed = snapped(text, expect)
        if fixed is not None and fixed not in (t for t, _ in extended):
            extended.append((fixed, confidence * SNAPPED))
    for text, confidence in extended:
        if not text.strip():
            continue
        intent = parse(text)
        score = math.log(max(confidence, 1e-6))
        score += math.log(max(float(getattr(intent, "confidence", 1.0) or 0.0), 1e-3))
        if expect.segments and any(not 1 <= n <= expect.segments for n in named_segments(intent)):
            score -= NO_SUCH_SEGMENT
        if getattr(intent, "intent", "UNKNOWN") == "UNKNOWN":
            score -= NOT_UNDERSTOOD
        if _unread_number(text):
            score -= UNREAD_NUMBER
        new_text = getattr(intent, "new_text", None) or ""
        score += SCENE_WORD * sum(1 for w in new_text.lower().split() if w.strip(".,!?") in scene)
        scored.append((text, confidence, score, action_key(intent)))
    if not scored:
        return []
    top = max(s for _, _, s, _ in scored)
    weight = [math.exp(s - top) for _, _, s, _ in scored]
    total = sum(weight)
    mass: dict[tuple, float] = {}
    for (_, _, _, key), w in zip(scored, weight, strict=True):
        mass[key] = mass.get(key, 0.0) + w / total
    out = [Hypothesis(text, confidence * mass[key], score, key)
           for text, confidence, score, key in scored]
    return sorted(out, key=lambda h: -h.score)


class Hearing:
    """Which recognizer hears a reply, in which context, and how sure it is.

    One recognizer per purpose, built on first use and kept (models load once per process).
    `hear` is thread-safe (one reply at a time).
    """

    def __init__(self, settings: Settings, made: dict[str, Any] | None = None,
                 parse: Callable[[str], Any] | None = None) -> None:
        self.settings = settings
        self._made: dict[str, Any] = dict(made or {})
        self._parse = parse
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None

    def parse(self, text: str) -> Any:
        """The reply parser's reading of `text` (`language.intents.intent_parser` of the
        settings: their phrase file and encoder cache, by default)."""
        if self._parse is None:
            # deferred: the parser's module loads the sentence encoder's runtime (~1 s)
            from ites_agent.language.intents import intent_parser

            self._parse = intent_parser(self.settings)
        return self._parse(text)

    def get(self, purpose: str) -> Any:
        """The configured recognizer for `purpose` ("command" or "instruction")."""
        if purpose not in self._made:
            # deferred: the engines' modules load their runtimes (~1 s); built on first use
            from ites_agent.speech.recognizers import make_recognizer

            self._made[purpose] = make_recognizer(self.settings, purpose=purpose)
        return self._made[purpose]

    def free_reply(self) -> Any:
        """The recognizer of a free reply: the configured engine heard as for a short reply
        (whisper's one quick pass with the command prompt and its n-best kept, Azure with the
        command phrases), not as an instruction of the demonstration (the guard's passes over
        30 s windows cost seconds while the user waits)."""
        if "free" not in self._made:
            # deferred: the engines' modules load their runtimes (~1 s); built on first use
            from ites_agent.speech.recognizers import make_recognizer

            free = self.settings.model_copy(deep=True)
            free.asr.command_engine = "same"
            recognizer = make_recognizer(free, purpose="command")
            if hasattr(recognizer, "hypotheses"):
                recognizer.hypotheses = HYPOTHESES
            self._made["free"] = recognizer
        return self._made["free"]

    def warm(self, samples: np.ndarray | None = None, expect: Expect | None = None) -> None:
        """Load every engine a reply needs and, given `samples` (16 kHz speech, e.g. the
        agent's own voice saying "yes"), run each once, so that the first reply is heard as
        fast as the others: the reply parser (MiniLM), the grammar engine with the question's
        grammar, whisper's reply pass. A warmed engine hears later replies
        exactly as a cold one would: nothing of the warming audio is kept."""
        with self._lock:
            self.parse("yes")
            engine = self.get("command")
            if getattr(engine, "name", "") == "pocketsphinx":
                engine.use_grammar(self.grammar_for(expect or Expect()))
                if samples is not None and len(samples):
                    engine.transcribe(samples, RATE)
            free = self.free_reply()
            if samples is not None and len(samples):
                free.transcribe(samples, RATE)

    def grammar_for(self, expect: Expect) -> str:
        """The command grammar of one question (see the module docstring)."""
        # deferred: the engines' package loads their runtimes (see `get`)
        from ites_agent.speech.recognizers.pocketsphinx import TASK_WORDS, command_grammar

        grammar_engine = self.get("command")
        known = getattr(grammar_engine, "knows", lambda word: True)
        tasks = [t for t in (expect.tasks or TASK_WORDS)
                 if t.strip() and all(known(w) for w in t.lower().split())]
        return command_grammar(expect.segments or None, tasks or TASK_WORDS,
                               expect_task="task" in expect.answers)

    def hear(self, samples: np.ndarray, listen: Listen) -> UtteranceHeard:
        """Transcribe one reply to the question `listen` asks, in its context."""
        with self._lock:
            if listen.purpose != "command":
                result = self.get(listen.purpose).transcribe(samples, RATE, hints=listen.hints)
                return UtteranceHeard(result.text, confidence=result.confidence, audio=samples,
                                      via="speech", engine=result.engine)
            return self._hear_reply(samples, listen)

    def _beside(self) -> ThreadPoolExecutor:
        """The thread the grammar pass runs in while whisper's runs in the caller's: the two
        passes are independent until their readings are compared, and on two cores the
        grammar pass (about a fifth of whisper's time) then costs no waiting."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="grammar-pass")
        return self._pool

    def _hear_reply(self, samples: np.ndarray, listen: Listen) -> UtteranceHeard:
        engine = self.get("command")
        grammar: Future | None = None
        if getattr(engine, "name", "") == "pocketsphinx":
            engine.use_grammar(self.grammar_for(listen.expect))
            grammar = self._beside().submit(engine.transcribe, samples, RATE,
                                            hints=listen.hints)
        free = self.free_reply()
        try:
            result = free.transcribe(samples, RATE, hints=listen.hints)
        finally:
            grammar_text = grammar.result().text if grammar is not None else None
        details = getattr(free, "last", None)
        alternatives = list(getattr(details, "alternatives", ()) or ())
        if not alternatives and result.text:
            alternatives = [(result.text, float(result.confidence))]
        ranked = rescore(alternatives, listen.expect, self.parse)
        if not ranked:
            if grammar_text:  # whisper heard nothing the grammar engine did: not sure at all
                return UtteranceHeard(grammar_text, confidence=0.0, audio=samples, via="speech",
                                      engine="pocketsphinx",
                                      alternatives=(grammar_text,))
            return UtteranceHeard("", confidence=0.0, audio=samples, via="speech",
                                  engine=result.engine)
        best = ranked[0]
        confidence = best.confidence
        engine_name = result.engine
        if grammar_text:
            agree = action_key(self.parse(grammar_text)) == best.action
            confidence = confidence if agree else confidence * DISAGREE
            engine_name = f"{result.engine}+pocketsphinx"
        others = [h.text for h in ranked[1:] if h.text != best.text]
        if grammar_text and grammar_text not in others and grammar_text != best.text:
            others.append(grammar_text)
        return UtteranceHeard(best.text, confidence=round(float(confidence), 4), audio=samples,
                              via="speech", engine=engine_name,
                              alternatives=tuple(dict.fromkeys(others))[:4])


__all__ = ["HYPOTHESES", "Hearing", "Hypothesis", "action_key", "rescore"]
