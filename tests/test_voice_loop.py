"""The one voice loop: echo gating, barge-in (and what must not barge in), hearing in context,
and a misheard WAV reply of a script read back instead of carried out. Echo gating and
barge-in run through both the app's path (the loop reads its room) and the live driver's
(the driver pushes its microphone into its loop), with identical results: one implementation.

The room is a recording the loop reads while the agent speaks, as a microphone would be read:
piper speech (deterministic) for the user, the agent's own synthesized voice where an echo is
tested, seeded noise for the rest. The recognizers are the real ones.
"""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from dialogue_support import RealRecognitionExecutor, make_session
from speech_support import RATE, quiet_room, speaker, spoken

from ites_agent import media
from ites_agent.capture.base import AudioChunk
from ites_agent.config import load_settings
from ites_agent.dialogue.actions import Expect, Listen
from ites_agent.drivers.live import LiveTeaching
from ites_agent.drivers.script import Reply, read_dialogue_log, run_script
from ites_agent.speech.audio import resample
from ites_agent.speech.listening import chunked
from ites_agent.voice.dispatch import Dispatcher, ignore
from ites_agent.voice.events import Answered, BargedIn, NotABargeIn
from ites_agent.voice.hearing import Hearing, rescore
from ites_agent.voice.loop import VoiceLoop, is_echo
from ites_agent.voice.sources import Recording

pytestmark = pytest.mark.slow

READBACK = ("Segment 2, 1.0 to 2.0 seconds: Grasp the spam. Segment 3, 2.0 to 3.0 seconds: "
            "Pick up the spam. Segment 4, 3.0 to 4.0 seconds: Bring the spam to the shelf.")
QUESTION = Listen("command", "Segment 1: no instruction was spoken. Shall I leave it out?",
                  "q_ignore", ("spam",), Expect(7, ("yesno",), ("grasping",), ("spam",)))


@pytest.fixture(scope="module")
def settings():
    s = load_settings()
    s.asr.command_engine = "pocketsphinx"
    return s


@pytest.fixture(scope="module")
def hearing(settings):
    return Hearing(settings)


def agent_voice(text: str) -> np.ndarray:
    samples, rate = speaker().synthesize(text)
    return resample(samples, rate)


def room(length_s: float, *parts: tuple[float, np.ndarray]) -> np.ndarray:
    """`length_s` of quiet room with each (start_s, audio) mixed in."""
    x = quiet_room(length_s).copy()
    for start, audio in parts:
        a = int(start * RATE)
        x[a:a + len(audio)] += audio[: len(x) - a]
    return x


def loop_over(samples, hearing, settings, events) -> VoiceLoop:
    loop = VoiceLoop(Recording(samples), hearing, speaker=speaker(), settings=settings,
                     on_event=events.append)
    loop.context = QUESTION
    return loop


# -- one implementation for the app and the live driver ---------------------------------------
# The push path is the live driver's own loop (`LiveTeaching.voice_loop`, its turns and speech
# on/off wired to the driver), its audio pushed from the test's thread in step with the voice:
# one 32 ms chunk each time the voice waits for the room, as the pull loop reads one chunk at
# a time, so both paths see the same audio at the same points and must give the same results.

def pulled(samples, hearing, settings, events=None) -> VoiceLoop:
    """The app's path: the loop reads the room itself."""
    return loop_over(samples, hearing, settings, [] if events is None else events)


def live_driver(hearing, settings) -> tuple[LiveTeaching, VoiceLoop]:
    """The live driver's path: its own push-mode loop, beside a loudspeaker."""
    camera = SimpleNamespace(live=True, name="test", sample_rate=RATE)
    live = LiveTeaching(camera, None, settings=settings, speaker=speaker(),
                        gate_own_voice=True, record=False)
    live._hearing = hearing  # the engines already loaded for the pull path (same settings)
    loop = live.voice_loop()
    loop.context = QUESTION
    return live, loop


def say_while_pushing(loop: VoiceLoop, samples: np.ndarray, text: str):
    """`loop.say(text)` in a thread while this thread pushes the room in step with it (a
    chunk when the voice waits for the room, none while it synthesizes), then the rest."""
    said: list = []
    voice = threading.Thread(target=lambda: said.append(loop.say(text)))
    voice.start()
    deadline = time.monotonic() + 600  # a hang fails the test instead of blocking the run
    for i, chunk in enumerate(chunked(samples)):
        while voice.is_alive() and not loop.ear.waiting:
            assert time.monotonic() < deadline, "the voice never waited for the room"
            time.sleep(0.001)
        loop.push(chunk, RATE, i * 512 / RATE)
    voice.join()
    return said[0]


