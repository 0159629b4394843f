"""Recognizers that run here: whisper (offline default), pocketsphinx, scripted, Azure failing.

Whisper is loaded once per test session (the model cache in `recognizers.whisper` is per
process); every clip is piper speech or a real demonstration's pause.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from pydantic import SecretStr
from speech_support import RATE, quiet_room, spoken

from ites_agent.config import Settings, load_settings
from ites_agent.errors import ConfigError, EngineUnavailable, ItesError, MediaError
from ites_agent.media import read_audio, write_wav
from ites_agent.speech.recognizers import (
    RECOGNIZERS,
    FallbackRecognizer,
    Recognizer,
    ScriptedRecognizer,
    make_recognizer,
    transcribe_media,
)
from ites_agent.speech.recognizers import whisper as W
from ites_agent.speech.vocabulary import normalize

FAKE_KEY = "0123456789abcdef0123456789abcdef"


@pytest.fixture(scope="session")
def settings(tmp_path_factory) -> Settings:
    s = Settings()
    s.paths.cache_dir = tmp_path_factory.mktemp("cache")
    return s


@pytest.fixture(scope="session")
def whisper(settings: Settings):
    from ites_agent.speech.recognizers.whisper import WhisperRecognizer

    return WhisperRecognizer.shared(settings)


def azure_settings(base: Settings) -> Settings:
    s = base.model_copy(deep=True)
    s.asr.engine = "azure"
    s.azure.key = SecretStr(FAKE_KEY)
    s.azure.region = "westus2"
    s.azure.timeout_s = 5.0
    return s


# ----------------------------------------------------------------------------- whisper


def test_whisper_hears_synthesized_instruction(whisper) -> None:
    clip = spoken("Pick up the red cup.")
    t = whisper.transcribe(clip.samples, RATE, hints=["cup"])
    assert normalize(t.text) == ["pick", "up", "the", "red", "cup"]
    assert t.engine == "whisper" and 0.0 < t.confidence <= 1.0
    # timing is in the given samples' clock, around the real speech
    assert abs(t.start_s - clip.speech_start_s) < 0.4
    assert abs(t.end_s - clip.speech_end_s) < 0.4
    assert [w.text for w in t.words][0].lower().startswith("pick")


def test_whisper_encodes_a_short_utterance_once_per_pass(whisper, monkeypatch) -> None:
    """No second window over the trailing pad (where whisper hallucinates "I'm sorry")."""
    encode = whisper.model.encode
    calls: list[int] = []

    def counted(features):
        calls.append(1)
        return encode(features)

    monkeypatch.setattr(whisper.model, "encode", counted)
    for text in ("Move the juice.", "Release it."):
        calls.clear()
        t = whisper.transcribe(spoken(text).samples, RATE, hints=["juice"])
        assert normalize(t.text) == normalize(text)
        assert len(calls) == whisper.last.passes


@pytest.mark.parametrize("written, meant", [
    ("Yes. Yes. Yes.", "Yes."),
    ("Merge two and three. Merge two and three.", "Merge two and three."),
    ("Ignore segment five. Ignore segment five. Ignore", "Ignore segment five."),
    ("No, no, no.", "No"),
    ("yes yes", "yes"),
    ("Segment five says put down the spam. Segment 5 says put down the spam.",
     "Segment five says put down the spam."),
])
def test_a_reply_written_over_again_is_read_once(written: str, meant: str) -> None:
    assert W.collapse_repeats(written) == meant


@pytest.mark.parametrize("text", [
    "No. Ignore segment two.", "Segment four says put down the spam.",
    "Merge two and three. Merge two",
    "", "yes", "Segment two, segment three.",
])
def test_a_reply_said_once_is_left_as_it_is(text: str) -> None:
    assert W.collapse_repeats(text) == text


def test_a_reply_is_heard_in_its_window_once(whisper, monkeypatch) -> None:
    """A reply is encoded once, in a `REPLY_WINDOW_S` window (a word or two in `WINDOW_S`),
    and no hypothesis holds it twice."""
    reply = W.WhisperRecognizer(whisper.model_dir, purpose="command", hypotheses=5)
    windows: list[int] = []
    encode = reply.model.encode
    monkeypatch.setattr(reply.model, "encode",
                        lambda features: (windows.append(features.shape[-1]), encode(features))[1])
    for text in ("Merge two and three.", "Step two is grasping."):
        t = reply.transcribe(spoken(text).samples, RATE)
        assert normalize(t.text) == normalize(text)
        assert all(normalize(a) != normalize(text + " " + text)
                   for a, _ in reply.last.alternatives)
    assert windows == [int(W.REPLY_WINDOW_S * 100)] * 2
    reply.transcribe(spoken("Undo.").samples, RATE)  # a word: the wider window keeps its n-best
    assert windows[-1] == int(W.WINDOW_S * 100)
    assert W.reply_window_s(None) == W.reply_window_s(0.3) == W.WINDOW_S
    assert W.reply_window_s(W.SHORT_REPLY_S) == W.REPLY_WINDOW_S < W.WINDOW_S


def test_whisper_accepts_other_rates_and_int16(whisper) -> None:
    from scipy.signal import resample_poly

    clip = spoken("Release the bottle.")
    at_48k = resample_poly(clip.samples, 3, 1)
    pcm = (np.clip(at_48k, -1, 1) * 32767).astype(np.int16)
    t = whisper.transcribe(pcm, 48000, hints=["bottle"])
    assert normalize(t.text) == ["release", "the", "bottle"]


def test_prompt_is_not_recited_over_silence(whisper) -> None:
    """No speech, no decoding: whisper given a prompt and silence recites the prompt."""
    t = whisper.transcribe(quiet_room(3.0), RATE, hints=["juice"])
    assert t.text == "" and t.confidence == 0.0
    assert whisper.last.passes == 0


def test_biasing_fixes_a_misheard_verb_on_real_speech(
    whisper, demos_dir: Path, ground_truth
) -> None:
    """place.webm's first pause: plain whisper-base mishears "Move your hand here"."""
    step = ground_truth["place"]["steps"][0]
    audio = read_audio(demos_dir / "place.webm", RATE)
    pause = audio[int(step["pause_start"] / 30 * RATE) : int((step["pause_end"] + 1) / 30 * RATE)]
    from ites_agent.speech.recognizers.whisper import WhisperRecognizer

    plain = WhisperRecognizer(whisper.model_dir, biasing=False)
    assert normalize(plain.transcribe(pause, RATE).text)[:1] != ["move"]
    biased = whisper.transcribe(pause, RATE, hints=["spam"])
    assert normalize(biased.text) == ["move", "your", "hand", "here"]


