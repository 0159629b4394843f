"""What a reply means to the dialogue: a learned intent with exact slots and a confidence.

Why a classifier for the intent and rules for the slots: people say the same thing in many ways
("ignore 3", "get rid of segment three, nothing happens there", "that one isn't part of the
task"), which no phrase list keeps up with, while the dialogue needs the numbers and the
corrected text of a reply *exactly* ("merge 2 and 3", "segment 3 says close the fridge"), which
a classifier cannot give. So:
- the intent comes from a multinomial logistic regression over two views of the reply: its
  MiniLM sentence embedding (meaning: "take that back" ~ "undo") and TF-IDF of its words, word
  pairs and character n-grams (form: the one word that decides, recognizer slips). It is
  trained on `models/intents/train.jsonl` (`ites train --intents`) and measured on a test split
  written apart (`benchmarks/intents.py`); its probabilities are calibrated by one temperature
  fitted on out-of-fold predictions, so `Intent.confidence` can decide when to ask back;
- the slots come from a deterministic extractor over the words of `prompts/intents.toml`:
  numbers said, typed or misheard ("to", "for", "ate"; "segment hate says ..." is recovered
  but flagged), "not 3, 4" and "five, sorry, six" taking a number back, directions, and the
  frames of a correction ("segment N says X", "it should say X", "not X, Y", "X instead");
- before classifying, the numbers become "num" and a corrected text introduced by a strong
  frame becomes "something", so a correction that happens to contain "drop" or "cut" is read
  by its frame and not by its words.

The model is a `.npz` of plain arrays read with `allow_pickle=False` (loading runs no code),
loaded once per process beside the task recognizer's encoder. Settings come from the caller:
`intent_parser(settings)` parses with the settings' phrase file and encoder cache; without
them the built-in ones are used (nothing here reads the process's settings).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
import threading
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache, partial
from pathlib import Path
from typing import Literal

import numpy as np

from ites_agent.config import LanguageSettings, Settings
from ites_agent.errors import ConfigError, ItesError, ModelFileError
from ites_agent.language.embedding import embed
from ites_agent.language.model_files import write_arrays

INTENTS: tuple[str, ...] = (
    "CONFIRM", "REJECT", "MERGE", "IGNORE", "KEEP", "SPLIT", "REDO", "REPEAT", "CORRECT",
    "UNDO", "HELP", "SAVE",
)
"""What a reply can mean. KEEP brings an ignored segment back, SPLIT cuts a segment at its
second stop, REPEAT asks for the question again (it changes nothing), SAVE writes the task
model (the `s` key). UNKNOWN when the reply is none of these (the dialogue answers with help)."""
UNKNOWN_INTENT = "UNKNOWN"
CLASS_LABELS: tuple[str, ...] = INTENTS + (UNKNOWN_INTENT,)
"""The classifier's classes: the intents and UNKNOWN, learned from off-topic talk and noise."""

MODELS_DIR = Path(__file__).resolve().parents[2] / "models" / "intents"
MODEL_FILE = MODELS_DIR / "intents.npz"
TRAIN_FILE = MODELS_DIR / "train.jsonl"
TEST_FILE = MODELS_DIR / "test.jsonl"

FORMAT_VERSION = 1
REGULARIZATION_C = 10.0
"""Inverse L2 strength of the logistic regression (ten-fold CV on the corpus, benchmark)."""
LEXICAL_WEIGHT = 1.0
"""Scale of the unit-length TF-IDF block beside the unit-length embedding."""
MIN_FEATURE_COUNT = 2
"""A lexical feature enters the vocabulary when at least this many training replies have it."""
EMBEDDING_DECIMALS = 5
"""Embeddings are rounded before fitting, so thread noise cannot change the trained bytes."""
GUESSED_NUMBER_CAP = 0.5
"""Confidence ceiling of a reply whose segment number was recovered from a non-number word."""
_NUM = "num"
_SOMETHING = "something"
SLOTS = ("segment", "segment2", "new_text", "task", "direction")
_SLOTS_OF: dict[str, tuple[str, ...]] = {
    "MERGE": ("segment", "segment2", "direction"),
    "IGNORE": ("segment", "segment2", "direction"),
    "KEEP": ("segment",), "SPLIT": ("segment",), "REDO": ("segment", "direction"),
    "CORRECT": ("segment", "new_text", "task"),
    "CONFIRM": ("segment",), "REJECT": ("segment",),
    "UNKNOWN": ("segment", "segment2", "direction"),
}
"""Which slots an intent carries; the others are dropped (a direction means nothing to UNDO)."""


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
    confidence: float = 1.0
    """Calibrated probability that `intent` is what was meant (capped when a number had to be
    guessed); the voice loop asks back below its threshold."""
    problem: str | None = None
    """Why the slots cannot be trusted as they are: a segment that does not exist (when the
    number of segments is given) or a number recovered from another word."""

    def to_dict(self) -> dict:
        """The JSON object `ites intent --json` prints."""
        return asdict(self)


