"""The dialogue answered by voice: replies synthesized by the offline speaker (piper), cut by
voice activity, heard by the real recognizers; the result must equal the typed script's.

Replies are heard by the voice loop's `Hearing`: the pocketsphinx grammar of the question
(`asr.command_engine = "pocketsphinx"`) and whisper's one-pass reply decoding (see
`voice.hearing.Hearing.free_reply`), whose n-best is rescored in the question's context.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dialogue_support import RealRecognitionExecutor, make_session

from ites_agent import media
from ites_agent.config import load_settings
from ites_agent.dialogue.manager import DialogueManager
from ites_agent.drivers.script import Reply, ScriptedAnswers, read_dialogue_log, run_script
from ites_agent.voice.hearing import Hearing
from ites_agent.voice.loop import VoiceLoop
from ites_agent.voice.sources import Recording

pytestmark = pytest.mark.slow

#: One script, said or typed: ignore the approach, correct a step, join two, undo, all yes.
SCRIPT = [
    "ignore segment 1",
    "segment 5 says put down the spam",
    "merge 5 and 6",
    "undo",
    "yes",
    "yes",
    "yes",
]


@pytest.fixture(scope="module")
def settings():
    s = load_settings()
    s.asr.command_engine = "pocketsphinx"
    s.tts.engine = "piper"
    return s


@pytest.fixture(scope="module")
def speaker():
    """Piper without its generator noise: the same text gives the same samples on every run
    (with the noise, "spam" came out as "span" to whisper on some runs and not on others)."""
    from ites_agent.speech.speakers.piper import PiperSpeaker

    return PiperSpeaker(deterministic=True)


@pytest.fixture(scope="module")
def recognizers(settings):
    return Hearing(settings)


def spoken(speaker, text: str) -> np.ndarray:
    """`text` as 16 kHz speech with half a second of silence before and after."""
    from scipy.signal import resample_poly

    samples, rate = speaker.synthesize(text)
    x = resample_poly(samples, 16000, rate).astype(np.float32) if rate != 16000 else samples
    pad = np.zeros(8000, np.float32)
    return np.concatenate([pad, x.astype(np.float32), pad])


@pytest.fixture(scope="module")
def wavs(tmp_path_factory, speaker) -> list[Path]:
    folder = tmp_path_factory.mktemp("replies")
    return [media.write_wav(folder / f"reply_{i}.wav", spoken(speaker, text), 16000)
            for i, text in enumerate(SCRIPT)]


def outcome(session) -> list[tuple]:
    return [(s.index, s.state, s.transcript, s.task, s.merged_into)
            for s in session.state.segments]


def test_recorded_speech_gives_the_same_result_as_typing(tmp_path, wavs, settings,
                                                         recognizers):
    typed_session = make_session(tmp_path / "typed")
    typed = run_script(typed_session, [Reply(say=t) for t in SCRIPT],
                       output=tmp_path / "typed.json", settings=settings,
                       execute=RealRecognitionExecutor(typed_session))
    spoken_session = make_session(tmp_path / "spoken")
    replies = [Reply(wav=w) for w in wavs]
    answers = Confirming(replies, settings, recognizers, yes=wavs[-1])
    said = run_script(spoken_session, replies, output=tmp_path / "spoken.json",
                      settings=settings, execute=RealRecognitionExecutor(spoken_session),
                      answers=answers)
    assert typed.code == said.code == 0
    assert outcome(spoken_session) == outcome(typed_session)
    assert spoken_session.segment(1).state == "ignored"
    assert spoken_session.segment(5).transcript == "Put down the spam."
    assert (tmp_path / "spoken.json").read_text() == (tmp_path / "typed.json").read_text()
    heard = [line for line in read_dialogue_log(tmp_path / "spoken.dialogue.jsonl")
             if line["speaker"] == "user"]
    assert [line["via"] for line in heard] == ["speech"] * (len(SCRIPT) + answers.confirmed)
    assert heard[0]["source"].endswith("reply_0.wav")
    # a reply heard without certainty was read back and done only after the spoken yes
    assert [line["confirmation"] for line in heard].count("confirmed") == answers.confirmed


class Confirming(ScriptedAnswers):
    """The scripted user, who answers a read-back ("Did you mean ...?") with a spoken yes."""

    def __init__(self, replies, settings, hearing, yes: Path) -> None:
        super().__init__(replies, settings, hearing)
        self.yes = yes
        self.confirmed = 0

    def __call__(self, listen):
        if listen.key in ("confirm_heard", "confirm_again"):
            self.confirmed += 1
            return self.transcribe(self.yes, listen)
        return super().__call__(listen)


def test_a_recorded_reply_is_cut_like_a_live_turn(speaker, settings):
    loop = VoiceLoop(Recording(spoken(speaker, "undo"), room=False), settings=settings)
    reply = loop.listen()
    assert reply is not None and 0.2 < len(reply.samples) / 16000 < 1.5  # silence cut off
    assert VoiceLoop(Recording(np.zeros(16000, np.float32)), settings=settings).listen() is None


def test_voice_loop_holds_a_whole_dialogue(tmp_path, speaker, settings, recognizers):
    session = make_session(tmp_path / "voice", [(None, "ignore"), ("Grasp the spam.", None),
                                                ("Release the spam.", None)])
    gap = np.zeros(8000, np.float32)
    mic = Recording(np.concatenate([spoken(speaker, "undo"), gap, spoken(speaker, "yes"), gap,
                                    spoken(speaker, "yes"), gap, spoken(speaker, "yes")]),
                    room=False)
    loop = VoiceLoop(mic, recognizers, speaker=speaker, settings=settings)
    result = loop.run(DialogueManager(session, output=tmp_path / "voice.json"),
                      RealRecognitionExecutor(session))
    assert result.code == 0 and (tmp_path / "voice.json").is_file()
    assert [s.state for s in session.state.segments] == ["ignored", "kept", "kept"]
    assert len(loop.latencies) >= 3
    assert all(settings.asr.end_of_turn_s <= t for t in loop.latencies)


def test_silence_is_not_heard_as_a_reply(speaker, recognizers, settings, tmp_path):
    session = make_session(tmp_path / "quiet")
    quiet = settings.model_copy(deep=True)
    quiet.asr.listen_timeout_s = 1.0
    loop = VoiceLoop(Recording(np.zeros(16000 * 3, np.float32)), recognizers, settings=quiet)
    result = loop.run(DialogueManager(session), RealRecognitionExecutor(session), max_silences=2)
    assert result.code == 3 and result.unanswered.startswith("Segment 1")
    assert session.segment(1).state == "kept"


def test_a_correction_no_grammar_holds_is_heard_in_one_short_pass(speaker, recognizers,
                                                                   monkeypatch):
    """The grammar cannot hold "segment five says ...": the free-reply recognizer hears it,
    in one pass over a 10 s encoder window instead of whisper's 30 s (the user waits)."""
    from ites_agent.dialogue.actions import Listen
    from ites_agent.language.intents import parse_intent
    from ites_agent.speech.recognizers.whisper import REPLY_WINDOW_S

    free = recognizers.free_reply()
    windows: list[int] = []
    encode = free.model.encode
    monkeypatch.setattr(free.model, "encode",
                        lambda features: (windows.append(features.shape[-1]), encode(features))[1])
    event = recognizers.hear(spoken(speaker, "segment five says put down the spam"),
                             Listen("command", "Shall I leave segment 1 out?", "q", ("spam",)))
    assert event.engine.startswith("whisper") and free.purpose == "command"
    assert free.last.passes == 1 and windows == [int(REPLY_WINDOW_S * 100)]
    intent = parse_intent(event.text)
    assert (intent.intent, intent.segment) == ("CORRECT", 5)
    assert intent.new_text.lower().strip(" .") == "put down the spam"


