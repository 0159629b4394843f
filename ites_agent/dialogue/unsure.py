"""Which words the review asks about ("Segment 1: did you say "Rasp"?"), and reading the answer.

Why not every underlined word: whisper's word probability alone does not tell a wrong word
from a right one. On the three real demonstrations (../shared/data/demos, heard in context
as stage 1 hears them; WER 0.014) 8 of 71 words fall under `LOW_WORD_PROBABILITY` (0.5,
the table's underline), and 7 of them are right: "here." 0.15, "spam." 0.19, "hand" 0.21,
"the" 0.43 and the verbs after a long pause ("Grasp" 0.43 and 0.46, "Move" 0.47). The one
wrong word is "Rasp" (0.49, said "Grasp", shelf.webm), above all of those, so no threshold
on the probability asks about it and not about them. What does tell them apart is the domain:
- a word that cannot change the task or its target (an article, a pronoun, "here", a filler:
  `NOT_ASKED`) is never asked about;
- a task verb of the catalogue ("grasp", "move", "release") is what the demonstrator is
  expected to say at the start of a step, and whisper is unsure of the first word after a
  silence: it is asked about only below `VERB_ASK_BELOW`;
- a word heard confidently (`context.HINT_MIN_PROBABILITY`) in another segment of the same
  recording ("spam." 1.00 in segment 3) is the scene's word, not a slip.
What is left on the demonstrations is "Rasp" alone: one question in 21 segments, about the
one wrong word. Then at most one question per segment (its least sure word) and at most
`MAX_WORD_QUESTIONS` per session (the least sure first): a recording with more unsure words
than that is better heard again or edited, and the table still underlines them all.

Answers ("door", "no, door", "I said door", "door, not drawer") are read by the reply parser
first (the dialogue's intents); what is left of a reply after its yes/no and correction frames
(the reply parser's own phrase file, `prompts/intents.toml`) is the word that was said.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ites_agent.language.intents import Phrases, clean_words, load_phrases
from ites_agent.language.objects import PRONOUNS
from ites_agent.session import Session
from ites_agent.speech.context import HINT_MIN_PROBABILITY, heard_words, unsure_words
from ites_agent.speech.vocabulary import normalize
from ites_agent.taskmodel import TASKS

#: A task verb of the catalogue is asked about only below this probability. The right verbs
#: whisper was unsure of on the real demonstrations lie at 0.43-0.50 (the first word after a
#: pause); 0.3 leaves a margin under the lowest of them (0.43), and a verb heard below it is
#: asked about like any other word (a task verb misheard as another one changes the task).
VERB_ASK_BELOW = 0.3
#: At most this many word questions in one session (the least sure words first).
MAX_WORD_QUESTIONS = 3
#: The most words an answer may have to be read as the word said instead ("red door"); a
#: longer one is a whole new transcript ("no, it says open the door").
MAX_ANSWER_WORDS = 2

NOT_ASKED = frozenset({
    "a", "an", "the", "this", "that", "these", "those", "my", "your", "its", "his", "her",
    "our", "their", "i", "you", "we", "me", "us", "he", "she", "they", "here", "there",
    "now", "then", "to", "of", "on", "in", "at", "into", "onto", "with", "and", "or", "up",
    "down", "over", "off", "so", "okay", "ok", "please", "just", "time", "again", "is", "are",
    "be", "will", "do", "let", "go", "s", "ll",
}) | PRONOUNS
"""Words whose change changes neither the task nor its target (with the pronouns of the
object extractor and the fillers of the reply phrases, `not_asked`)."""


@dataclass(frozen=True)
class UnsureWord:
    """One word a segment's transcript was heard with, low enough to ask about."""

    segment: int
    word: str
    """As it stands in the transcript ("Rasp", "stem.")."""
    probability: float

    @property
    def bare(self) -> str:
        """The word without its punctuation, as the question names it ("stem")."""
        return bare(self.word)

    @property
    def token(self) -> str:
        """What an answered question is remembered by: the segment and the word (it is only
        asked while the transcript is the one heard, so no transcript is needed here)."""
        return f"word:{self.segment}:{self.bare.lower()}"