# ----------------------------------------------------------------------------- the lexicons
@dataclass(frozen=True)
class Phrases:
    """The contents of `prompts/intents.toml`, compiled for matching."""

    fillers: tuple[str, ...]
    slips: tuple[tuple[str, str], ...]
    numbers: dict[str, int]
    slot_numbers: dict[str, int]
    guessed_numbers: dict[str, int]
    segment_words: frozenset[str]
    directions: dict[str, tuple[str, ...]]
    correct_explicit: tuple[str, ...]
    correct_if_instruction: tuple[str, ...]
    segment_verbs: tuple[str, ...]
    instruction_verbs: frozenset[str]
    tail: tuple[str, ...]
    counted: frozenset[str]
    self_repair: tuple[str, ...]
    task_names: dict[str, str]
    yes_words: tuple[str, ...]
    """Short yes answers ("yes", "yeah", "right")."""
    no_words: tuple[str, ...]
    """Short no answers ("no", "nope", "wrong")."""
    word_frames: tuple[str, ...]
    """What a reply to the word question puts before the word meant ("the word is")."""


def _longest_first(items) -> tuple[str, ...]:
    return tuple(sorted({clean_words(i) for i in items}, key=lambda p: (-len(p.split()), p)))


def load_phrases(path: Path | None = None) -> Phrases:
    """Read and compile the phrase file (None: the bundled prompts/intents.toml; cached); a
    broken file raises `ConfigError`."""
    return _load_phrases(Path(path) if path is not None else LanguageSettings().intents_file)


@lru_cache(maxsize=4)
def _load_phrases(path: Path) -> Phrases:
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
            guessed_numbers={k: int(v) for k, v in data["numbers_guessed"].items()},
            segment_words=frozenset(data["segment_words"]["words"]),
            directions={k: _longest_first(v) for k, v in data["direction"].items()},
            correct_explicit=_longest_first(data["correct"]["explicit"]),
            correct_if_instruction=_longest_first(data["correct"]["if_instruction"]),
            segment_verbs=_longest_first(data["correct"]["segment_verbs"]),
            instruction_verbs=frozenset(data["instruction"]["verbs"]),
            tail=_longest_first(data["instruction"]["tail"]),
            counted=frozenset(data["instruction"]["counted"]),
            self_repair=_longest_first(data["instruction"]["self_repair"]),
            task_names=task_names,
            yes_words=_longest_first(data["answers"]["yes"]),
            no_words=_longest_first(data["answers"]["no"]),
            word_frames=_longest_first(data["answers"]["word_frames"]),
        )
    except FileNotFoundError:
        raise ConfigError(f"{path}: phrase file of the reply intents not found") from None
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError, AttributeError) as exc:
        problem = f"phrase file of the reply intents is malformed ({exc})"
        raise ConfigError(f"{path}: {problem}") from None


def clean_words(text: str) -> str:
    """Lowercase words and digits only; "don't" -> "dont", "2nd" -> "2", "&" -> "and"."""
    text = str(text).lower().replace("\u2019", "'").replace("'", "")
    text = text.replace("&", " and ").replace("#", " number ").replace("-", " ")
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


def normalize(text: str, phrases: Phrases) -> str:
    """Clean words with the recognizer's slips undone, and counts ("two steps") marked as such
    before "steps" becomes the segment noun "step"."""
    words = clean_words(text).split()
    for i in range(len(words) - 1):
        if words[i + 1] in phrases.counted and (
                words[i].isdigit() or words[i] in phrases.numbers) and words[i] != "one":
            words[i] = "several"
    return _apply_slips(" ".join(words), phrases)


# ----------------------------------------------------------------------------- slots
_ORDINALS = {"first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth",
             "ninth", "tenth", "eleventh", "twelfth"}
_LINKS = {"and", "with", "into", "to", "plus", "onto", "in", "of"}
_DETERMINERS = {"a", "an", "the", "this", "that", "those", "these", "both", "all", "take"}
_STRONG_VERBS = ("says", "said", "should say", "should read", "reads")
"""Segment verbs after which anything said is the new transcript (masked for the classifier);
after the others ("is", "should be") only an instruction or a task name is ("segment 8 should
be part of segment 7" is no transcript)."""


def _number(word: str, phrases: Phrases, slot: bool) -> int | None:
    if word.isdigit():
        return int(word)
    if word in phrases.numbers:
        return phrases.numbers[word]
    if slot and word in phrases.slot_numbers:
        return phrases.slot_numbers[word]
    return None


