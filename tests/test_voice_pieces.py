"""The first pieces of the agent's answers, kept per speaker (`voice.loop.FirstPieces`), and
the prompts' constant first pieces synthesized ahead (`constant_heads`).

The speakers here are tiny deterministic voices (samples made from the text) that count their
calls: what is tested is which synthesis is kept and for whom, not a voice."""

from __future__ import annotations

import gc

import numpy as np
import pytest

from ites_agent.dialogue.prompts import Prompts
from ites_agent.voice.loop import FIRST_PIECE_WORDS, FirstPieces, constant_heads


class CountingVoice:
    """Samples derived from the text (the same text, the same samples), calls counted."""

    def __init__(self, name: str = "counting", scale: float = 1.0) -> None:
        self.name = name
        self.scale = scale
        self.calls: list[str] = []

    def synthesize(self, text: str) -> tuple[np.ndarray, int]:
        self.calls.append(text)
        codes = np.array([ord(c) for c in text], np.float32) / 128.0 * self.scale
        return codes, 16000


def test_a_piece_is_synthesized_once_per_speaker_and_text():
    cache = FirstPieces(kept=8)
    voice = CountingVoice()
    first = cache.pieces(voice, "Did you mean:")
    again = cache.pieces(voice, "Did you mean:")
    assert voice.calls == ["Did you mean:"]
    assert len(first) == 1 and np.array_equal(first[0][0], again[0][0])
    fresh, rate = CountingVoice().synthesize("Did you mean:")
    assert np.array_equal(first[0][0], fresh) and first[0][1] == rate  # kept = made now


def test_another_speaker_or_a_renamed_one_gets_its_own_pieces():
    cache = FirstPieces(kept=8)
    a, b = CountingVoice("a", 1.0), CountingVoice("b", 2.0)
    pa, pb = cache.pieces(a, "All right,"), cache.pieces(b, "All right,")
    assert not np.array_equal(pa[0][0], pb[0][0])
    assert a.calls == b.calls == ["All right,"]
    a.name = "fallback voice"  # a fallback speaker that switched voices
    cache.pieces(a, "All right,")
    assert a.calls == ["All right,", "All right,"]


def test_the_least_recently_used_piece_goes_first():
    cache = FirstPieces(kept=2)
    voice = CountingVoice()
    cache.pieces(voice, "one,")
    cache.pieces(voice, "two,")
    cache.pieces(voice, "one,")  # used again: "two," is now the oldest
    cache.pieces(voice, "three,")
    assert cache.get(voice, "two,") is None
    assert cache.get(voice, "one,") is not None and cache.get(voice, "three,") is not None


def test_kept_samples_cannot_be_changed_by_a_player():
    cache = FirstPieces(kept=2)
    samples, _ = cache.pieces(CountingVoice(), "Okay.")[0]
    with pytest.raises(ValueError):
        samples[0] = 0.0


def test_a_speaker_gone_takes_its_pieces_along():
    cache = FirstPieces(kept=2)
    voice = CountingVoice()
    cache.pieces(voice, "Okay.")
    del voice
    gc.collect()
    assert len(cache._by_speaker) == 0


def test_the_prompts_constant_heads_are_short_and_hold_no_field():
    prompts = Prompts.load()
    heads = constant_heads(prompts)
    assert "Did you mean:" in heads  # confirm_heard: "Did you mean: {what}?"
    assert all("{" not in h and len(h.split()) <= FIRST_PIECE_WORDS for h in heads)
    assert len(heads) == len(set(heads))


def test_a_prompt_whose_first_clause_has_a_field_gives_no_head():
    prompts = Prompts(say_table={"a": ["Segment {n} is left out."], "b": ["Got it: {text}"],
                                 "c": ["Give me a moment, {n} steps to go."],
                                 "d": ["Give me a moment, please: I am working."]})
    assert constant_heads(prompts) == ["Got it:", "Give me a moment,"]
