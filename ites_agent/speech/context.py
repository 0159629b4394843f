"""Instructions heard in context: the whole recording decoded once, each segment given its words.

Why: a clip cut tight around one instruction gives whisper half a second of speech and nothing
around it, and whisper-base then drops or swaps the short object word of an accented speaker
("Grasp.", "Bring the stem.", "Place. Spam." on place.webm), while the same recording decoded
whole hears every instruction ("Grasp the spam. Pick up the spam. ..."): the sentences before
and after are the context a person also uses. So the recording is decoded once, with word
timestamps, and each segment gets the words timed inside its instruction span (the speech that
overlaps its pause, `speech.cutting.span_of`).

Whisper's word times are not exact: a word after a silence often starts where the silence
starts ("Grasp" 2.9-4.8 s for speech at 4.6-5.3 s). A word is therefore placed by the part of it
that has voice activity under it, and a word with no speech under it at all (a hallucination,
or a hint's word written where nothing was said) is no word of any segment (`supported`).

Word probabilities come with the words (whisper's token probabilities, as faster-whisper gives
them): a segment's confidence is their mean, and the words below `LOW_WORD_PROBABILITY` are
listed as low-confidence for the review to mark and ask about.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from ites_agent.speech.transcript import Word
from ites_agent.speech.vocabulary import GuardResult, guard_words, normalize

#: A word heard with a lower probability is marked for the review ("Did you say ...?").
LOW_WORD_PROBABILITY = 0.5
#: A first-pass object name becomes a hint for hearing again only when its words were heard
#: with at least this mean probability: a wrong object fed back as a hint is heard again in
#: every clip.
HINT_MIN_PROBABILITY = 0.6
#: Seconds of voice activity a word needs under it to count as spoken.
MIN_SPEECH_UNDER_WORD_S = 0.04
#: A word outside every span still goes to the nearest span within this many seconds.
NEAREST_SPAN_S = 0.75
#: Speech intervals closer than this are one utterance (the leak guard looks for whisper's
#: loops inside one utterance, `guard_by_utterance`).
UTTERANCE_GAP_S = 1.0


@dataclass
class Heard:
    """What one segment's instruction span holds of the whole recording's transcript."""

    words: list[Word] = field(default_factory=list)

    @property
    def text(self) -> str:
        """The words as one text (whisper's own spacing and punctuation kept)."""
        return " ".join(w.text.strip() for w in self.words).strip()

    @property
    def confidence(self) -> float:
        """Mean word probability (0 with no words)."""
        if not self.words:
            return 0.0
        return float(sum(w.probability for w in self.words) / len(self.words))

    def low_confidence(self, below: float = LOW_WORD_PROBABILITY) -> list[Word]:
        """The words heard with a probability under `below`."""
        return [w for w in self.words if w.probability < below]


def speech_under(word: Word, speech: Sequence[tuple[float, float]]) -> float:
    """Seconds of voice activity inside the word's time."""
    return sum(max(0.0, min(word.end_s, e) - max(word.start_s, s)) for s, e in speech)


def supported(word: Word, speech: Sequence[tuple[float, float]]) -> bool:
    """Whether there is speech under the word (`MIN_SPEECH_UNDER_WORD_S`, or half of a shorter
    word)."""
    duration = word.end_s - word.start_s
    if duration <= 0.0:  # whisper times some words to an instant: inside speech or not
        return any(s <= word.start_s <= e for s, e in speech)
    under = speech_under(word, speech)
    return under > 0.0 and under >= min(MIN_SPEECH_UNDER_WORD_S, 0.5 * duration)


def anchor(word: Word, speech: Sequence[tuple[float, float]]) -> float:
    """The time that places a word: the middle of its voiced part (its middle without any)."""
    parts = [(max(word.start_s, s), min(word.end_s, e)) for s, e in speech
             if min(word.end_s, e) > max(word.start_s, s)]
    if not parts:
        return 0.5 * (word.start_s + word.end_s)
    total = sum(b - a for a, b in parts)
    return sum(0.5 * (a + b) * (b - a) for a, b in parts) / total


def assign_words(
    words: Sequence[Word],
    spans: Sequence[tuple[float, float]],
    speech: Sequence[tuple[float, float]],
) -> tuple[list[Heard], list[Word]]:
    """Each span's words (in time order), and the words that went to no span.

    A word without speech under it goes nowhere; a word whose anchor lies in no span goes to
    the nearest span within `NEAREST_SPAN_S`, else nowhere.
    """
    heard = [Heard() for _ in spans]
    left: list[Word] = []
    for word in words:
        if not word.text.strip() or not supported(word, speech):
            left.append(word)
            continue
        t = anchor(word, speech)
        inside = [i for i, (a, b) in enumerate(spans) if a <= t <= b]
        if inside:
            heard[inside[0]].words.append(word)
            continue
        dist = [(min(abs(t - a), abs(t - b)), i) for i, (a, b) in enumerate(spans)
                if b > a]  # a pause past the end of the audio has an empty span
        if dist and min(dist)[0] <= NEAREST_SPAN_S:
            heard[min(dist)[1]].words.append(word)
        else:
            left.append(word)
    return heard, left


#: How far a live speech stretch may be widened to the recording's own voice activity, either
#: side (`user_speech`): a live start is confirmed late, never by more than this.
WIDEN_LIVE_SPEECH_S = 1.0


def user_speech(
    live: Sequence[tuple[float, float]],
    found: Sequence[tuple[float, float]],
    widen_s: float = WIDEN_LIVE_SPEECH_S,
) -> list[tuple[float, float]]:
    """The user's speech on a finished live recording: each stretch the live voice detector
    heard as the user's (`live`), widened to the recording's own voice activity (`found`, the
    offline detector on the whole recording) that overlaps it, by at most `widen_s` a side.

    Why: live, a start is confirmed only after `start_s` of unbroken speech, so a soft first
    word is cut ("Grasp" 3.16-3.88 s against live speech from 3.87 s on throw.webm: whisper's
    word then had no speech under it and went to no segment, the transcript "the juice.").
    The offline detector tolerates short dips, as silero's hysteresis does. Only stretches that
    overlap a live one are taken: the others are the agent's own voice, which the live gate
    kept out, or noise the live detector refused. Sorted, overlapping results joined."""
    out: list[tuple[float, float]] = []
    for a, b in sorted(live):
        lo, hi = a, b
        for s, e in found:
            if e > a and s < b:  # overlaps the live stretch
                lo, hi = min(lo, max(s, a - widen_s)), max(hi, min(e, b + widen_s))
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def utterances(
    speech: Sequence[tuple[float, float]], gap_s: float = UTTERANCE_GAP_S
) -> list[tuple[float, float]]:
    """The speech intervals joined across pauses shorter than `gap_s`: one per utterance."""
    out: list[tuple[float, float]] = []
    for s, e in sorted(speech):
        if out and s - out[-1][1] < gap_s:
            out[-1] = (out[-1][0], max(out[-1][1], e))
        else:
            out.append((s, e))
    return out


def by_utterance(
    words: Sequence[Word], speech: Sequence[tuple[float, float]]
) -> list[list[Word]]:
    """The words grouped by the utterance nearest their voiced part (in order; one group when
    there is at most one utterance)."""
    spoken = utterances(speech)
    if len(spoken) < 2:
        return [list(words)]
    groups: list[list[Word]] = [[] for _ in spoken]
    for word in words:
        t = anchor(word, speech)
        nearest = min(range(len(spoken)),
                      key=lambda i: max(spoken[i][0] - t, t - spoken[i][1], 0.0))
        groups[nearest].append(word)
    return [g for g in groups if g]


def guard_by_utterance(
    prompted: Sequence[Word],
    speech: Sequence[tuple[float, float]],
    unprompted: Sequence[Word] | None = None,
) -> GuardResult:
    """The leak guard (`vocabulary.guard_words`) on each utterance's words alone.

    Why: the guard drops a run of words that "repeats the words before it", whisper's loop in a
    short clip; but a demonstrator does say "Move the juice." three times in a row, in three
    pauses, and decoded whole those repeats are real. A loop inside one utterance is still
    dropped; a clip holding one utterance is guarded exactly as before.
    """
    groups = by_utterance(prompted, speech)
    plain_groups = by_utterance(unprompted, speech) if unprompted else []
    result = GuardResult([])
    for group in groups:
        lo, hi = group[0].start_s, group[-1].end_s
        plain = [w for g in plain_groups for w in g
                 if lo - UTTERANCE_GAP_S <= 0.5 * (w.start_s + w.end_s) <= hi + UTTERANCE_GAP_S]
        part = guard_words(group, speech, plain if unprompted else None)
        result.words.extend(part.words)
        result.dropped.extend(part.dropped)
        result.filled.extend(part.filled)
    return result


def object_probability(heard: Sequence[Heard], name: str) -> float:
    """Mean probability of the words that spell `name` (0 when it is never heard)."""
    target = normalize(name)
    probs = [w.probability for h in heard for w in h.words if normalize(w.text) == target]
    if not probs:  # a name of several words: its words one by one
        parts = set(target)
        probs = [w.probability for h in heard for w in h.words
                 if normalize(w.text) and set(normalize(w.text)) <= parts]
    return float(sum(probs) / len(probs)) if probs else 0.0


def confident_hints(heard: Sequence[Heard], hints: Sequence[str],
                    min_probability: float = HINT_MIN_PROBABILITY) -> list[str]:
    """The hints whose words the first pass heard confidently enough to feed back."""
    return [h for h in hints if object_probability(heard, h) >= min_probability]


def words_json(heard: Heard, below: float = LOW_WORD_PROBABILITY) -> list[dict]:
    """A segment's words as the session keeps them (for the review to mark the unsure ones)."""
    return [{"text": w.text.strip(), "start": round(w.start_s, 3), "end": round(w.end_s, 3),
             "probability": round(float(w.probability), 4), "low": w.probability < below}
            for w in heard.words]


HEARD_WORDS = "heard_words"
"""Key of the session's `extra` where stage 1 keeps each segment's words: `{str(index):
{"text": the transcript heard, "words": words_json rows, "how": "context" | "clip"}}` (`how`:
heard in the whole recording's decode, or from the segment's clip alone, whose word
probabilities are far lower for right words; absent in sessions written before it)."""


def heard_words(extra: dict, how: str | None = None) -> dict[int, list[dict]]:
    """Every segment's words as stage 1 kept them (index -> `words_json` rows: text, start,
    end, probability, low), whatever the transcripts say now; with `how`, only the segments
    heard that way. The one reader of that format."""
    entries = extra.get(HEARD_WORDS) or {}
    return {int(k): list(v.get("words", [])) for k, v in entries.items()
            if str(k).isdigit() and (how is None or v.get("how") == how)}


def unsure_words(extra: dict, index: int, transcript: str | None) -> list[str]:
    """The low-confidence words of segment `index` as stage 1 kept them in the session's
    `extra["heard_words"]`, or none once the transcript is no longer the one heard (corrected,
    heard again, split, merged): the review marks these and asks about them."""
    entry = (extra.get(HEARD_WORDS) or {}).get(str(index))
    if not entry or not transcript or entry.get("text") != transcript:
        return []
    return [w["text"] for w in entry.get("words", []) if w.get("low")]


__all__ = [
    "HEARD_WORDS", "HINT_MIN_PROBABILITY", "LOW_WORD_PROBABILITY", "MIN_SPEECH_UNDER_WORD_S",
    "NEAREST_SPAN_S", "UTTERANCE_GAP_S", "Heard", "anchor", "assign_words", "by_utterance",
    "confident_hints", "guard_by_utterance", "heard_words", "object_probability",
    "speech_under", "supported", "unsure_words", "utterances", "words_json",
]