def _segments(words: list[str], phrases: Phrases) -> list[tuple[int, int]]:
    """(word position, number) of each segment the reply names, in the order said.

    A number counts when something marks it as a reference: a segment word before it
    ("segment 3", "step two"), "one"/a segment word after it ("the second one"), a link to
    another number ("2 and 3"), or being a digit. "one" alone ("this one", "the next one") is a
    pronoun, and slot-only words ("to", "for") count only in those marked places. A number
    right after "not" is taken back when another follows ("not 3, ignore 4"), and so is one
    followed by a self-repair ("five, sorry, six").
    """
    seg_words = phrases.segment_words - {"one"}
    found: list[tuple[int, int]] = []
    for i, w in enumerate(words):
        prev = words[i - 1] if i else ""
        nxt = words[i + 1] if i + 1 < len(words) else ""
        after = words[i + 2] if i + 2 < len(words) else ""
        pair_start = nxt in _LINKS and (
            _number(after, phrases, True) is not None
            or (after in seg_words and i + 3 < len(words))
        )
        pair_end = prev in _LINKS and bool(found) and found[-1][0] >= i - 3
        marked = prev in seg_words or pair_end or pair_start or nxt in phrases.segment_words
        n = _number(w, phrases, slot=marked)
        if n is None or (w == "one" and nxt in seg_words and prev not in seg_words):
            continue  # "keep it as one step" counts steps, it names none
        if w.isdigit() or marked:
            found.append((i, n))
        elif w in _ORDINALS:
            if prev == "the" and (not nxt or nxt in _LINKS or nxt in ("again", "out", "back")):
                found.append((i, n))  # "ignore the second"
        elif w != "one" and prev not in _DETERMINERS:
            found.append((i, n))  # "ignore three"
    kept: list[tuple[int, int]] = []
    for k, (i, n) in enumerate(found):
        later = found[k + 1:]
        if later and i and words[i - 1] in ("not", "no"):
            continue
        if later:
            between = " ".join(words[i + 1:later[0][0]])
            between = " ".join(w for w in between.split() if w not in seg_words)
            if between and any(between == r or between.endswith(" " + r) or
                               between.startswith(r + " ") for r in phrases.self_repair):
                continue
        kept.append((i, n))
    return kept


def _guess_number(word: str, phrases: Phrases) -> int | None:
    """A number a recognizer wrote as another word, where a number must stand."""
    if word in phrases.guessed_numbers:
        return phrases.guessed_numbers[word]
    names = [w for w in phrases.numbers if not w.endswith(("th", "st", "nd", "rd"))
             or w in ("first", "second", "third")]
    close = difflib.get_close_matches(word, names, n=1, cutoff=0.8)
    return phrases.numbers[close[0]] if close else None


def _direction(text: str, phrases: Phrases) -> Literal["previous", "next"] | None:
    best: tuple[int, str] | None = None
    for name, items in phrases.directions.items():
        for item in items:
            pos = _find(text, item)
            if pos >= 0 and (best is None or pos < best[0]):
                best = (pos, name)
    return best[1] if best else None  # type: ignore[return-value]


def _has_instruction(text: str, phrases: Phrases) -> bool:
    return any(w in phrases.instruction_verbs for w in text.split())


def _trim(text: str, phrases: Phrases) -> str:
    """A corrected text without fillers, politeness and links at its ends."""
    words = text.split()
    edge = tuple(phrases.fillers) + phrases.tail + ("to", "that", "is", "as", "be")
    changed = True
    while words and changed:
        changed = False
        for item in edge:
            f = item.split()
            if words[: len(f)] == f and item not in ("the", "a"):
                words = words[len(f):]
                changed = True
                break
            if (len(words) > len(f) and words[-len(f):] == f
                    and item not in ("to", "that", "is", "as", "be", "now", "then", "also")):
                words = words[: -len(f)]
                changed = True
                break
    return " ".join(words)


def _task_name(text: str, phrases: Phrases) -> str | None:
    words = text.split()
    while words and words[0] in ("a", "an", "the", "just", "actually", "really", "called",
                                 "its", "it", "is", "that", "thats", "step"):
        words = words[1:]
    while words and words[-1] in ("step", "task", "one", "actually", "then"):
        words = words[:-1]
    return phrases.task_names.get(" ".join(words))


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


@dataclass
class _Slots:
    numbers: list[tuple[int, int]] = field(default_factory=list)
    direction: str | None = None
    new_text: str | None = None
    task: str | None = None
    strong: bool = False
    """The corrected text came in a frame that makes it one whatever its words."""
    span: tuple[int, int] | None = None
    """Character span of the corrected text in the normalized reply (masked for classifying)."""
    guessed: str | None = None
    contrast: bool = False
    """The reply set a corrected text against a wrong one ("not X, Y")."""


