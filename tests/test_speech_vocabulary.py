"""The teaching vocabulary and the leak guard's rules."""

from __future__ import annotations

from ites_agent.speech.recognizers.base import Word
from ites_agent.speech.vocabulary import (
    CORE_VERBS,
    GuardResult,
    guard_words,
    needs_fill,
    normalize,
    phrase_list,
    suspicious_words,
    whisper_prompt,
)


def W(text: str, start: float, end: float, p: float = 0.5) -> Word:
    return Word(text, start, end, p)


def test_prompt_is_instructions_with_the_objects() -> None:
    prompt = whisper_prompt(["Juice", "the tray", "juice", "cup", "bowl"])
    assert prompt.startswith("Move your hand here. Grasp the juice. Pick up the tray.")
    assert "the the" not in prompt and "bowl" not in prompt  # articles cleaned, 3 objects at most
    assert len(prompt.split()) < 30
    assert all(v.capitalize() in prompt for v in CORE_VERBS)
    assert whisper_prompt() == "Move your hand here. Grasp. Pick up. Bring. Move. Place. Release."


def test_phrase_list_has_the_catalogue_and_hints() -> None:
    phrases = phrase_list(["spam"])
    assert "open the drawer" in phrases and "move your hand here" in phrases and "spam" in phrases
    assert "merge" in phrase_list(purpose="command")


SPEECH = [(0.3, 1.4)]


def test_zero_length_word_is_a_leak_and_the_gap_is_filled() -> None:
    prompted = [W(" Grasp,", 0.3, 0.84), W(" pick", 0.98, 0.98), W(" juice.", 0.98, 1.34)]
    plain = [W(" Grasp", 0.3, 0.84), W(" the", 0.84, 0.98), W(" shoes.", 0.98, 1.24)]
    result = guard_words(prompted, SPEECH, plain)
    assert [w.text for w, _ in result.dropped] == [" pick"]
    assert result.dropped[0][1] == "zero-length alignment"
    assert normalize(result.text) == ["grasp", "the", "juice"]


def test_words_after_the_speech_are_dropped() -> None:
    prompted = [
        W(" Move", 0.3, 0.7),
        W(" the", 0.7, 0.9),
        W(" juice.", 0.9, 1.3),
        W(" Thank", 2.0, 2.3),
        W(" you.", 2.3, 2.6),
    ]
    result = guard_words(prompted, SPEECH)
    assert normalize(result.text) == ["move", "the", "juice"]
    assert {why for _, why in result.dropped} == {"outside the speech"}


def test_first_word_stretched_over_leading_silence_is_kept() -> None:
    # whisper often starts the first word at the clip start, well before the speech
    prompted = [
        W(" Move", 0.0, 0.5),
        W(" your", 0.5, 0.7),
        W(" hand", 0.7, 1.0),
        W(" here.", 1.0, 1.3),
    ]
    assert suspicious_words(prompted, SPEECH) == []


def test_decoding_loop_is_dropped() -> None:
    prompted = [
        W(" Grasp,", 0.3, 0.5),
        W(" pick", 0.5, 0.7),
        W(" up.", 0.7, 0.8),
        W(" Grasp,", 0.8, 1.0),
        W(" pick", 1.0, 1.2),
        W(" up.", 1.2, 1.35),
    ]
    result = guard_words(prompted, SPEECH)
    assert normalize(result.text) == ["grasp", "pick", "up"]
    assert all(why == "repeats the words before it" for _, why in result.dropped)


def test_clean_transcript_passes_untouched() -> None:
    prompted = [
        W(" Place", 0.35, 0.8),
        W(" the", 0.8, 0.95),
        W(" spam.", 0.95, 1.3),
        W(".", 1.3, 1.3),
    ]
    result = guard_words(prompted, SPEECH)
    assert result.dropped == [] and result.text == "Place the spam."


def test_a_phrase_looped_three_times_goes_entirely() -> None:
    prompted = [W(" Ignore", 0.3, 0.6), W(" it.", 0.6, 0.9), W(" I'm", 0.9, 1.2)] + [
        W(w, 1.2 + 0.01 * i, 1.2 + 0.01 * i + 0.09)
        for i, w in enumerate([" sorry,", " I'm", " sorry,", " I'm", " sorry"])
    ]
    result = guard_words(prompted, SPEECH)
    assert normalize(result.text) == ["ignore", "it"]


def test_a_word_said_twice_is_kept() -> None:
    prompted = [W(" No,", 0.3, 0.6), W(" no.", 0.6, 0.9)]
    assert guard_words(prompted, SPEECH).dropped == []


def test_hallucinated_sentence_goes_whole_including_its_stretched_first_word() -> None:
    tail = [W(w, 1.46, 1.46) for w in [" see", " you", " in", " the", " next", " video."]]
    prompted = [W(" Grasp", 0.0, 0.64), W(" the", 0.64, 0.78), W(" spam.", 0.78, 1.02)]
    prompted += [W(" I'll", 1.02, 1.46)] + tail
    result = guard_words(prompted, [(0.3, 1.19)])
    assert result.text == "Grasp the spam."
    assert (prompted[3], "in a hallucinated sentence") in result.dropped
    assert not needs_fill(result, len(prompted))  # nothing was said there: no second pass


def test_second_pass_only_for_words_inside_the_utterance() -> None:
    kept = [W(" Grasp", 0.3, 0.8), W(" juice.", 0.98, 1.3)]
    inner = GuardResult(kept, dropped=[(W(" pick", 0.98, 0.98), "zero-length alignment")])
    assert needs_fill(inner, 3)
    last = GuardResult(kept[:1], dropped=[(W(" juice", 0.9, 0.9), "zero-length alignment")])
    assert needs_fill(last, 2)


def test_short_filler_after_the_sentence_is_dropped() -> None:
    prompted = [
        W(" Put", 0.5, 0.8),
        W(" down", 0.8, 1.0),
        W(" the", 1.0, 1.1),
        W(" spam.", 1.1, 1.4),
    ]
    result = guard_words([*prompted, W(" Yeah.", 1.4, 1.46)], [(0.4, 1.6)])
    assert result.text == "Put down the spam."
    kept = guard_words([*prompted, W(" No.", 1.5, 1.9)], [(0.4, 2.0)])
    assert kept.text == "Put down the spam. No."  # said: it lasts
    stock = guard_words([*prompted, W(" Thank", 1.5, 1.7), W(" you.", 1.7, 1.9)], [(0.4, 2.0)])
    assert stock.text == "Put down the spam."
    alone = guard_words([W(" Thank", 0.5, 0.7), W(" you.", 0.7, 0.9)], [(0.4, 1.0)])
    assert alone.text == "Thank you."  # nothing before it: it is what was said