def test_one_ear_gates_the_agents_voice_for_the_app_and_the_live_driver(hearing, settings):
    """Half-duplex on both paths: the agent's prompt comes back through the room, loud; the
    one turn heard is the user's, with the very same samples on both paths, and the live
    driver's stop detector is told of the user's speech only."""
    prompt = "Tell me the next step, then show it."
    echo = 0.6 * agent_voice(prompt)
    user = spoken("Grasp the cup.", before_s=0.0, after_s=1.0)
    start = len(echo) / RATE + 0.8
    samples = room(start + 4.0, (0.0, echo), (start, user.samples))

    events: list = []
    app = pulled(samples, hearing, settings, events)
    assert app.say(prompt) is None
    assert not any(isinstance(e, BargedIn) for e in events)
    app_turn = app.listen()

    live, loop = live_driver(hearing, settings)
    assert say_while_pushing(loop, samples, prompt) is None
    loop.close()
    live_turns = live._turns
    assert app_turn is not None and len(live_turns) == 1
    assert app_turn.start_s >= start - 0.6  # the user's words, not the echo
    assert (live_turns[0].start_s, live_turns[0].end_s) == (app_turn.start_s, app_turn.end_s)
    assert np.array_equal(live_turns[0].samples, app_turn.samples)
    assert hearing.hear(app_turn.samples, QUESTION).text.lower().startswith("grasp the cup")
    assert [a for a, _ in live._speech_all] == [app_turn.start_s]


def test_one_ear_hears_a_barge_in_for_the_app_and_the_live_driver(hearing, settings):
    """A spoken command cuts a long read-back short on both paths, heard the same."""
    duration = len(agent_voice(READBACK)) / RATE
    command = spoken("ignore segment three", before_s=0.0, after_s=0.0).samples
    samples = room(duration + 3.0, (1.5, command))
    events: list = []
    app = pulled(samples, hearing, settings, events)
    barged = app.say(READBACK)
    _, loop = live_driver(hearing, settings)
    pushed = say_while_pushing(loop, samples, READBACK)
    loop.close()
    assert barged is not None and "segment three" in barged.text.lower()
    assert pushed is not None and (pushed.text, pushed.confidence) == (barged.text,
                                                                       barged.confidence)
    assert [type(e) for e in events if isinstance(e, (BargedIn, NotABargeIn))] == [BargedIn]
    assert app.time_s < duration - 1.0  # cut short, not read to the end


def test_the_live_driver_hands_its_microphone_to_the_voice_loop(hearing, settings):
    """The driver's audio goes through the loop's ear on the recording's clock: a turn
    spoken before any prompt is kept for the `Listen` of its pause."""
    live, loop = live_driver(hearing, settings)
    live._audio_on, live._first_t = True, 10.0  # the first frame came at source time 10 s
    clip = spoken("Pick up the red box.")
    for i, chunk in enumerate(chunked(clip.samples)):
        live._on_audio(AudioChunk(10.0 + i * 512 / RATE, chunk, RATE))
    assert len(live._turns) == 1
    turn = live._turns[0]
    assert turn.start_s == pytest.approx(clip.speech_start_s, abs=0.25)
    assert [a for a, _ in live._speech_all] == [turn.start_s]


@pytest.mark.parametrize("sound", ["okay", "mhm", "cough"])
def test_a_backchannel_a_cough_or_noise_does_not_interrupt(hearing, settings, sound):
    duration = len(agent_voice(READBACK)) / RATE
    if sound == "cough":  # a burst of loud broadband noise, a third of a second
        rng = np.random.default_rng(7)
        burst = (rng.normal(0, 0.25, int(0.35 * RATE)) * np.hanning(int(0.35 * RATE)))
        audio = burst.astype(np.float32)
    else:
        audio = spoken(sound, before_s=0.0, after_s=0.0).samples
    events: list = []
    loop = loop_over(room(duration + 3.0, (1.5, audio)), hearing, settings, events)
    assert loop.say(READBACK) is None
    assert loop.time_s >= duration  # read to the end
    assert not any(isinstance(e, BargedIn) for e in events)


def test_echo_and_backchannel_rules():
    assert is_echo("Segment 2: grasp the spam.", READBACK)
    assert not is_echo("ignore segment five", READBACK)


def test_context_rules_out_a_segment_that_does_not_exist():
    from ites_agent.language.intents import parse_intent

    ranked = rescore([("Ignore segment nine.", 0.9), ("Ignore segment five.", 0.6)],
                     Expect(segments=7), parse_intent)
    assert ranked[0].text == "Ignore segment five."
    drawer = rescore([("Segment 3 says close the door.", 0.8),
                      ("Segment 3 says close the drawer.", 0.75)],
                     Expect(segments=7, words=("drawer",)), parse_intent)
    assert drawer[0].text.endswith("drawer.")
    # a word foreign to the scene, where an object is named, is tried as the scene's object;
    # a number word the recognizer lost its first sound of, as the number (read back: lower)
    stamp = rescore([("Segment four says put down the stamp.", 0.6)],
                    Expect(segments=7, words=("spam",)), parse_intent)
    assert stamp[0].text == "Segment four says put down the spam."
    assert stamp[0].confidence < 0.6
    five = rescore([("Ignore segment ive.", 0.5)], Expect(segments=7), parse_intent)
    assert five[0].text == "Ignore segment five."
    new_verb = rescore([("No, it says grab the mug.", 0.9)],
                       Expect(segments=7, words=("grasp", "spam")), parse_intent)
    assert new_verb[0].text == "No, it says grab the mug."


