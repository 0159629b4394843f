"""The teaching vocabulary the recognizers are biased toward, and the guard against its leaks.

Why: on the demonstrators' accented speech plain whisper-base hears "Move your hand here" as
"We'll be your hand here" and "Place the spam" as "Play system"; an `initial_prompt` naming the
task verbs and the scene's objects fixes most of them. But whisper also copies prompt words that
were never said ("Grasp, pick juice" for "Grasp the juice", "Grasp, pick up. Grasp, pick up."
for a short mumble). So the prompt is kept short (the core verbs of a grasp-manipulation-release
demonstration plus up to a few object names), and `guard_words` checks every word of the
prompted pass against the audio: a word must occupy real time (leaked words get zero-length
alignments), lie inside the speech that voice activity found, and not be a loop repeating the
words before it. Dropped words are replaced by what an unprompted pass heard in the same time
span, so a leak becomes the plain recognizer's reading there instead of a hole.

Azure takes the same phrases as a phrase list, which only boosts and cannot insert text, so it
gets the whole catalogue's verbs.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from ites_agent.catalogue import TASKS
from ites_agent.speech.transcript import Word

#: The verbs of a grasp-manipulation-release demonstration, in the order a demonstration says them.
CORE_VERBS: tuple[str, ...] = ("grasp", "pick up", "bring", "move", "place", "release")
#: What the demonstrator says for a hand approach or retreat with no object.
HAND_PHRASE = "move your hand here"
#: Every task's phrases (the catalogue's), then the hand phrase; for phrase lists, which cannot
#: leak.
TASK_PHRASES: tuple[str, ...] = (
    *dict.fromkeys(p for spec in TASKS.values() for p in spec.phrases), HAND_PHRASE,
)
#: The short replies the agent listens for while reviewing (see also prompts/ for the wording).
COMMAND_PHRASES: tuple[str, ...] = (
    "yes",
    "no",
    "okay",
    "correct",
    "right",
    "wrong",
    "ignore",
    "ignore it",
    "keep it",
    "merge",
    "merge them",
    "merge with the previous one",
    "merge with the next one",
    "undo",
    "help",
    "redo",
    "again",
    "stop",
    "that's all",
    "next",
    "repeat",
    "save",
)
#: At most this many scene object names go into whisper's prompt (a long prompt leaks more).
MAX_PROMPT_OBJECTS = 3

_WORD_RE = re.compile(r"[a-z0-9']+")
_ARTICLES = {"the", "a", "an"}
_SENTENCE_END = re.compile(r"[.?!]\s*$")


def normalize(text: str) -> list[str]:
    """Lower-case word tokens without punctuation (for comparisons and word error rate)."""
    return _WORD_RE.findall(text.lower())


def _clean_hints(hints: Iterable[str]) -> list[str]:
    seen: list[str] = []
    for hint in hints:
        tokens = normalize(str(hint))
        while tokens and tokens[0] in _ARTICLES:  # "the tray" -> "tray": the prompt adds its own
            tokens = tokens[1:]
        h = " ".join(tokens)
        if h and h not in seen:
            seen.append(h)
    return seen


def whisper_prompt(hints: Sequence[str] = ()) -> str:
    """The teaching prompt: the hand phrase, then one short instruction per core verb.

    Written as the instructions themselves ("Move your hand here. Grasp the juice. Pick up the
    juice. ...") because whisper's prompt is previous-text context: it biases toward the words
    and the style that follow it. On the real demonstrations this form got every verb right
    where a comma-separated verb list missed four of 21 (`benchmarks/speech.py`), at the price
    of hallucinated tails ("I'll see you in the next video.") that the guard removes. The
    verbs cycle through up to three object names; with none known the verbs stand alone
    ("Grasp. Pick up. ..."): a placeholder such as "the object" was copied into 13 of 21
    transcripts in place of the real object's name.
    """
    objects = _clean_hints(hints)[:MAX_PROMPT_OBJECTS]
    sentences = [HAND_PHRASE.capitalize() + "."]
    for i, verb in enumerate(CORE_VERBS):
        target = f" the {objects[i % len(objects)]}" if objects else ""
        sentences.append(f"{verb.capitalize()}{target}.")
    return " ".join(sentences)


def command_prompt(hints: Sequence[str] = ()) -> str:
    """The prompt for review replies: the short commands (yes/no, ignore, merge, a task name),
    then a correction introducing the teaching verbs ("Segment four says: Move your hand here.
    Grasp. Pick up. ..."), because a correction is an instruction said again.

    No object names (`hints` is ignored): the names come from the transcripts under review,
    and a correction often fixes a misheard object ("segment 2 says grasp the spam" where the
    transcript says "span"); with the session's "span" as a hint whisper heard "span" again.
    On 42 spoken corrections (piper and espeak voices) whisper heard about half right with
    the commands alone, and one example correction added leaked its verb and number into the
    others; with this prompt `benchmarks/dialogue.py --accuracy` counts 30 of 42 corrections
    and 43 of 48 commands understood as said (35 of 42 with the right object names added).
    """
    commands = (
        "Yes. No. Ignore segment two. Merge two and three. Step two is grasping. Undo. That's all."
    )
    return f"{commands} Segment four says: {whisper_prompt(())}"


def phrase_list(hints: Sequence[str] = (), *, purpose: str = "instruction") -> list[str]:
    """Phrases for an engine whose biasing cannot insert words (Azure's phrase list)."""
    base = COMMAND_PHRASES if purpose == "command" else TASK_PHRASES
    return list(dict.fromkeys([*base, *_clean_hints(hints)]))


def prompt_words(prompt: str) -> set[str]:
    """The word tokens of a prompt (for counting leaks)."""
    return set(normalize(prompt))


# ----------------------------------------------------------------------------- the guard

#: A word whose alignment is shorter than this has no audio behind it.
MIN_WORD_S = 0.04
#: Speech intervals are widened by this much before asking whether a word lies inside.
SPEECH_PAD_S = 0.15
#: At least this share of a word's span, or this many seconds of it, must lie inside speech.
MIN_INSIDE = 0.5
MIN_INSIDE_S = 0.08
#: A single word after a finished sentence that is shorter than this is a hallucinated filler.
MAX_TAIL_WORD_S = 0.15
#: Whisper's stock endings, hallucinated after the speech; dropped when they follow a sentence.
TRAILING_FILLERS = frozenset(
    {
        "you",
        "yeah",
        "okay",
        "ok",
        "so",
        "bye",
        "thank you",
        "thanks",
        "thank you very much",
        "thank you for watching",
        "i'm sorry",
        "sorry",
        "i'll see you in the next video",
    }
)


@dataclass
class GuardResult:
    """The words kept, and what was dropped or filled in and why (for logs and benchmarks)."""

    words: list[Word]
    dropped: list[tuple[Word, str]] = field(default_factory=list)
    filled: list[Word] = field(default_factory=list)

    @property
    def text(self) -> str:
        """The kept words as text."""
        return words_text(self.words)


def words_text(words: Sequence[Word]) -> str:
    """Words back to text (whisper's words carry their own leading space and punctuation)."""
    return "".join(w.text if w.text.startswith(" ") else " " + w.text for w in words).strip()


def _inside(word: Word, speech: Sequence[tuple[float, float]]) -> bool:
    """Whether the word overlaps the (padded) speech enough to have been said there.

    Either half its span or `MIN_INSIDE_S` of it: whisper stretches the first word of a clip
    back over the leading silence, so a share alone would drop real first words.
    """
    span = word.end_s - word.start_s
    if span <= 0:
        return False
    inside = 0.0
    for s, e in speech:
        lo, hi = max(word.start_s, s - SPEECH_PAD_S), min(word.end_s, e + SPEECH_PAD_S)
        inside += max(0.0, hi - lo)
    return inside >= MIN_INSIDE_S or inside / span >= MIN_INSIDE


def _loop_starts(tokens: Sequence[str], min_len: int = 2, loop_times: int = 3) -> set[int]:
    """Indices of tokens in a decoding loop.

    A run repeating the run right before it is a repeat (the first occurrence may be real
    speech: "Grasp, pick up. Grasp, pick up." keeps one); a run said `loop_times` times or more
    in a row is whisper looping ("I'm sorry, I'm sorry, I'm sorry"), and all of it goes.
    """
    repeated: set[int] = set()
    n = len(tokens)
    for size in range(1 if n >= loop_times else min_len, n // 2 + 1):
        i = 0
        while i + size <= n:
            times = 1
            while i + (times + 1) * size <= n and (
                tokens[i + times * size : i + (times + 1) * size] == tokens[i : i + size]
            ):
                times += 1
            if times >= loop_times:
                repeated.update(range(i, i + times * size))
                i += times * size
            elif times == 2 and size >= min_len:
                repeated.update(range(i + size, i + 2 * size))
                i += 2 * size
            else:
                i += 1
    return repeated


def suspicious_words(
    words: Sequence[Word], speech: Sequence[tuple[float, float]]
) -> list[tuple[int, str]]:
    """(index, reason) of words with no audio behind them."""
    out: list[tuple[int, str]] = []
    tokens = [" ".join(normalize(w.text)) for w in words]
    loops = _loop_starts(tokens)
    for i, w in enumerate(words):
        if not normalize(w.text):
            continue  # punctuation only: removed by the caller, not a leak
        if w.end_s - w.start_s < MIN_WORD_S:
            out.append((i, "zero-length alignment"))
        elif speech and not _inside(w, speech):
            out.append((i, "outside the speech"))
        elif i in loops:
            out.append((i, "repeats the words before it"))
    # A sentence most of whose words have no audio behind them is hallucinated as a whole:
    # the alignment squeezes it into the last frames and stretches its first word over the
    # end of the real speech ("spam. I'll[0.4 s] see[0] you[0] in[0] the[0] next[0] video.[0]").
    flagged = dict(out)
    start = 0
    for end in range(len(words)):
        if _SENTENCE_END.search(words[end].text) or end == len(words) - 1:
            span = [k for k in range(start, end + 1) if normalize(words[k].text)]
            bad = [k for k in span if k in flagged]
            if len(span) >= 2 and 2 * len(bad) > len(span):
                for k in span:
                    flagged.setdefault(k, "in a hallucinated sentence")
            start = end + 1
    # After a finished sentence, a lone short word ("... spam. Yeah." with a 60 ms "Yeah": a
    # word really said lasts longer) or one of whisper's stock endings ("You", "Thank you.")
    # is its trailing filler; the instruction before it is complete anyway.
    real = [k for k in range(len(words)) if normalize(words[k].text) and k not in flagged]
    ends = [i for i, k in enumerate(real[:-1]) if _SENTENCE_END.search(words[k].text)]
    if ends:
        tail = real[ends[-1] + 1 :]
        text = " ".join(t for k in tail for t in normalize(words[k].text))
        short = len(tail) == 1 and words[tail[0]].end_s - words[tail[0]].start_s < MAX_TAIL_WORD_S
        if short or text in TRAILING_FILLERS:
            for k in tail:
                flagged[k] = "filler after the sentence"
    return sorted(flagged.items())


def needs_fill(result: GuardResult, n_words: int) -> bool:
    """Whether an unprompted pass could restore something the guard dropped.

    Yes when a dropped run has kept words after it (a word inside the utterance was replaced,
    as "pick" for "the"), or when a single last word was dropped (a leaked object name). A tail
    of several dropped words after the last kept one is a hallucinated continuation ("I'm
    sorry, I'm sorry"): nothing was said there, so the second pass would be wasted time.
    """
    if not result.dropped:
        return False
    if not result.words:
        return True
    last_kept = result.words[-1].end_s
    interior = [w for w, _ in result.dropped if w.end_s <= last_kept]
    trailing = len(result.dropped) - len(interior)
    return bool(interior) or trailing == 1


def guard_words(
    prompted: Sequence[Word],
    speech: Sequence[tuple[float, float]],
    unprompted: Sequence[Word] | None = None,
) -> GuardResult:
    """Keep the prompted words the audio supports; fill dropped spans from the unprompted pass.

    A gap left by dropped words (between the kept neighbours' times) takes the unprompted words
    whose middle lies in it, as long as they are themselves supported by the audio.
    """
    prompted = [w for w in prompted if normalize(w.text)]  # stray punctuation: no word at all
    bad = dict(suspicious_words(prompted, speech))
    if not bad:
        return GuardResult(list(prompted))
    kept = [w for i, w in enumerate(prompted) if i not in bad]
    result = GuardResult(kept, dropped=[(prompted[i], r) for i, r in sorted(bad.items())])
    if not unprompted:
        return result
    unprompted = [w for w in unprompted if normalize(w.text)]
    plain_bad = dict(suspicious_words(unprompted, speech))
    plain_ok = [w for i, w in enumerate(unprompted) if i not in plain_bad]
    # Gaps: for each run of dropped words, the time between the kept neighbours.
    gaps: list[tuple[float, float, int]] = []  # (lo, hi, insert position in kept)
    pos = 0
    i = 0
    while i < len(prompted):
        if i in bad:
            j = i
            while j < len(prompted) and j in bad:
                j += 1
            lo = kept[pos - 1].end_s if pos > 0 else float("-inf")
            hi = prompted[j].start_s if j < len(prompted) else float("inf")
            gaps.append((lo, hi, pos))
            i = j
        else:
            pos += 1
            i += 1
    merged = list(kept)
    shift = 0
    for lo, hi, at in gaps:
        fill = [w for w in plain_ok if lo - 1e-3 <= (w.start_s + w.end_s) / 2 <= hi + 1e-3]
        if not fill:
            continue
        merged[at + shift : at + shift] = fill
        shift += len(fill)
        result.filled.extend(fill)
    result.words = merged
    return result