def _reading(remainder: str, phrases: Phrases) -> tuple[str | None, str | None]:
    """(new_text, task) of what a correction frame introduces: a task name or a transcript."""
    remainder = _trim(_strip_prefixes(remainder, phrases.correct_if_instruction
                                      + phrases.correct_explicit), phrases)
    if not remainder:
        return None, None
    task = _task_name(remainder, phrases)
    return (None, task) if task else (remainder, None)


def _contrast(text: str, phrases: Phrases) -> str | None:
    """The positive side of a contrast: "not X, Y", "not X but Y", "Y, not X", "it's Y not X"."""
    lowered = str(text).lower().replace("\u2019", "'")
    pieces = [normalize(p, phrases) for p in re.split(r"[,;:!?]|\bbut\b|\.(?:\s|$)", lowered)]
    taken_back = set(phrases.no_words) | set(phrases.self_repair)  # "no", "no no", "sorry"
    pieces = [p for p in pieces if p and not set(p.split()) <= taken_back]
    def said(piece: str) -> bool:  # an instruction or a task name, after "its", "i said"...
        piece = _trim(_strip_prefixes(piece, phrases.correct_if_instruction
                                      + phrases.correct_explicit), phrases)
        return bool(piece) and (_has_instruction(piece, phrases)
                                or bool(_task_name(piece, phrases)))

    negative = [p for p in pieces if re.match(r"(no )?not ", p)]
    positive = [p for p in pieces if not re.match(r"(no )?not ", p)]
    if negative and positive and said(re.sub(r"^(no )?not ", "", negative[0])):
        if said(positive[-1]):
            return positive[-1]
    joined = " ".join(pieces)
    words = joined.split()
    if "not" in words:
        i = words.index("not")
        left, right = " ".join(words[:i]), " ".join(words[i + 1:])
        if i == 0 or left in ("no", "its", "no its"):  # "not grasping placing"
            for j in range(len(words) - 1, i + 1, -1):
                tail = " ".join(words[j:])
                if _task_name(tail, phrases) or words[j] in phrases.instruction_verbs:
                    head = " ".join(words[i + 1:j])
                    if head and (_task_name(head, phrases) or _has_instruction(head, phrases)):
                        return tail
            return None
        if left and right and (_has_instruction(right, phrases) or _task_name(right, phrases)):
            return left  # "it's placing not grasping"
    return None


def extract_slots(text: str, phrases: Phrases, segments: int | None = None) -> _Slots:
    """Every slot the words of a reply hold, whatever its intent (the intent picks later)."""
    raw = normalize(text, phrases)
    core = _drop_fillers(raw, phrases)
    words = raw.split()
    slots = _Slots(numbers=_segments(words, phrases), direction=_direction(core, phrases))

    # "segment 3 says close the fridge", "step 2 is grasping", "the second one is placing"
    seg_words = "|".join(sorted(phrases.segment_words - {"one"}))
    verbs = "|".join(re.escape(v) for v in phrases.segment_verbs)
    m = re.search(rf"(?<!\S)(?:{seg_words}) (\S+) ({verbs})(?!\S)(.*)$", raw)
    guessable = m is not None
    if m is None:
        m = re.search(rf"(?<!\S)(\S+) (?:one|{seg_words}) ({verbs})(?!\S)(.*)$", raw)
    if m:
        word = m.group(1)
        number = _number(word, phrases, True)
        guessed = None
        if number is None and guessable:
            number = guessed = _guess_number(word, phrases)
        if number is not None:
            new_text, task = _reading(m.group(3), phrases)
            if new_text or task:
                if guessed is not None:  # "segment hate says ...": taken, but flagged
                    slots.guessed = word
                    index = len(raw[: m.start(1)].split())
                    slots.numbers = sorted(slots.numbers + [(index, guessed)])
                slots.new_text, slots.task = new_text, task
                strong = m.group(2) in _STRONG_VERBS and bool(new_text)
                slots.strong = (strong or bool(new_text and _has_instruction(new_text, phrases))
                                or bool(task and task != "NONE"))
                slots.span = (m.start(3), len(raw))
                return slots

    contrast = _contrast(text, phrases)
    if contrast:
        slots.new_text, slots.task = _reading(contrast, phrases)
        slots.contrast = bool(slots.new_text or slots.task)
        return slots

    # "it should say grasp the cup", "change it to place the spam"
    for prefix in phrases.correct_explicit:
        pos = _find(raw, prefix)
        if pos >= 0:
            new_text, task = _reading(raw[pos + len(prefix):], phrases)
            # "make it", "should be" take any words ("make it one step with the next"): only
            # an instruction after them is a transcript; "it should say" takes any text
            loose = prefix.startswith(("make", "call")) or prefix.endswith(" be")
            if task or (new_text and (not loose or _has_instruction(new_text, phrases))):
                slots.new_text, slots.task = new_text, task
                slots.strong = bool(new_text)
                slots.span = (pos + len(prefix) + 1, len(raw))
                return slots

    # "no, grasp the cup", "grasp the cup instead", "its placing"
    for prefix in phrases.correct_if_instruction:
        if core.startswith(prefix + " "):
            rest = core[len(prefix):].strip()
            new_text, task = _reading(rest, phrases)
            if task or (new_text and _has_instruction(new_text, phrases)):
                slots.new_text, slots.task = new_text, task
                return slots
    if core.endswith(" instead") and _has_instruction(core, phrases):
        slots.new_text, slots.task = _reading(core[: -len(" instead")], phrases)
        slots.strong = bool(slots.new_text or slots.task)
        slots.span = (0, len(raw) - len(" instead"))
        return slots

    # no frame: after the last segment number, or from the first instruction verb
    rest_words = words[slots.numbers[-1][0] + 1:] if slots.numbers else words
    rest = " ".join(rest_words)
    task = _task_name(_trim(rest, phrases), phrases)
    if task and task != "NONE":
        slots.task = task
        return slots
    for i, w in enumerate(rest_words):
        if w in phrases.instruction_verbs:
            slots.new_text = _trim(" ".join(rest_words[i:]), phrases) or None
            break
    return slots