def test_a_misheard_wav_reply_is_read_back_not_carried_out(tmp_path, settings, hearing):
    """A script's WAV reply drowned in noise (-5 dB): heard without certainty, it is read
    back ("Did you mean ...?"); the typed "no" drops it, so nothing changes."""
    clip = spoken("ignore segment three").samples
    noise = np.random.default_rng(3).normal(0, np.sqrt(np.mean(clip ** 2) * 10 ** 0.5),
                                            len(clip)).astype(np.float32)
    wav = media.write_wav(tmp_path / "noisy.wav", clip + noise, RATE)
    session = make_session(tmp_path / "s")
    before = list(session.state.decisions)
    from ites_agent.drivers.script import ScriptedAnswers

    replies = [Reply(wav=wav), Reply(say="no")]
    result = run_script(session, replies, output=tmp_path / "out.json", settings=settings,
                        execute=RealRecognitionExecutor(session),
                        answers=ScriptedAnswers(replies, settings, hearing))
    assert result.code == 3  # the replies ran out at the question it went back to
    assert session.state.decisions == before
    user = [line for line in read_dialogue_log(tmp_path / "out.dialogue.jsonl")
            if line["speaker"] == "user"]
    assert user[0]["confirmation"] == "asked" and user[0]["confidence"] < 0.7
    assert user[0]["source"].endswith("noisy.wav") and user[0]["engine"].startswith("whisper")
    assert user[1]["confirmation"] == "cancelled"


def test_actions_are_dispatched_by_type_and_an_unknown_one_is_an_error():
    from ites_agent.dialogue.actions import Action, Say, Show

    class Loud(Say):
        pass

    said: list[str] = []
    dispatch = Dispatcher({Say: lambda a: said.append(a.text), Show: ignore})
    dispatch(Loud("hello"))  # a subclass is carried out as its parent
    dispatch(Show("review"))
    assert said == ["hello"]
    with pytest.raises(TypeError, match="no handler for the action Action"):
        dispatch(Action())


class KeptPlayer:
    """A player that keeps what it was given to play (a `voice.output.Player`)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []

    def start(self, samples, sample_rate) -> None:
        self.calls.append(("start", len(samples)))

    def then(self, samples, sample_rate) -> None:
        self.calls.append(("then", len(samples)))

    def stop(self) -> None:
        self.calls.append(("stop", 0))


def test_the_answer_starts_with_its_first_piece_and_its_latency_adds_up(hearing, settings):
    """The first clause plays as soon as it is synthesized, the rest is queued after it; the
    answer's latency is the sum of its parts (end of turn, recognizing, deciding,
    synthesizing the first piece), reported once."""
    events: list = []
    player = KeptPlayer()
    loop = VoiceLoop(Recording(spoken("ignore segment three").samples, room=False), hearing,
                     speaker=speaker(), player=player, settings=settings,
                     on_event=events.append)
    heard = loop.hear(QUESTION)
    assert heard is not None and "three" in heard.text.lower()
    loop.say("Did you mean: leave segment 3 out? Say yes or no.")
    loop.say("Tell me the next step.")  # no turn heard before it: no second latency
    assert [kind for kind, _ in player.calls] == ["start", "then", "then", "start"]
    answered = [e for e in events if isinstance(e, Answered)]
    assert len(answered) == 1 and loop.latencies == [answered[0].latency_s]
    parts = (answered[0].end_of_turn_s, answered[0].recognize_s, answered[0].decide_s,
             answered[0].synthesize_s)
    assert all(p >= 0 for p in parts)
    assert sum(parts) == pytest.approx(answered[0].latency_s, abs=1e-6)


def test_warming_up_hears_later_replies_as_a_cold_start_would(settings):
    """`warm` loads and runs every engine in the background; a reply heard afterwards is
    heard exactly as by engines that were never warmed."""
    clip = spoken("merge two and three").samples
    cold = Hearing(settings).hear(clip, QUESTION)
    warmed = Hearing(settings)
    loop = VoiceLoop(Recording(clip), warmed, speaker=speaker(), settings=settings)
    thread = loop.warm()
    assert thread is not None
    thread.join()
    assert {"command", "free"} <= set(warmed._made)
    again = warmed.hear(clip, QUESTION)
    assert (again.text, again.confidence, again.engine) == (cold.text, cold.confidence,
                                                            cold.engine)


def test_hearing_ahead_hears_what_hearing_after_the_turn_hears(hearing, settings):
    """The hearing begun during the end-of-turn wait is of the turn's very samples."""
    clip = spoken("merge two and three").samples
    got = []
    for ahead in (True, False):
        loop = VoiceLoop(Recording(clip, room=False), hearing, settings=settings,
                         hear_ahead=ahead)
        heard = loop.hear(QUESTION)
        assert heard is not None
        got.append((heard.text, heard.confidence, heard.engine, heard.alternatives))
    assert got[0] == got[1] and "three" in got[0][0].lower()
