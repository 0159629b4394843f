"""End of a live turn with voice activity.

The audio is piper speech with silence and a little room noise around it, fed in the 32 ms
chunks a microphone delivers, through the real silero model.
"""

from __future__ import annotations

import numpy as np
import pytest
from speech_support import RATE, quiet_room, spoken

from ites_agent.config import Settings
from ites_agent.speech.listening import TurnListener, chunked, listen

SENTENCES = ["Grasp the cup.", "Pick up the red box and bring it here.", "Yes."]


@pytest.mark.parametrize("text", SENTENCES)
def test_turn_ends_within_0_6_s_of_the_end_of_speech(text: str) -> None:
    clip = spoken(text)
    u = listen(chunked(clip.samples), end_of_turn_s=Settings().asr.end_of_turn_s)
    assert u is not None and u.ended_by == "silence"
    delay = u.detected_s - clip.speech_end_s
    assert 0.0 < delay <= 0.6, f"end of turn {delay:.3f} s after the speech"
    # the utterance holds the whole sentence (pre-roll before the start, nothing cut)
    assert u.start_s <= clip.speech_start_s + 0.05
    assert u.end_s >= clip.speech_end_s - 0.05
    assert len(u.samples) / RATE >= clip.speech_end_s - clip.speech_start_s


def test_no_speech_times_out() -> None:
    assert listen(chunked(quiet_room(3.0)), timeout_s=2.0) is None


def test_long_speech_is_cut_at_max_length() -> None:
    clip = spoken("Pick up the red box and bring it here.")
    u = listen(chunked(clip.samples), max_turn_s=0.8)
    assert u is not None and u.ended_by == "max_length"
    assert u.end_s - u.start_s == pytest.approx(0.8, abs=0.05)


def test_stream_ending_mid_speech_keeps_what_was_said() -> None:
    clip = spoken("Pick up the red box and bring it here.", after_s=0.0)
    cut = clip.samples[: int((clip.speech_end_s - 0.3) * RATE)]
    u = listen(chunked(cut))
    assert u is not None and u.ended_by == "end_of_stream"


def test_without_gating_the_agent_would_hear_itself() -> None:
    """A room where the agent's prompt reaches the microphone before the user speaks: a
    listener that is not echo-gated takes the agent's own voice as the first turn (the voice
    loop's gating is tested in test_voice_loop.py)."""
    prompt = spoken("Tell me the next step.", before_s=0.0, after_s=0.0).samples
    room = np.concatenate([prompt, spoken("Grasp the cup.").samples])
    u = listen(chunked(room))
    assert u is not None and u.start_s < 0.3  # starts at the agent's prompt


def test_listener_resets_between_turns() -> None:
    turn = TurnListener()
    first = listen(chunked(spoken("Yes.").samples), listener=turn)
    second = listen(chunked(spoken("No.").samples), listener=turn)
    assert first is not None and second is not None
    assert second.start_s == pytest.approx(first.start_s, abs=0.1)  # clock restarted


def test_real_instructions_end_their_turns_promptly(demos_dir, ground_truth) -> None:
    """place.webm streamed like a microphone: each spoken instruction is one turn, decided
    within 0.65 s of its annotated end (the annotation has 33 ms steps)."""
    from ites_agent.media import read_audio

    audio = read_audio(demos_dir / "place.webm", RATE)
    turn = TurnListener(end_of_turn_s=Settings().asr.end_of_turn_s)
    ends, offset = [], 0.0
    for chunk in chunked(audio):
        u = turn.feed(chunk)
        if u is not None:
            ends.append((offset + u.end_s, offset + u.detected_s))
            offset += u.detected_s
            turn.reset()
    steps = ground_truth["place"]["steps"]
    assert len(ends) == len(steps)
    for step, (_, detected) in zip(steps, ends, strict=True):
        spoken_end = (step["speech_end"] + 1) / 30
        assert 0.0 < detected - spoken_end <= 0.65, step["text"]


def test_one_end_of_turn_setting_for_every_listener(tmp_path) -> None:
    """Replies, push-to-talk and the live teacher's instructions (all through the voice
    loop's ear) end a turn by the same detector and the same `asr.end_of_turn_s`: on piper speech a longer setting decides the
    end that much later."""
    from ites_agent.speech.listening import turn_vad
    from ites_agent.voice.turns import Ear

    clip = spoken("Pick up the red box and bring it here.")
    delays = {}
    for end_of_turn_s in (0.25, 0.5):
        settings = Settings()
        settings.asr.end_of_turn_s = end_of_turn_s
        u = listen(chunked(clip.samples), listener=TurnListener.from_settings(settings))
        assert u is not None and u.ended_by == "silence"
        delays[end_of_turn_s] = u.detected_s - clip.speech_end_s
        ear = Ear(settings)  # the voice loop's ear, pulled (the app) or pushed (live)
        assert ear.listener.vad.stop_s == end_of_turn_s
    assert 0.0 < delays[0.25] <= 0.6
    assert delays[0.5] - delays[0.25] == pytest.approx(0.25, abs=0.07)
    vad = turn_vad(0.25)
    assert (vad.stop_s, vad.start_s, vad.release) == (0.25, 0.15, vad.threshold)


@pytest.mark.parametrize("text", ["Pick up the red box and bring it here.", "Yes."])
def test_a_pending_turn_holds_the_samples_the_turn_ends_with(text: str) -> None:
    """While the end of a turn is waited for, `pending` already gives the turn as it will
    be cut (the voice loop starts hearing it then): the very same samples."""
    listener = TurnListener(end_of_turn_s=Settings().asr.end_of_turn_s)
    pending, turn = [], None
    for chunk in chunked(spoken(text).samples):
        turn = listener.feed(chunk)
        if turn is not None:
            break
        ahead = listener.pending()
        if ahead is not None:
            pending.append(ahead)
    assert turn is not None and turn.ended_by == "silence"
    last = [p for p in pending if p.end_s == turn.end_s]
    assert last and all(np.array_equal(p.samples, turn.samples) for p in last)
    assert last[0].detected_s < turn.detected_s  # known before the turn was decided