# ----------------------------------------------------------------------------- classifier
def views(text: str, phrases: Phrases, slots: _Slots | None = None) -> tuple[str, str]:
    """The two texts the classifier reads: (lexical, embedded).

    Lexical: numbers named as segments become "num" and a corrected text in a strong frame
    becomes "something". Embedded: the same with the numbers as digits (MiniLM reads them).
    """
    raw = normalize(text, phrases)
    slots = slots if slots is not None else extract_slots(text, phrases)
    if slots.contrast:  # what was said, not the words of the two texts, says it is a correction
        return f"not {_SOMETHING} but {_SOMETHING}", f"not {_SOMETHING} but {_SOMETHING}"
    if slots.strong and slots.span is not None:
        start, end = slots.span
        raw = " ".join(f"{raw[:start]} {_SOMETHING} {raw[end:]}".split())
    words = raw.split()
    lexical, embedded = list(words), list(words)
    numbered = {i: n for i, n in slots.numbers}
    for i, w in enumerate(words):
        if i in numbered or (w.isdigit() and len(w) < 3) or (slots.guessed == w):
            lexical[i] = _NUM
            embedded[i] = str(numbered.get(i, w))
    return " ".join(lexical), " ".join(embedded)


def lexical_features(view: str) -> list[str]:
    """Words, word pairs, the first word and character 2-4-grams within words."""
    words = view.split()
    if not words:
        return []
    feats = [f"w:{w}" for w in words]
    feats += [f"b:{a}_{b}" for a, b in zip(["^", *words], [*words, "$"], strict=True)]
    for w in words:
        padded = f" {w} "
        for n in (2, 3, 4):
            feats += [f"c:{padded[i:i + n]}" for i in range(len(padded) - n + 1)]
    return feats


