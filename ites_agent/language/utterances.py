"""Plain-text tests on a transcript: does it hold words, name something, end its sentence.

Why a module: the review proposals, the scene's object and the re-hearing all ask these
questions of a transcript, and they must agree on the answer (one definition of "has words").
"""

from __future__ import annotations

import re

_SENTENCE_END = re.compile(r"[.!?]\s*$")
_SENTENCE_BREAK = re.compile(r"(?<=[.!?])\s+")


def has_words(text: str | None) -> bool:
    """Whether the text holds a letter (a recognizer's "..." or "" is no instruction)."""
    return bool(text and re.search(r"[A-Za-z]", text))


def mentions(text: str | None, words: list[str]) -> bool:
    """Whether the text holds one of `words` as a whole word, in any case."""
    low = (text or "").lower()
    return any(re.search(rf"\b{re.escape(w.lower())}\b", low) for w in words)


def sentences(text: str | None) -> list[str]:
    """The sentences of a transcript that hold words, split after `.`, `!` or `?`."""
    return [s for s in _SENTENCE_BREAK.split((text or "").strip()) if has_words(s)]


def continues(text: str | None, following: str | None) -> bool:
    """Whether `following` completes the unfinished sentence `text`.

    A transcript without a final stop whose successor starts in lower case is one sentence
    spoken across two pauses ("Grasp" | "the juice.").
    """
    if not has_words(text) or not has_words(following):
        return False
    return not _SENTENCE_END.search(text.strip()) and following.strip()[:1].islower()
