"""Instructions heard in context: words placed in segments by the speech under them, confident
hints, low-confidence words; and stage 1 on the real place demonstration (issue 19)."""

from __future__ import annotations

import pytest

from ites_agent.config import Settings
from ites_agent.speech.context import (
    Heard,
    anchor,
    assign_words,
    confident_hints,
    object_probability,
    supported,
    unsure_words,
    user_speech,
    words_json,
)
from ites_agent.speech.cutting import PAD_S, span_of
from ites_agent.speech.recognizers.base import Word


def w(text: str, start: float, end: float, p: float = 0.9) -> Word:
    return Word(text, start, end, p)


SPEECH = [(1.2, 2.0), (4.6, 5.3), (9.6, 10.3)]
SPANS = [(1.0, 2.2), (4.4, 5.5), (9.4, 10.5)]


def test_a_word_that_starts_in_the_silence_before_it_goes_where_it_is_spoken():
    # whisper timed "Grasp" from the end of the previous sentence: 2.9-4.8 s for speech at 4.6
    grasp = w("Grasp", 2.9, 4.8)
    assert 4.6 <= anchor(grasp, SPEECH) <= 4.8
    heard, left = assign_words(
        [w("Move", 0.9, 1.4), w("here.", 1.5, 2.0), grasp, w("the", 4.8, 5.2),
         w("spam.", 5.2, 5.3), w("Pick", 8.1, 9.7), w("up.", 9.7, 9.9)], SPANS, SPEECH)
    assert [h.text for h in heard] == ["Move here.", "Grasp the spam.", "Pick up."]
    assert left == []


def test_a_word_with_no_speech_under_it_goes_nowhere():
    ghost = w("Release", 6.5, 7.2)  # written by a second pass where nobody spoke
    assert not supported(ghost, SPEECH)
    heard, left = assign_words([w("Grasp", 4.6, 4.9), ghost], SPANS, SPEECH)
    assert left == [ghost] and heard[1].text == "Grasp"
    assert supported(w("spam.", 5.2, 5.2), SPEECH)  # timed to an instant inside speech
    assert not supported(w("spam.", 6.0, 6.0), SPEECH)


def test_live_speech_is_widened_to_the_recordings_voice_activity_around_it():
    # throw.webm replayed live: the soft "Grasp" (3.16-3.88 s) began before the live detector
    # confirmed speech at 3.87 s; the recording's own detector found it from 3.65 s
    live = [(1.088, 2.112), (3.872, 4.64), (7.36, 8.288)]
    found = [(1.058, 2.142), (3.65, 4.702), (5.5, 6.0), (7.33, 8.35)]
    speech = user_speech(live, found)
    assert speech == [(1.058, 2.142), (3.65, 4.702), (7.33, 8.35)]  # 5.5-6.0: not the user's
    grasp = w("Grasp", 3.158, 3.878, 0.43)
    assert not supported(grasp, live) and supported(grasp, speech)
    # widened by at most WIDEN_LIVE_SPEECH_S a side; stretches that come to overlap are joined
    assert user_speech([(5.0, 5.5)], [(1.0, 9.0)]) == [(4.0, 6.5)]
    assert user_speech([(1.0, 2.0), (2.6, 3.0)], [(1.5, 2.8)]) == [(1.0, 3.0)]
    assert user_speech([(1.0, 2.0)], []) == [(1.0, 2.0)]


def test_a_spoken_word_outside_every_span_goes_to_the_nearest_one_close_by():
    speech = [(1.2, 2.0), (2.3, 2.6)]
    heard, left = assign_words([w("Move", 1.2, 1.5), w("there.", 2.3, 2.6)], [(1.0, 2.1)], speech)
    assert heard[0].text == "Move there." and not left
    heard, left = assign_words([w("Later.", 8.0, 8.4)], [(1.0, 2.1)], [(8.0, 8.4)])
    assert heard[0].words == [] and [x.text for x in left] == ["Later."]


def test_confidence_and_low_confidence_words():
    heard = Heard([w("Grasp", 0, 1, 0.95), w("the", 1, 1.2, 0.9), w("stem.", 1.2, 1.5, 0.2)])
    assert heard.confidence == pytest.approx((0.95 + 0.9 + 0.2) / 3)
    assert [x.text for x in heard.low_confidence()] == ["stem."]
    rows = words_json(heard)
    assert [r["low"] for r in rows] == [False, False, True]
    assert set(rows[0]) == {"text", "start", "end", "probability", "low"}
    assert Heard().confidence == 0.0 and Heard().text == ""