def bare(word: str) -> str:
    """A transcript word without the punctuation around it ("juice." -> "juice")."""
    return word.strip().strip(".,!?;:\"'")


def _key(word: str) -> str:
    return bare(word).lower()


def task_verbs() -> frozenset[str]:
    """The first words of the catalogue's task phrases ("grasp", "pick", "open", ...)."""
    return frozenset(phrase.split()[0] for spec in TASKS.values() for phrase in spec.words)


def not_asked(phrases: Phrases | None = None) -> frozenset[str]:
    """`NOT_ASKED` and the reply phrases' one-word fillers ("um", "basically"); `phrases`
    the configured phrase file's (None: the bundled phrase file)."""
    phrases = phrases or load_phrases()
    return NOT_ASKED | {f for f in phrases.fillers if " " not in f}


def _heard(session: Session) -> dict[int, list[dict]]:
    """The words of the segments heard in context. Why not those heard clip by clip (stage
    1's fallback): alone, whisper gives right words probabilities of 0.0-0.3, so every
    session would spend its questions on words the demonstrator said."""
    return heard_words(session.state.extra, how="context")


def candidates(session: Session, phrases: Phrases | None = None) -> list[UnsureWord]:
    """Each segment's least sure word worth a question, over the words as stage 1 heard them
    (whatever the transcripts say now, so the choice never moves when one is corrected)."""
    heard = _heard(session)
    skip = not_asked(phrases)
    verbs = task_verbs()
    confident: dict[str, set[int]] = {}
    for index, words in heard.items():
        for w in words:
            if float(w.get("probability", 0.0)) >= HINT_MIN_PROBABILITY:
                confident.setdefault(_key(w.get("text", "")), set()).add(index)
    out: list[UnsureWord] = []
    for index, words in sorted(heard.items()):
        worth = []
        for w in words:
            key = _key(w.get("text", ""))
            p = float(w.get("probability", 1.0))
            if not w.get("low") or not re.fullmatch(r"[a-z][a-z'-]*", key) or key in skip:
                continue
            if key in verbs and p >= VERB_ASK_BELOW:
                continue
            if confident.get(key, set()) - {index}:
                continue
            worth.append(UnsureWord(index, str(w["text"]).strip(), p))
        if worth:
            out.append(min(worth, key=lambda u: u.probability))
    least_sure = sorted(out, key=lambda u: (u.probability, u.segment))[:MAX_WORD_QUESTIONS]
    return sorted(least_sure, key=lambda u: u.segment)


def to_ask(session: Session, answered: set[str],
           phrases: Phrases | None = None) -> list[UnsureWord]:
    """The word questions still open: a candidate whose segment is kept, whose transcript is
    still the one heard (`context.unsure_words`), and that was not answered yet."""
    extra = session.state.extra
    open_: list[UnsureWord] = []
    for u in candidates(session, phrases):
        seg = next((s for s in session.state.segments if s.index == u.segment), None)
        if seg is None or seg.state != "kept" or u.token in answered:
            continue
        if u.word in unsure_words(extra, seg.index, seg.transcript):
            open_.append(u)
    return open_


def _strip_front(words: list[str], phrases_: tuple[str, ...]) -> list[str]:
    changed = True
    while words and changed:
        changed = False
        for phrase in phrases_:
            p = phrase.split()
            if words[: len(p)] == p:
                words = words[len(p):]
                changed = True
                break
    return words


