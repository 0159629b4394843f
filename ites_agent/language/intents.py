"""What a reply means to the dialogue: confirm, reject, merge, ignore, redo, correct, undo, help.

Why rules over phrases and not the task classifier: replies are short commands with numbers in
them ("merge 2 and 3", "segment 3 says close the fridge"), and the dialogue needs those numbers
and the corrected text exactly, not a class. The phrases live in `prompts/intents.toml` as data
(what people say, what the recognizer mishears it as: "march with the previous one"), so they
can be changed without touching this code. Matching works on whole words after lowercasing,
dropping punctuation and fillers, and undoing known recognizer slips; the order of the checks
decides between overlapping phrases (a correction's own text may contain "drop" or "again";
"no, grasp the cup" corrects rather than rejects; "don't merge" refuses).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Literal

from ites_agent.errors import ConfigError

INTENTS: tuple[str, ...] = (
    "CONFIRM", "REJECT", "MERGE", "IGNORE", "REDO", "CORRECT", "UNDO", "HELP",
)
"""What a reply can mean; UNKNOWN when nothing matches (the dialogue asks again)."""
UNKNOWN_INTENT = "UNKNOWN"
_COMMANDS = ("MERGE", "IGNORE", "UNDO", "REDO", "HELP")
"""Intents announced by a command word; when several appear, the first one said wins."""


@dataclass(frozen=True)
class Intent:
    """One reply, understood."""

    text: str
    intent: str
    segment: int | None = None
    """The segment or step the reply names (1-based, as the user counts)."""
    segment2: int | None = None
    """A second segment ("merge 2 and 3")."""
    new_text: str | None = None
    """The corrected transcript of a CORRECT."""
    task: str | None = None
    """The task label a CORRECT names ("step 2 is grasping" -> GRASP)."""
    direction: Literal["previous", "next"] | None = None
    """"merge with the previous/next one"."""

    def to_dict(self) -> dict:
        """The JSON object `ites intent --json` prints."""
        return asdict(self)


@dataclass(frozen=True)
class Phrases:
    """The contents of `prompts/intents.toml`, compiled for matching."""

    fillers: tuple[str, ...]
    slips: tuple[tuple[str, str], ...]
    numbers: dict[str, int]
    slot_numbers: dict[str, int]
    segment_words: frozenset[str]
    directions: dict[str, tuple[str, ...]]
    intents: dict[str, tuple[str, ...]]
    negations: tuple[str, ...]
    correct_explicit: tuple[str, ...]
    correct_if_instruction: tuple[str, ...]
    segment_verbs: tuple[str, ...]
    instruction_verbs: frozenset[str]
    task_names: dict[str, str]


def _longest_first(items) -> tuple[str, ...]:
    return tuple(sorted({clean_words(i) for i in items}, key=lambda p: (-len(p.split()), p)))


@lru_cache(maxsize=4)
def load_phrases(path: Path | None = None) -> Phrases:
    """Read and compile the phrase file (cached); a broken file raises `ConfigError`."""
    if path is None:
        from ites_agent.config import get_settings

        path = Path(get_settings().language.intents_file)
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        task_names = {
            clean_words(name): label
            for label, names in data["task_names"].items()
            for name in names
        }
        return Phrases(
            fillers=_longest_first(data["fillers"]),
            slips=tuple(
                sorted(((clean_words(k), clean_words(v)) for k, v in data["slips"].items()),
                       key=lambda kv: -len(kv[0].split()))
            ),
            numbers={k: int(v) for k, v in data["numbers"].items()},
            slot_numbers={k: int(v) for k, v in data["numbers_slot_only"].items()},
            segment_words=frozenset(data["segment_words"]["words"]),
            directions={k: _longest_first(v) for k, v in data["direction"].items()},
            intents={k: _longest_first(v["phrases"]) for k, v in data["intents"].items()},
            negations=_longest_first(data["negation"]["words"]),
            correct_explicit=_longest_first(data["correct"]["explicit"]),
            correct_if_instruction=_longest_first(data["correct"]["if_instruction"]),
            segment_verbs=_longest_first(data["correct"]["segment_verbs"]),
            instruction_verbs=frozenset(data["instruction"]["verbs"]),
            task_names=task_names,
        )
    except FileNotFoundError:
        raise ConfigError(f"{path}: phrase file of the reply intents not found") from None
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError, AttributeError) as exc:
        problem = f"phrase file of the reply intents is malformed ({exc})"
        raise ConfigError(f"{path}: {problem}") from None


def clean_words(text: str) -> str:
    """Lowercase words and digits only; "don't" -> "dont", "2nd" -> "2", "&" -> "and"."""
    text = text.lower().replace("\u2019", "'").replace("'", "")
    text = text.replace("&", " and ").replace("#", " number ")
    text = re.sub(r"\b(\d+)(st|nd|rd|th)\b", r"\1", text)
    return " ".join(re.findall(r"[a-z0-9]+", text))


def _find(haystack: str, phrase: str) -> int:
    """Word-boundary position of `phrase` in `haystack`, or -1."""
    m = re.search(rf"(?<!\S){re.escape(phrase)}(?!\S)", haystack)
    return m.start() if m else -1


def _replace_words(text: str, phrase: str, by: str) -> str:
    return re.sub(rf"(?<!\S){re.escape(phrase)}(?!\S)", by, text)


def _apply_slips(text: str, phrases: Phrases) -> str:
    for wrong, right in phrases.slips:
        text = _replace_words(text, wrong, right)
    return " ".join(text.split())


def _drop_fillers(text: str, phrases: Phrases) -> str:
    for filler in phrases.fillers:
        text = _replace_words(text, filler, " ")
    return " ".join(text.split())


def _number(word: str, phrases: Phrases, slot: bool) -> int | None:
    if word.isdigit():
        return int(word)
    if word in phrases.numbers:
        return phrases.numbers[word]
    if slot and word in phrases.slot_numbers:
        return phrases.slot_numbers[word]
    return None


_ORDINALS = {"first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth",
             "ninth", "tenth", "eleventh", "twelfth"}
_LINKS = {"and", "with", "into", "to", "plus", "onto", "in"}


def _segments(words: list[str], phrases: Phrases) -> list[int]:
    """Segment numbers named in the reply, in the order said.

    A number counts when something marks it as a reference: a segment word before it
    ("segment 3", "step two"), "one"/a segment word after it ("the second one"), a link to
    another number ("2 and 3"), or being a digit. "one" alone ("this one", "the next one") is a
    pronoun, and slot-only words ("to", "for") count only in those marked places.
    """
    seg_words = phrases.segment_words - {"one"}
    found: list[int] = []
    for i, w in enumerate(words):
        prev = words[i - 1] if i else ""
        nxt = words[i + 1] if i + 1 < len(words) else ""
        after = words[i + 2] if i + 2 < len(words) else ""
        pair_start = nxt in _LINKS and (
            _number(after, phrases, True) is not None
            or (after in seg_words and i + 3 < len(words))
        )
        pair_end = prev in _LINKS and bool(found)
        marked = prev in seg_words or pair_end or pair_start or nxt in phrases.segment_words
        n = _number(w, phrases, slot=marked)
        if n is None:
            continue
        if w.isdigit() or marked:
            found.append(n)
        elif w in _ORDINALS:
            if prev == "the" and (not nxt or nxt in _LINKS):
                found.append(n)  # "ignore the second"
        elif w != "one" and prev not in ("a", "an", "the", "this", "that"):
            found.append(n)  # "ignore three"
    return found


def _direction(text: str, phrases: Phrases) -> Literal["previous", "next"] | None:
    best: tuple[int, str] | None = None
    for name, items in phrases.directions.items():
        for item in items:
            pos = _find(text, item)
            if pos >= 0 and (best is None or pos < best[0]):
                best = (pos, name)
    return best[1] if best else None  # type: ignore[return-value]


def _first_command(text: str, phrases: Phrases) -> tuple[int, str] | None:
    best: tuple[int, str] | None = None
    for intent in _COMMANDS:
        for phrase in phrases.intents.get(intent, ()):
            pos = _find(text, phrase)
            if pos >= 0 and (best is None or pos < best[0]):
                best = (pos, intent)
    return best


def _has_instruction(text: str, phrases: Phrases) -> bool:
    return any(w in phrases.instruction_verbs for w in text.split())


def _strip_fillers_at_ends(text: str, phrases: Phrases) -> str:
    words = text.split()
    changed = True
    while words and changed:
        changed = False
        for filler in phrases.fillers + ("the", "that", "to", "a"):
            f = filler.split()
            if words[: len(f)] == f and filler not in ("the", "a") or (
                filler in ("that", "to") and words[:1] == [filler]
            ):
                words = words[len(f):]
                changed = True
                break
            if len(words) >= len(f) and words[-len(f):] == f and filler not in ("the", "a", "to"):
                words = words[: -len(f)]
                changed = True
                break
    return " ".join(words)


def _task_name(text: str, phrases: Phrases) -> str | None:
    words = text.split()
    while words and words[0] in ("a", "an", "the", "just", "actually", "really", "called"):
        words = words[1:]
    while words and words[-1] in ("step", "task", "one", "actually"):
        words = words[:-1]
    return phrases.task_names.get(" ".join(words))


def _correction(remainder: str, phrases: Phrases) -> tuple[str | None, str | None]:
    """(new_text, task) from what follows "is"/"should say": a task name or a transcript."""
    remainder = _strip_fillers_at_ends(remainder, phrases)
    if not remainder:
        return None, None
    task = _task_name(remainder, phrases)
    return (None, task) if task else (remainder, None)


def _verdict(remainder: str, phrases: Phrases) -> str | None:
    """CONFIRM or REJECT when the whole remainder is a yes/no phrase ("segment 2 is wrong")."""
    remainder = _drop_fillers(remainder, phrases)
    for intent in ("REJECT", "CONFIRM"):
        if remainder in phrases.intents.get(intent, ()):
            return intent
    return None


def _strip_prefixes(text: str, prefixes: tuple[str, ...]) -> str:
    """`text` without any chain of leading prefixes ("wrong its place it" -> "place it")."""
    changed = True
    while changed:
        changed = False
        for prefix in prefixes:
            if text == prefix or text.startswith(prefix + " "):
                text = text[len(prefix):].strip()
                changed = True
                break
    return text


def parse_intent(text: str, phrases: Phrases | None = None) -> Intent:
    """Understand one reply; `intent` is UNKNOWN when nothing in it matches."""
    phrases = phrases or load_phrases()
    raw = _apply_slips(clean_words(text), phrases)
    core = _drop_fillers(raw, phrases)
    words = core.split()
    if not words:
        return Intent(text, UNKNOWN_INTENT)
    numbers = _segments(words, phrases)
    seg = numbers[0] if numbers else None
    seg2 = numbers[1] if len(numbers) > 1 else None
    direction = _direction(core, phrases)
    command = _first_command(core, phrases)

    # 1. "segment 3 says close the fridge", "step 2 is grasping"
    seg_words = "|".join(sorted(phrases.segment_words - {"one"}))
    verbs = "|".join(re.escape(v) for v in phrases.segment_verbs)
    m = re.search(rf"(?<!\S)(?:{seg_words}) (\S+) (?:{verbs})(?!\S)(.*)$", raw)
    if m is None:  # "the second one is placing"
        m = re.search(rf"(?<!\S)(\S+) (?:one|{seg_words}) (?:{verbs})(?!\S)(.*)$", raw)
    if m and _number(m.group(1), phrases, True) is not None:
        before = raw[: m.start()]
        if not (command and _first_command(_drop_fillers(before, phrases), phrases)):
            number = _number(m.group(1), phrases, True)
            verdict = _verdict(m.group(2), phrases)
            if verdict:
                return Intent(text, verdict, number)
            new_text, task = _correction(m.group(2), phrases)
            if task == "NONE":  # "step 3 is nothing": that segment is no step
                return Intent(text, "IGNORE", _number(m.group(1), phrases, True))
            if new_text or task:
                return Intent(text, "CORRECT", _number(m.group(1), phrases, True), None,
                              new_text, task, None)

    # 2. "it should say grasp the cup", "change it to place the spam"
    for prefix in phrases.correct_explicit:
        pos = _find(raw, prefix)
        if pos >= 0:
            verdict = _verdict(raw[pos + len(prefix):], phrases)
            if verdict:
                return Intent(text, verdict, seg)
            new_text, task = _correction(raw[pos + len(prefix):], phrases)
            if new_text or task:
                return Intent(text, "CORRECT", seg, None, new_text, task, None)

    # 3. "don't merge them": a refused command
    if command is not None:
        for neg in phrases.negations:
            pos = _find(core, neg)
            if 0 <= pos < command[0]:
                return Intent(text, "REJECT", seg, seg2, None, None, direction)

    # 4. commands
    if command is not None:
        intent = command[1]
        if intent == "MERGE":
            return Intent(text, "MERGE", seg, seg2, None, None, direction)
        return Intent(text, intent, seg, seg2, None, None,
                      direction if intent in ("REDO", "IGNORE") else None)

    # 5. "no, grasp the cup" / "grasp the cup instead": a correction without a keyword
    for prefix in phrases.correct_if_instruction:
        if core.startswith(prefix + " "):
            rest = _strip_prefixes(raw[_find(raw, prefix) + len(prefix):].strip(),
                                   phrases.correct_if_instruction)
            if _has_instruction(rest, phrases):
                new_text, task = _correction(rest, phrases)
                if new_text or task:
                    return Intent(text, "CORRECT", seg, None, new_text, task, None)
    if core.endswith(" instead") and _has_instruction(core, phrases):
        new_text, task = _correction(raw[: raw.rfind(" instead")], phrases)
        return Intent(text, "CORRECT", seg, None, new_text, task, None)

    # 6. plain no / yes: the longest phrase wins ("no, it's fine" confirms, "not right" rejects)
    best: tuple[int, int, str] | None = None
    for rank, intent in enumerate(("REJECT", "CONFIRM")):
        for phrase in phrases.intents.get(intent, ()):
            if _find(core, phrase) >= 0 or _find(raw, phrase) >= 0:
                key = (len(phrase.split()), -rank, intent)
                best = key if best is None or key > best else best
    if best is not None:
        return Intent(text, best[2], seg, None, None, None, None)
    return Intent(text, UNKNOWN_INTENT, seg, seg2, None, None, direction)