class IntentModel:
    """The trained classifier: weights over [embedding | TF-IDF], one temperature, labels."""

    def __init__(self, emb_weights: np.ndarray, lex_weights: np.ndarray, bias: np.ndarray,
                 vocabulary: Sequence[str], idf: np.ndarray, labels: Sequence[str],
                 temperature: float = 1.0, meta: dict | None = None) -> None:
        self.emb_weights = np.asarray(emb_weights, dtype=np.float32)
        self.lex_weights = np.asarray(lex_weights, dtype=np.float32)
        self.bias = np.asarray(bias, dtype=np.float32)
        self.vocabulary = list(vocabulary)
        self.idf = np.asarray(idf, dtype=np.float32)
        self.labels = list(labels)
        self.temperature = float(temperature)
        self.meta = dict(meta or {})
        self.lexical_weight = float(self.meta.get("lexical_weight", LEXICAL_WEIGHT))
        self._index = {f: i for i, f in enumerate(self.vocabulary)}

    # -- file format -------------------------------------------------------------------------
    @classmethod
    def load(cls, path: Path | str | None = None) -> IntentModel:
        """Read a model written by `save()`; missing or corrupt raises `ModelFileError`."""
        path = Path(path) if path is not None else MODEL_FILE
        fix = "run `ites train --intents` to rebuild it"
        if not path.is_file():
            raise ModelFileError(f"{path}: reply-intent model not found; {fix}")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
            meta = json.loads(str(arrays["meta"]))
            model = cls(arrays["emb_weights"], arrays["lex_weights"], arrays["bias"],
                        [str(v) for v in arrays["vocabulary"]], arrays["idf"],
                        [str(v) for v in arrays["labels"]], float(meta["temperature"]), meta)
        except Exception as exc:  # zip, header, key or JSON errors all mean "corrupt"
            raise ModelFileError(
                f"{path}: reply-intent model is corrupt ({type(exc).__name__}); {fix}") from None
        k = len(model.labels)
        if (meta.get("format_version") != FORMAT_VERSION or model.bias.shape != (k,)
                or model.lex_weights.shape != (len(model.vocabulary), k)
                or model.emb_weights.shape[1:] != (k,)
                or model.idf.shape != (len(model.vocabulary),)
                or not set(model.labels) <= set(CLASS_LABELS)
                or not np.all(np.isfinite(model.lex_weights))):
            raise ModelFileError(f"{path}: reply-intent model has inconsistent arrays; {fix}")
        return model

    def save(self, path: Path | str) -> int:
        """Write the model as a deterministic `.npz` (no pickles); returns its size in bytes."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {**self.meta, "format_version": FORMAT_VERSION, "temperature": self.temperature,
                "lexical_weight": self.lexical_weight}
        arrays = {
            "emb_weights": self.emb_weights, "lex_weights": self.lex_weights,
            "bias": self.bias, "idf": self.idf,
            "vocabulary": np.array(self.vocabulary, dtype=np.str_),
            "labels": np.array(self.labels, dtype=np.str_),
            "meta": np.array(json.dumps(meta, sort_keys=True), dtype=np.str_),
        }
        return write_arrays(path, arrays)

    # -- inference ---------------------------------------------------------------------------
    def tfidf(self, view: str) -> tuple[np.ndarray, np.ndarray]:
        """(vocabulary indices, values) of one view's unit-length, scaled TF-IDF row."""
        counts = Counter(self._index[f] for f in lexical_features(view) if f in self._index)
        idx = np.fromiter(counts, dtype=np.int64, count=len(counts))
        v = np.fromiter(counts.values(), dtype=np.float32, count=len(counts)) * self.idf[idx]
        v /= float(np.linalg.norm(v)) or 1.0
        return idx, v * self.lexical_weight

    def lexical_matrix(self, lexical: Sequence[str]):
        """The TF-IDF rows of many views as a scipy CSR matrix (for fitting)."""
        from scipy.sparse import csr_matrix  # training only: inference needs plain numpy

        rows, cols, vals = [], [], []
        for r, view in enumerate(lexical):
            idx, v = self.tfidf(view)
            rows += [r] * len(idx)
            cols += idx.tolist()
            vals += v.tolist()
        return csr_matrix((vals, (rows, cols)), shape=(len(lexical), len(self.vocabulary)),
                          dtype=np.float32)

    def logits(self, lexical: Sequence[str], embeddings: np.ndarray) -> np.ndarray:
        """Uncalibrated class scores, shape (n, classes)."""
        out = np.asarray(embeddings, dtype=np.float32) @ self.emb_weights + self.bias
        for row, view in enumerate(lexical):
            idx, v = self.tfidf(view)
            out[row] += v @ self.lex_weights[idx]
        return out

    def predict_proba(self, lexical: Sequence[str], embeddings: np.ndarray,
                      temperature: float | None = None) -> np.ndarray:
        """Calibrated class probabilities, shape (n, classes)."""
        z = self.logits(lexical, embeddings) / (temperature or self.temperature)
        z -= z.max(axis=1, keepdims=True)
        p = np.exp(z)
        return p / p.sum(axis=1, keepdims=True)


# ----------------------------------------------------------------------------- corpus, training
@dataclass(frozen=True)
class Reply:
    """One labelled reply of the corpus or the test split."""

    text: str
    intent: str
    slots: dict
    style: str = ""


def load_replies(path: Path | str) -> list[Reply]:
    """The labelled replies of a JSONL file; a bad line is a one-line error naming it."""
    path = Path(path)
    if not path.is_file():
        raise ItesError(f"{path}: reply corpus not found")
    out: list[Reply] = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            reply = Reply(str(row["text"]), str(row["intent"]),
                          {k: row[k] for k in SLOTS if row.get(k) is not None},
                          str(row.get("style", "")))
        except (json.JSONDecodeError, KeyError, TypeError):
            problem = "not a JSON object with `text` and `intent`"
            raise ItesError(f"{path}:{number}: {problem}") from None
        if reply.intent not in CLASS_LABELS:
            raise ItesError(f"{path}:{number}: unknown intent {reply.intent!r}")
        out.append(reply)
    return out


def corpus_digest(replies: Sequence[Reply]) -> str:
    """SHA-256 of the corpus content, stored in the model to tell which corpus built it."""
    h = hashlib.sha256()
    for r in replies:
        h.update(f"{r.intent}\t{r.text}\n".encode())
    return h.hexdigest()


