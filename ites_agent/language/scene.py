"""The scene's object: the one thing a demonstration's transcripts name most often.

Why: a demonstrator names the object in most steps and a recognizer gets it right in some, so
the name heard most often is a hint worth giving the recognizer for the clips that missed it.
"""

from __future__ import annotations

from collections import Counter

from ites_agent.language.objects import extract_object
from ites_agent.language.utterances import has_words, mentions

#: How many transcripts must name an object for it to be the scene's: once may be a slip.
SCENE_OBJECT_MIN_NAMED = 2


def scene_objects(texts: list[str | None]) -> list[str]:
    """The object the transcripts name most often, when at least two name it (else empty).

    Why two: a demonstrator names the object in most steps, while a recognizer's slip names a
    different word each time ("Bring the stem", "Pick up this time" for "the spam"); a hint
    from a single hearing would be heard again in every clip and give every step a wrong
    object, where no object leaves the question open for the review.
    """
    counts: Counter[str] = Counter()
    for text in texts:
        if has_words(text):
            name, _ = extract_object(text)
            if name:
                counts[name.lower()] += 1
    if not counts:
        return []
    name, n = counts.most_common(1)[0]
    return [name] if n >= SCENE_OBJECT_MIN_NAMED else []


def worth_hearing_again(text: str | None, hints: list[str]) -> bool:
    """Whether a clip's pass-1 transcript might come out better with the object as a hint.

    Not when it already names the object, nor when it moves the demonstrator's hand and names
    nothing else ("move your hand here", the approach and the retreat): there is no object in
    such a clip for the hint to restore, and hearing it again costs a whisper pass.
    """
    if mentions(text, hints):
        return False
    return not (mentions(text, ["hand", "hands"]) and extract_object(text or "")[0] is None)
