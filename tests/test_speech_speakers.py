"""Speakers: piper (bundled voice), espeak-ng, none, and Azure's failure path falling back."""

from __future__ import annotations

import shutil
import time

import numpy as np
import pytest
from pydantic import SecretStr

from ites_agent.config import Settings
from ites_agent.errors import EngineUnavailable
from ites_agent.speech.speakers import Speaker, make_speaker
from ites_agent.speech.speakers.base import FallbackSpeaker


def _settings(engine: str) -> Settings:
    s = Settings()
    s.tts.engine = engine
    return s


def test_piper_speaks_the_bundled_voice() -> None:
    speaker = make_speaker(_settings("piper"))
    assert isinstance(speaker, Speaker) and speaker.name == "piper"
    samples, rate = speaker.synthesize("Tell me the next step.")
    assert rate == 22050 and samples.dtype == np.float32
    assert 0.6 < len(samples) / rate < 3.0
    assert 0.1 < float(np.abs(samples).max()) <= 1.0


def test_piper_deterministic_mode_repeats_itself() -> None:
    from ites_agent.speech.speakers.piper import PiperSpeaker

    speaker = PiperSpeaker(deterministic=True)
    a, _ = speaker.synthesize("Yes.")
    b, _ = speaker.synthesize("Yes.")
    assert np.array_equal(a, b)


@pytest.mark.skipif(
    shutil.which("espeak-ng") is None, reason="espeak-ng not installed (apt-get install espeak-ng)"
)
def test_espeak_speaks() -> None:
    speaker = make_speaker(_settings("espeak"))
    assert speaker.name == "espeak"
    samples, rate = speaker.synthesize("Shall I join them?")
    assert rate > 8000 and 0.5 < len(samples) / rate < 4.0 and np.abs(samples).max() > 0.05


def test_missing_espeak_is_one_line(monkeypatch) -> None:
    from ites_agent.speech.speakers import espeak

    monkeypatch.setattr(espeak.shutil, "which", lambda name: None)
    with pytest.raises(EngineUnavailable, match=r"apt-get install espeak-ng"):
        espeak.EspeakSpeaker()


def test_none_speaker_synthesizes_nothing_and_logs(caplog) -> None:
    speaker = make_speaker(_settings("none"))
    assert speaker.synthesize("hello")[0].size == 0
    with caplog.at_level("INFO"):
        speaker.speak("hello there")
    assert any("hello there" in r.getMessage() for r in caplog.records)


def test_speak_without_an_output_device_only_logs(monkeypatch, caplog) -> None:
    from ites_agent.speech.speakers import base

    monkeypatch.setattr(base, "has_output_device", lambda device=None: False)
    speaker = make_speaker(_settings("piper"))
    with caplog.at_level("INFO"):
        speaker.speak("Got it.")
    assert any("would say: Got it." in r.getMessage() for r in caplog.records)


def test_azure_voice_with_a_fake_key_falls_back_to_piper(caplog) -> None:
    s = _settings("azure")
    key = "0123456789abcdef0123456789abcdef"
    s.azure.key, s.azure.region = SecretStr(key), "westus2"
    speaker = make_speaker(s)
    assert isinstance(speaker, FallbackSpeaker)
    started = time.monotonic()
    with caplog.at_level("WARNING"):
        samples, rate = speaker.synthesize("Got it.")
    assert time.monotonic() - started < 8.0
    assert rate == 22050 and len(samples) > 0
    assert speaker.name == "piper (fallback from azure)"
    assert all(key not in r.getMessage() for r in caplog.records)


def test_azure_without_key_uses_piper() -> None:
    assert make_speaker(_settings("azure")).name == "piper"


def test_the_first_clause_of_a_long_first_sentence_is_cut_off() -> None:
    from ites_agent.speech.speakers.base import first_clause

    assert first_clause("Did you mean: leave segment 3 out?") == [
        "Did you mean:", "leave segment 3 out?"]
    assert first_clause("All right, segment 1 stays. Next, two.") == [
        "All right,", "segment 1 stays. Next, two."]
    assert first_clause("Segment 1 is left out.") == ["Segment 1 is left out."]
    # a clause of the second sentence is not the first's; one word is no clause; "1,000" stays
    assert first_clause("Yes. Then, two.") == ["Yes. Then, two."]
    assert first_clause("No, keep it.") == ["No, keep it."]
    assert first_clause("Frame 1,000 is the end.") == ["Frame 1,000 is the end."]


def test_speech_comes_a_piece_at_a_time() -> None:
    from ites_agent.speech.speakers.base import stream
    from ites_agent.speech.speakers.none import NoneSpeaker
    from ites_agent.speech.speakers.piper import PiperSpeaker

    piper = PiperSpeaker(deterministic=True)
    pieces = list(stream(piper, "Did you mean: leave segment 3 out? Say yes or no."))
    assert len(pieces) == 3 and all(rate == piper.sample_rate for _, rate in pieces)
    whole, _ = piper.synthesize("Did you mean: leave segment 3 out? Say yes or no.")
    assert len(pieces[0][0]) < len(whole) / 3  # the first piece is a short one
    assert list(stream(NoneSpeaker(), "Hello there, you.")) == []


def test_the_agent_speaks_at_the_one_speech_rate() -> None:
    """The agent's voice (the registry's) is stretched by SPEECH_LENGTH_SCALE; piper's own
    default and the test voices keep the natural pace."""
    from ites_agent.speech.speakers.piper import PiperSpeaker
    from ites_agent.speech.speakers.registry import SPEECH_LENGTH_SCALE

    agent = make_speaker(_settings("piper"))
    assert agent._syn.length_scale == SPEECH_LENGTH_SCALE
    text = "Segment 3 is left out. Tell me the next step."
    natural, _ = PiperSpeaker(deterministic=True).synthesize(text)
    slow, _ = PiperSpeaker(deterministic=True, length_scale=SPEECH_LENGTH_SCALE).synthesize(text)
    # the sounds are stretched (1.19 here: the pauses between sentences are not)
    assert 1.1 < len(slow) / len(natural) < SPEECH_LENGTH_SCALE