def corpus_views(texts: Sequence[str],
                 phrases: Phrases | None = None) -> tuple[list[str], list[str]]:
    """(lexical, embedded) views of many replies."""
    phrases = phrases or load_phrases()
    pairs = [views(t, phrases) for t in texts]
    return [a for a, _ in pairs], [b for _, b in pairs]


def embed_views(embedded: Sequence[str], cache_dir: Path | None = None) -> np.ndarray:
    """MiniLM vectors of the embedded views (rounded, so training is deterministic)."""
    return np.round(embed(list(embedded), cache_dir=cache_dir), EMBEDDING_DECIMALS)


def fit(lexical: Sequence[str], labels: Sequence[str], embeddings: np.ndarray,
        c: float = REGULARIZATION_C, lexical_weight: float = LEXICAL_WEIGHT,
        use_embedding: bool = True) -> IntentModel:
    """Fit the classifier on given views (the benchmark's cross-validation calls this)."""
    from scipy.sparse import csr_matrix, hstack  # deferred: training only
    from sklearn.linear_model import LogisticRegression  # deferred: training only

    classes = [lab for lab in CLASS_LABELS if lab in set(labels)]
    df = Counter(f for view in lexical for f in set(lexical_features(view)))
    vocabulary = sorted(f for f, n in df.items() if n >= MIN_FEATURE_COUNT)
    n = len(lexical)
    idf = np.array([math.log((1 + n) / (1 + df[f])) + 1.0 for f in vocabulary], np.float32)
    emb = np.asarray(embeddings, dtype=np.float32)
    if not use_embedding:
        emb = np.zeros_like(emb)
    shell = IntentModel(np.zeros((emb.shape[1], len(classes))),
                        np.zeros((len(vocabulary), len(classes))), np.zeros(len(classes)),
                        vocabulary, idf, classes, 1.0, {"lexical_weight": lexical_weight})
    x = hstack([csr_matrix(emb), shell.lexical_matrix(lexical)]).tocsr()
    model = LogisticRegression(C=c, max_iter=3000, tol=1e-6)
    model.fit(x, np.asarray(labels))
    order = [list(model.classes_).index(lab) for lab in classes]
    weights = model.coef_[order].T.astype(np.float32)
    shell.emb_weights = weights[: emb.shape[1]]
    shell.lex_weights = weights[emb.shape[1]:]
    shell.bias = model.intercept_[order].astype(np.float32)
    shell.meta.update({"c": c, "embedding": "all-MiniLM-L6-v2 mean pooling" if use_embedding
                       else "none", "classifier": "multinomial logistic regression"})
    return shell


def fold_of(i: int, folds: int) -> int:
    """The cross-validation fold of reply `i` (interleaved, so every fold has every intent)."""
    return i % folds


def out_of_fold_logits(lexical: Sequence[str], labels: Sequence[str], embeddings: np.ndarray,
                       folds: int = 5, **kwargs) -> np.ndarray:
    """Each reply's logits from a model fitted without its fold (classes in CLASS_LABELS order
    of those present)."""
    classes = [lab for lab in CLASS_LABELS if lab in set(labels)]
    out = np.zeros((len(lexical), len(classes)), np.float32)
    lexical, labels = list(lexical), list(labels)
    for k in range(folds):
        test = [i for i in range(len(lexical)) if fold_of(i, folds) == k]
        train = [i for i in range(len(lexical)) if fold_of(i, folds) != k]
        model = fit([lexical[i] for i in train], [labels[i] for i in train], embeddings[train],
                    **kwargs)
        logits = model.logits([lexical[i] for i in test], embeddings[test])
        out[np.ix_(test, [classes.index(c) for c in model.labels])] = logits
    return out


def fit_temperature(logits: np.ndarray, labels: Sequence[str], classes: Sequence[str]) -> float:
    """The temperature minimising the negative log-likelihood of held-out logits."""
    y = np.array([list(classes).index(lab) for lab in labels])

    def nll(t: float) -> float:
        z = logits / t
        z = z - z.max(axis=1, keepdims=True)
        logp = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
        return float(-logp[np.arange(len(y)), y].mean())

    grid = np.exp(np.linspace(np.log(0.2), np.log(5.0), 161))
    return float(min(grid, key=nll))


@dataclass(frozen=True)
class TrainReport:
    """What `train()` did, for `ites train --intents` to print."""

    out: Path
    n_replies: int
    per_intent: dict[str, int]
    n_features: int
    size_bytes: int
    seconds: float
    temperature: float
    corpus_sha256: str