def test_a_spoken_word_answers_the_word_question(tmp_path, speaker, settings, recognizers):
    """"Segment 1: did you say "Rasp"?" answered by a recorded "grasp": heard in the
    question's context, read back when heard without certainty and done after the spoken
    yes; the transcript and the task are corrected, and the log names the word asked about."""
    from test_dialogue_unsure import DEMO_WORDS, heard_session

    session = heard_session(tmp_path / "shelf", DEMO_WORDS["shelf"])
    folder = tmp_path / "replies"
    folder.mkdir()
    grasp = media.write_wav(folder / "grasp.wav", spoken(speaker, "grasp"), 16000)
    yes = media.write_wav(folder / "yes.wav", spoken(speaker, "yes"), 16000)
    replies = [Reply(wav=grasp), Reply(say="yes", repeat=True)]
    answers = Confirming(replies, settings, recognizers, yes=yes)
    result = run_script(session, replies, output=tmp_path / "shelf.json", settings=settings,
                        execute=RealRecognitionExecutor(session), answers=answers)
    assert result.code == 0, result.messages
    assert session.segment(1).transcript == "Grasp the juice."
    assert session.segment(1).task == "GRASP"
    log = read_dialogue_log(tmp_path / "shelf.dialogue.jsonl")
    heard = next(line for line in log if line["speaker"] == "user")
    assert heard["key"] == "q_word" and heard["word"] == "Rasp" and heard["via"] == "speech"
    assert heard["source"].endswith("grasp.wav")
    if answers.confirmed:  # heard unsure: "Did you mean: segment 1 says ...?", then yes
        assert heard["confirmation"] == "asked"
        asked = log[log.index(heard) + 1]["text"]
        assert asked == 'Did you mean: segment 1 says "Grasp the juice"?'
    else:
        assert heard["confirmation"] == "sure"