def test_guard_removes_a_real_leak(whisper, demos_dir: Path, ground_truth) -> None:
    """throw.webm, "Grasp the juice." cut at the annotated speech +-0.5 s with a prompt listing
    the verbs: the prompted pass says "Grasp, pick juice." with a zero-length "pick" that was
    never said; the guard drops it and fills the gap from the unprompted pass. The clip is
    decoded in whisper's own 30 s window (`_decode_long`), where this leak happens; in the
    20 s window the prompt does not leak on this clip."""
    from ites_agent.speech import vad
    from ites_agent.speech.vocabulary import guard_words, words_text

    step = ground_truth["throw"]["steps"][1]
    audio = read_audio(demos_dir / "throw.webm", RATE)
    lo, hi = step["speech_start"] / 30 - 0.5, step["speech_end"] / 30 + 0.5
    clip = audio[int(lo * RATE) : int(hi * RATE)]
    prompt = "Grasp, pick up, move, bring, place, release the juice; move your hand here."
    said = ["grasp", "the", "juice"]
    prompted = whisper._decode_long(clip, prompt)
    heard = normalize(words_text(prompted.words))
    # Which words leak depends on the CPU's floating point (CTranslate2 dispatches its kernels
    # by CPU): one machine's pass says "Grasp, pick juice.", another's "Grasp the juice. I'm
    # sorry, I'm sorry, I". Whatever leaked, the guard must drop exactly it.
    if heard == said:
        pytest.skip("whisper's prompted pass did not leak on this CPU; nothing to guard")
    speech = vad.speech_intervals(clip, RATE)
    guarded = guard_words(prompted.words, speech, whisper._decode_long(clip, None).words)
    assert guarded.dropped, f"the guard kept the leak: {heard}"
    assert not [w.text for w, _ in guarded.dropped if normalize(w.text) and
                normalize(w.text)[0] in said], "the guard dropped a word that was said"
    assert normalize(guarded.text) == said


# ----------------------------------------------------------------------------- pocketsphinx


def test_pocketsphinx_grammar_decodes_a_command() -> None:
    from ites_agent.speech.recognizers.pocketsphinx import PocketSphinxRecognizer

    ps = PocketSphinxRecognizer()
    for text in ("Merge three and four.", "Ignore segment two.", "Yes."):
        t = ps.transcribe(spoken(text).samples, RATE)
        assert normalize(t.text) == normalize(text)
        assert t.engine == "pocketsphinx"
    assert ps.transcribe(quiet_room(1.0), RATE).text in ("",)


def test_command_purpose_uses_pocketsphinx_when_chosen(settings: Settings) -> None:
    s = settings.model_copy(deep=True)
    s.asr.command_engine = "pocketsphinx"
    assert make_recognizer(s, purpose="command").name == "pocketsphinx"
    assert make_recognizer(s, purpose="instruction").name == "whisper"


# ----------------------------------------------------------------------------- scripted