def test_a_hint_is_fed_back_only_when_it_was_heard_confidently():
    sure = [Heard([w("Grasp", 0, 1), w("the", 1, 2), w("spam.", 2, 3, 0.97)]),
            Heard([w("Bring", 4, 5), w("the", 5, 6), w("spam.", 6, 7, 0.9)])]
    unsure = [Heard([w("Grasp", 0, 1), w("the", 1, 2), w("stem.", 2, 3, 0.3)]),
              Heard([w("Bring", 4, 5), w("the", 5, 6), w("stem.", 6, 7, 0.25)])]
    assert object_probability(sure, "spam") == pytest.approx(0.935)
    assert confident_hints(sure, ["spam"]) == ["spam"]
    assert confident_hints(unsure, ["stem"]) == []
    assert confident_hints(sure, ["juice"]) == []  # never heard at all


def test_span_of_a_pause_is_its_speech_padded_or_the_pause():
    fps = 30.0
    assert span_of((120, 226), SPEECH, fps, 30.0) == pytest.approx((4.6 - PAD_S, 5.3 + PAD_S))
    assert span_of((400, 420), SPEECH, fps, 30.0) == pytest.approx((400 / fps, 421 / fps))


# ----------------------------------------------------------------------------- real demo
def test_place_heard_in_context_keeps_every_object(tmp_path, demos_dir, ground_truth):
    """Clips cut tight lost the object in four of seven steps of place.webm ("Grasp.",
    "Bring the stem."); the whole recording decoded once keeps it in every step that names it,
    and a word's time puts it in its own step."""
    from ites_agent import media
    from ites_agent.pipeline import stage1
    from ites_agent.session import Inputs, SegmentRecord, Session
    from ites_agent.speech import vad
    from ites_agent.speech.recognizers import make_recognizer

    video = ground_truth["place"]
    file = demos_dir / video["file"]
    session = Session.create(tmp_path / "s", Inputs(video=str(file)))
    speech = vad.speech_intervals(media.read_audio(file, 16000), 16000)
    for i, st in enumerate(video["steps"]):
        session.state.segments.append(SegmentRecord(
            index=i + 1, start_frame=st["pause_start"], end_frame=st["pause_end"],
            start_s=st["pause_start"] / 30, end_s=st["pause_end"] / 30,
            pause=(st["pause_start"], st["pause_end"])))
    session.state.fps = 30.0
    session.state.extra["segmentation"] = {"speech": [list(s) for s in speech]}
    settings = Settings()
    recognizer = make_recognizer(settings, purpose="instruction")
    assert stage1.hear_in_context(session, settings, recognizer, lambda *_: None)
    texts = [s.transcript.lower() for s in session.state.segments]
    for text, st in zip(texts, video["steps"], strict=True):
        first_word = st["text"].split()[0].lower()
        assert first_word in text, (st["text"], texts)
        if "spam" in st["text"].lower():
            assert "spam" in text, (st["text"], texts)
    words = session.state.extra["heard_words"]
    assert words["2"]["text"] == session.state.segments[1].transcript
    assert all({"text", "probability", "low"} <= set(x) for x in words["2"]["words"])


def test_unsure_words_only_while_the_transcript_is_the_one_heard():
    heard = Heard([w("Grasp", 0, 1, 0.95), w("the", 1, 1.2, 0.9), w("stem.", 1.2, 1.5, 0.2)])
    extra = {"heard_words": {"3": {"text": heard.text, "words": words_json(heard)}}}
    assert unsure_words(extra, 3, "Grasp the stem.") == ["stem."]
    assert unsure_words(extra, 3, "Grasp the spam.") == []  # corrected since
    assert unsure_words(extra, 4, "Grasp the stem.") == [] and unsure_words({}, 3, "x") == []


class TimedWords:
    """An engine answering each pass with given timed words (what whisper gives, without the
    decoding): the stage-1 logic around the recognizer is what is tested here."""

    name = "timed"

    def __init__(self, passes: list[list[Word]]) -> None:
        self.passes = list(passes)
        self.hints_seen: list[tuple[str, ...]] = []

    def transcribe(self, samples, sample_rate, *, hints=()):
        from ites_agent.speech.recognizers.base import Transcript

        self.hints_seen.append(tuple(hints))
        words = self.passes.pop(0)
        text = " ".join(x.text for x in words)
        return Transcript(text, 0.9, 0.0, len(samples) / sample_rate, self.name, words)