def answer_word(text: str, asked: str, phrases: Phrases | None = None) -> str | None:
    """The word a reply says was said instead of `asked`, or None when it names none.

    "door", "no, door", "I said door", "it's the door", "door, not drawer", "not drawer but
    door" -> "door"; "drawer" or "yes, drawer" -> "drawer" (a yes); "yes" or "no" alone ->
    None (the reply parser's yes or no); a reply of
    more than `MAX_ANSWER_WORDS` words ("no, it says open the door") -> None (it is a whole
    transcript, for the reply parser's correction).
    """
    phrases = phrases or load_phrases()
    asked_key = _key(asked)
    fillers = {f for f in phrases.fillers if " " not in f} | set(phrases.tail)
    words = [w for w in clean_words(text).split() if w not in fillers]
    said_no = any(w in phrases.no_words or w == "not" for w in words)
    kept: list[str] = []
    i = 0
    while i < len(words):  # "not drawer", "not the drawer": the word taken back is no answer
        if words[i] == "not":
            i += 1
            while i < len(words) and words[i] in ("the", "a", "an"):
                i += 1
            i += 1
            continue
        if words[i] != "but":
            kept.append(words[i])
        i += 1
    had_asked = asked_key in kept
    kept = [w for w in kept if w != asked_key]
    frames = tuple(sorted(set(phrases.yes_words) | set(phrases.no_words) | set(phrases.word_frames)
                          | set(phrases.correct_explicit) | set(phrases.correct_if_instruction),
                          key=lambda p: (-len(p.split()), p)))
    kept = _strip_front(kept, frames + ("the", "a", "an"))
    if not kept:
        return bare(asked) if had_asked and not said_no else None
    if len(kept) > MAX_ANSWER_WORDS or any(w.isdigit() for w in kept):
        return None
    return " ".join(kept)


def replace_word(transcript: str, word: str, new: str) -> str:
    """The transcript with `word` (as it stands there) said as `new`, keeping its punctuation
    and a capital at the start of the sentence: ("Rasp the juice.", "Rasp", "grasp") ->
    "Grasp the juice."."""
    parts = transcript.split()
    target = bare(word)
    for i, part in enumerate(parts):
        if bare(part) == target:
            lead = part[: len(part) - len(part.lstrip(".,!?;:\"'"))]
            trail = part[len(part.rstrip(".,!?;:\"'")):]
            said = new
            if target[:1].isupper():
                said = said[:1].upper() + said[1:]
            parts[i] = lead + said + trail
            return " ".join(parts)
    return transcript


def changed_word(old: str, new: str) -> tuple[str, str] | None:
    """The one word a correction changed, as (word before, word after) in lower case: "Grasp
    the spam." -> "Grasp the spoon." gives ("spam", "spoon"). None when the correction changed
    more than one word, added or dropped words, or a word that says nothing of the scene
    (`NOT_ASKED`) or is a task verb of the catalogue ("bring" -> "place" is a new step, not
    a word misheard throughout the recording)."""
    before, after = normalize(old), normalize(new)
    if len(before) != len(after):
        return None
    pairs = [(a, b) for a, b in zip(before, after) if a != b]
    if len(pairs) != 1:
        return None
    word, said = pairs[0]
    if word in NOT_ASKED or word in task_verbs() or len(word) < 3:
        return None
    return word, said


def segments_saying(session: Session, word: str, besides: int) -> tuple[int, ...]:
    """The kept segments other than `besides` whose transcript has `word` (lower case) as a
    word of its own."""
    return tuple(s.index for s in session.kept_segments()
                 if s.index != besides and word in normalize(s.transcript or ""))


def word_as_it_stands(transcript: str, word: str) -> str | None:
    """`word` (lower case) as the transcript writes it ("Spam.", "spam,"), for `replace_word`."""
    return next((part for part in transcript.split() if bare(part).lower() == word), None)


__all__ = ["MAX_ANSWER_WORDS", "MAX_WORD_QUESTIONS", "NOT_ASKED", "VERB_ASK_BELOW",
           "UnsureWord", "answer_word", "bare", "candidates", "changed_word", "not_asked",
           "replace_word", "segments_saying", "task_verbs", "to_ask", "word_as_it_stands"]