def test_scripted_returns_texts_in_order_then_fails() -> None:
    r = ScriptedRecognizer(["yes", "merge two and three"])
    assert isinstance(r, Recognizer)
    samples = np.zeros(RATE, dtype=np.float32)
    assert r.transcribe(samples, RATE, hints=["cup"]).text == "yes"
    second = r.transcribe(samples, RATE)
    assert (second.text, second.engine, second.end_s) == ("merge two and three", "scripted", 1.0)
    assert r.hints_seen == [("cup",), ()]
    with pytest.raises(ItesError, match="only 2 texts were scripted"):
        r.transcribe(samples, RATE)


def test_scripted_is_no_engine_of_the_settings(tmp_path) -> None:
    """ScriptedRecognizer needs its texts: the settings refuse to name it, in one line."""
    f = tmp_path / "config.toml"
    f.write_text('[asr]\nengine = "scripted"\n')
    with pytest.raises(ConfigError, match="config.toml"):
        load_settings(f)
    assert set(RECOGNIZERS) == {"whisper", "azure", "pocketsphinx"}


def test_an_azure_key_alone_does_not_switch_the_engine(settings: Settings) -> None:
    s = azure_settings(settings)
    s.asr.engine = "whisper"
    r = make_recognizer(s)
    assert not isinstance(r, FallbackRecognizer) and r.name == "whisper"


# ----------------------------------------------------------------------------- Azure


def test_azure_with_a_fake_key_fails_fast_with_one_line() -> None:
    from ites_agent.speech.recognizers.azure import AzureRecognizer

    r = AzureRecognizer(azure_settings(Settings()))
    started = time.monotonic()
    with pytest.raises(EngineUnavailable) as info:
        r.transcribe(spoken("Yes.").samples, RATE)
    assert time.monotonic() - started < 6.0
    message = str(info.value)
    assert message.startswith("Azure Speech") and "\n" not in message
    assert FAKE_KEY not in message


def test_azure_falls_back_to_whisper_and_says_so(settings: Settings, whisper, caplog) -> None:
    r = make_recognizer(azure_settings(settings))
    assert isinstance(r, FallbackRecognizer) and r.name == "azure"
    clip = spoken("Grasp the cup.")
    with caplog.at_level("WARNING"):
        t = r.transcribe(clip.samples, RATE, hints=["cup"])
    assert normalize(t.text) == ["grasp", "the", "cup"] and t.engine == "whisper"
    assert r.fallback_reason and r.name == "whisper (fallback from azure)"
    warnings = [rec.getMessage() for rec in caplog.records if rec.levelname == "WARNING"]
    assert any("using whisper instead" in w for w in warnings)
    assert all(FAKE_KEY not in w for w in warnings)
    # the next utterance goes straight to whisper, without waiting for the cloud
    started = time.monotonic()
    r.transcribe(clip.samples, RATE, hints=["cup"])
    assert time.monotonic() - started < 1.0 + 3.0 * (len(clip.samples) / RATE)


# ----------------------------------------------------------------------------- media and CLI


def test_transcribe_media_cuts_a_range_and_keeps_file_times(
    settings: Settings, whisper, tmp_path
) -> None:
    clip = spoken("Place the box.")
    samples = np.concatenate([quiet_room(2.0), clip.samples])
    wav = write_wav(tmp_path / "reply.wav", samples, RATE)
    t = transcribe_media(wav, 1.5, None, settings)
    assert normalize(t.text) == ["place", "the", "box"]
    assert t.start_s > 2.0 + clip.speech_start_s - 0.5
    with pytest.raises(MediaError, match="past the end"):
        transcribe_media(wav, 99.0, None, settings)
    with pytest.raises(MediaError, match="file not found"):
        transcribe_media(tmp_path / "missing.wav", None, None, settings)


def test_cli_transcribe_prints_json(whisper, tmp_path, monkeypatch) -> None:
    from typer.testing import CliRunner

    from ites_agent.cli import app

    monkeypatch.setenv("ITES_PATHS__CACHE_DIR", str(whisper.model_dir.parent.parent))
    wav = write_wav(tmp_path / "say.wav", spoken("Bring the cup.").samples, RATE)
    result = CliRunner().invoke(app, ["transcribe", str(wav), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout.strip().splitlines()[-1])
    assert data["engine"] == "whisper" and normalize(data["text"])[0] == "bring"


def test_a_long_clip_s_token_budget_leaves_room_for_the_prompt_in_every_window():
    """faster-whisper applies max_new_tokens to each 30 s window and refuses a window whose
    prompt plus budget passes 448 tokens; its prompt holds at most 223 earlier tokens and the
    start sequence (4). A 264 s recording's budget raised there before."""
    for speech_s in (1.0, 20.0, 30.0, 70.0, 264.0, 600.0):
        assert W._window_token_budget(speech_s) + 223 + 4 <= 448, speech_s
    assert W._window_token_budget(5.0) == W._token_budget(5.0)  # a short clip keeps its own