def _session(tmp_path):
    import numpy as np

    from ites_agent import media
    from ites_agent.session import Inputs, SegmentRecord, Session

    wav = tmp_path / "talk.wav"
    media.write_wav(wav, np.zeros(16000 * 15, np.float32), 16000)
    session = Session.create(tmp_path / "s", Inputs(video=str(wav), audio=str(wav)))
    pauses = [(30, 66), (120, 170), (270, 320), (360, 420)]  # 1-2.2 s, 4-5.7 s, 9-10.7, 12-14
    for i, (a, b) in enumerate(pauses):
        session.state.segments.append(SegmentRecord(
            index=i + 1, start_frame=a, end_frame=b, start_s=a / 30, end_s=b / 30, pause=(a, b)))
    session.state.fps = 30.0
    speech = [(1.2, 2.0), (4.6, 5.3), (9.6, 10.3)]  # nobody speaks in the fourth pause
    session.state.extra["segmentation"] = {"speech": [list(s) for s in speech]}
    return session


def _pass1(p_spam: float) -> list[Word]:
    return [w("Grasp", 1.2, 1.5), w("the", 1.5, 1.7), w("spam.", 1.7, 2.0, p_spam),
            w("Pick", 4.6, 4.8), w("up", 4.8, 4.9), w("the", 4.9, 5.0), w("spam.", 5.0, 5.3, p_spam),
            w("Bring", 9.6, 9.9), w("it.", 9.9, 10.3, 0.4)]


def test_second_pass_adds_no_word_without_speech_under_it(tmp_path):
    from ites_agent.pipeline import stage1

    session = _session(tmp_path)
    ghost = [w("Release", 12.2, 12.6), w("the", 12.6, 12.8), w("spam.", 12.8, 13.1)]
    second = [*_pass1(0.95)[:7], w("Bring", 9.6, 9.9), w("the", 9.9, 10.0),
              w("spam.", 10.0, 10.3), *ghost]
    engine = TimedWords([_pass1(0.95), second])
    assert stage1.hear_in_context(session, Settings(), engine, lambda *_: None)
    assert engine.hints_seen == [(), ("spam",)]
    texts = [s.transcript for s in session.state.segments]
    assert texts == ["Grasp the spam.", "Pick up the spam.", "Bring the spam.", ""]
    assert session.state.extra["object_hints"] == ["spam"]
    assert unsure_words(session.state.extra, 3, "Bring the spam.") == []


def test_an_object_heard_unsurely_is_no_hint(tmp_path):
    from ites_agent.pipeline import stage1

    session = _session(tmp_path)
    engine = TimedWords([_pass1(0.3)])  # a second pass would fail: none is scripted
    assert stage1.hear_in_context(session, Settings(), engine, lambda *_: None)
    assert engine.hints_seen == [()]
    assert session.state.extra["object_hints"] == []
    assert unsure_words(session.state.extra, 1, "Grasp the spam.") == ["spam."]
    assert unsure_words(session.state.extra, 3, "Bring it.") == ["it."]


def test_resumed_after_pass_one_hears_nothing_again(tmp_path):
    from ites_agent.pipeline import stage1

    session = _session(tmp_path)
    assert stage1.hear_in_context(session, Settings(), TimedWords([_pass1(0.3)]),
                                  lambda *_: None)
    assert session.state.extra["transcription_pass"] == 1
    before = [s.transcript for s in session.state.segments]
    engine = TimedWords([])  # any pass would fail: nothing is scripted
    assert stage1.hear_in_context(session, Settings(), engine, lambda *_: None)
    assert engine.hints_seen == [] and [s.transcript for s in session.state.segments] == before


def test_a_pause_past_the_end_of_the_audio_gets_no_words():
    speech = [(9.6, 10.3)]
    # audio ends at 10.2 s: the second pause's span is empty (11.0, 10.2), though its end is
    # nearer to "it." than the first span is
    heard, _ = assign_words([w("Bring", 9.6, 9.8), w("it.", 9.9, 10.3)],
                            [(9.0, 9.8), (11.0, 10.2)], speech)
    assert heard[0].text == "Bring it." and heard[1].words == []


def test_a_segment_the_whole_decode_skipped_is_heard_alone(tmp_path):
    import numpy as np

    from ites_agent import media
    from ites_agent.pipeline import stage1

    session = _session(tmp_path)
    seg = session.state.segments[2]
    seg.audio_file = "audio/segment_03.wav"
    media.write_wav(session.path(seg.audio_file), np.zeros(16000, np.float32), 16000)
    skipped = _pass1(0.95)[:7]  # "Bring it." (speech at 9.6-10.3 s) is missing
    engine = TimedWords([skipped, [w("Bring", 0.2, 0.5), w("it.", 0.5, 0.9)], []])
    assert stage1.hear_in_context(session, Settings(), engine, lambda *_: None)
    assert session.state.segments[2].transcript == "Bring it."
    assert session.state.segments[3].transcript == ""  # no speech there: not heard alone