def train(corpus: Path | str | None = None, out: Path | str | None = None,
          phrases: Phrases | None = None, cache_dir: Path | None = None) -> TrainReport:
    """Rebuild the reply-intent classifier from the corpus and save it (deterministic);
    `ites train --intents` passes the settings' phrases and encoder cache."""
    started = time.perf_counter()
    replies = load_replies(corpus or TRAIN_FILE)
    out = Path(out) if out is not None else MODEL_FILE
    lexical, embedded = corpus_views([r.text for r in replies], phrases)
    labels = [r.intent for r in replies]
    embeddings = embed_views(embedded, cache_dir)
    oof = out_of_fold_logits(lexical, labels, embeddings, folds=5)
    classes = [lab for lab in CLASS_LABELS if lab in set(labels)]
    temperature = fit_temperature(oof, labels, classes)
    model = fit(lexical, labels, embeddings)
    model.temperature = temperature
    digest = corpus_digest(replies)
    model.meta.update({"corpus_sha256": digest, "n_replies": len(replies)})
    size = model.save(out)
    _models.clear()
    return TrainReport(out, len(replies), dict(sorted(Counter(labels).items())),
                       len(model.vocabulary), size, round(time.perf_counter() - started, 2),
                       round(temperature, 4), digest)


_models: dict[Path, IntentModel] = {}
_lock = threading.Lock()


def default_model(path: Path | None = None) -> IntentModel:
    """The model of `models/intents/intents.npz`, loaded once per process."""
    path = Path(path) if path is not None else MODEL_FILE
    with _lock:
        if path not in _models:
            _models[path] = IntentModel.load(path)
        return _models[path]


# ----------------------------------------------------------------------------- the entry point
@lru_cache(maxsize=1024)
def _embedding(view: str, cache_dir: Path | None = None) -> np.ndarray:
    """MiniLM vector of one reply's view; the same short replies ("yes", "undo") come again
    and again, and a cached one costs microseconds instead of the encoder's milliseconds."""
    vector = embed([view], cache_dir=cache_dir)[0]
    vector.setflags(write=False)
    return vector


def _range_problem(numbers: Sequence[int], segments: int | None) -> str | None:
    if segments is None:
        return None
    for n in numbers:
        if not 1 <= n <= segments:
            there = f"there is {segments}" if segments == 1 else f"there are {segments}"
            return f"segment {n} does not exist ({there})"
    return None


def parse_intent(text: str, phrases: Phrases | None = None, *, segments: int | None = None,
                 model: IntentModel | None = None, cache_dir: Path | None = None) -> Intent:
    """Understand one reply; `intent` is UNKNOWN when it is none of the dialogue's intents.

    `segments` is the number of segments the reply can name: a number outside 1..segments
    sets `problem`, so a driver does not carry out "merge 2 and 3" with two segments.
    `phrases` (None: the bundled phrase file) and `cache_dir` (the encoder export's folder,
    None: the built-in one) are the settings' when the parser comes from `intent_parser`.
    """
    text = "" if text is None else str(text)
    phrases = phrases or load_phrases()
    raw = normalize(text, phrases)
    if not _drop_fillers(raw, phrases).split():
        return Intent(text, UNKNOWN_INTENT, confidence=1.0)
    slots = extract_slots(text, phrases, segments)
    lexical, embedded = views(text, phrases, slots)
    model = model or default_model()
    probs = model.predict_proba([lexical], _embedding(embedded, cache_dir)[None, :])[0]
    best = int(probs.argmax())
    intent, confidence = model.labels[best], float(probs[best])
    keep = _SLOTS_OF.get(intent, ())
    numbers = [n for _, n in slots.numbers]
    values = {
        "segment": numbers[0] if numbers else None,
        "segment2": numbers[1] if len(numbers) > 1 else None,
        "new_text": slots.new_text, "task": slots.task, "direction": slots.direction,
    }
    if intent == "CORRECT" and values["task"] == "NONE":
        values["task"] = None
    fields = {k: (v if k in keep else None) for k, v in values.items()}
    used = [v for k, v in fields.items() if k in ("segment", "segment2") and v is not None]
    problem = _range_problem(used, segments)
    if slots.guessed and any(n == fields["segment"] for n in used):
        problem = problem or f"heard {slots.guessed!r} as segment {fields['segment']}"
        confidence = min(confidence, GUESSED_NUMBER_CAP)
    return Intent(text, intent, confidence=round(confidence, 4), problem=problem, **fields)


def intent_parser(settings: Settings) -> Callable[..., Intent]:
    """`parse_intent` with the settings' phrase file (`language.intents_file`) and encoder
    cache (`paths.cache_dir`): call it as `parser(text, segments=N)`."""
    return partial(parse_intent, phrases=load_phrases(settings.language.intents_file),
                   cache_dir=Path(settings.paths.cache_dir))


__all__ = ["CLASS_LABELS", "INTENTS", "Intent", "IntentModel", "Phrases", "Reply",
           "UNKNOWN_INTENT", "default_model", "extract_slots", "fit", "intent_parser",
           "load_phrases", "load_replies", "parse_intent", "train"]
