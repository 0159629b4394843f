"""Live teaching: a real demonstration played in real time as the camera and microphone drives
the stop detector, the recognizer and the dialogue, and is recorded; plus the driver's parts."""

from __future__ import annotations

import pytest
from capture_support import write_video

from ites_agent.capture.files import FileSource
from ites_agent.config import Settings
from ites_agent.drivers.live import (
    Ended,
    Heard,
    LiveTeaching,
    Prompted,
    SegmentCut,
    StopSeen,
    _is_finish,
)
from ites_agent.session import Session


def quiet_settings() -> Settings:
    settings = Settings()
    settings.tts.engine = "none"
    return settings


def test_finish_phrases_are_those_of_the_dialogue():
    from ites_agent.dialogue.prompts import Prompts

    class Manager:
        prompts = Prompts.load()

    class NoPhrases:
        prompts = None

    assert _is_finish("That's all.", Manager())
    assert _is_finish("I'm done", Manager())
    assert not _is_finish("Grasp the spam.", Manager())
    assert not _is_finish("", Manager())
    assert not _is_finish("that's all", NoPhrases())


def test_the_key_ends_a_demonstration_and_hands_over_to_review(tmp_path):
    """A silent synthetic clip played flat out; the app's key ends it after 40 frames."""
    video = write_video(tmp_path / "clip.avi", 90)
    session = Session.create(tmp_path / "session")
    src = FileSource(video, realtime=False)
    seen = []
    live: LiveTeaching

    def on_event(event):
        seen.append(event)
        if isinstance(event, StopSeen) or len(seen) > 3:
            live.finish()

    live = LiveTeaching(src, session, settings=quiet_settings(), on_event=on_event)
    with src:
        result = live.run()
    assert result.reason == "key"
    assert result.of(Ended)[0].reason == "key"
    assert result.manager.phase == "review"
    assert type(result.pending[0]).__name__ == "Show"
    assert result.recording is not None and result.recording.n_frames == result.n_frames
    assert Session.open(session.root).state.inputs.video == str(result.recording.video.resolve())


@pytest.mark.demos
def test_an_instruction_heard_in_the_last_pause_is_a_segment_when_the_key_ends_there(
        demos_dir, tmp_path):
    """ctrl+f right after "Got it: Grasp", the hand still resting in that pause: the open
    still stretch at the end is no stop to the detector, but the instruction the agent
    acknowledged in it is not lost. It starts a last segment the review shows (CI on a loaded
    machine pressed the key there and found one segment in the review)."""
    session = Session.create(tmp_path / "session")
    src = FileSource(demos_dir / "place.webm", realtime=False, stop_s=13.0)
    live: LiveTeaching
    moved = []

    def on_event(event):
        if type(event).__name__ == "MoveSeen":
            moved.append(event.pause_no)
        if isinstance(event, Heard) and "grasp" in event.text.lower():
            assert event.pause_no not in moved  # heard while the hand rests in that pause
            live.finish()

    live = LiveTeaching(src, session, settings=quiet_settings(), on_event=on_event)
    with src:
        result = live.run()
    assert result.reason == "key"
    segments = session.state.segments
    assert len(segments) == 2
    assert "grasp" in (segments[1].transcript or "").lower()
    assert segments[0].end_frame == segments[1].start_frame < segments[1].end_frame
    assert session.state.stops == [segments[0].end_frame]


class SlowDetector:
    """The streaming stop detector behind a slow machine: each frame costs `cost_s` more."""

    def __init__(self, cost_s: float, shape) -> None:
        from ites_agent.perception.streaming import StreamingStopDetector

        self.inner = StreamingStopDetector(30.0, shape)
        self.cost_s = cost_s
        self.meter = self.inner.meter

    def push(self, frame):
        import time

        time.sleep(self.cost_s)
        return self.inner.push(frame)

    def push_value(self, value):
        return self.inner.push_value(value)


@pytest.mark.parametrize("lossless", [True, False])
def test_a_driver_too_slow_for_the_replay_makes_it_wait_or_loses_frames(tmp_path, lossless):
    """60 frames at 30 Hz into a driver that needs 0.1 s a frame (a third of real speed):
    a replay paced by its reader loses none, and every frame taken says how late it was on
    the camera's clock; played as a camera, frames are lost and the detector is told of the
    gap. Only lower bounds: a loaded machine makes the driver slower still, never faster."""
    video = write_video(tmp_path / "clip.avi", 60)
    src = FileSource(video, realtime=True, buffer_frames=4, lossless=lossless)
    with src:
        live = LiveTeaching(src, Session.create(tmp_path / "session"), settings=quiet_settings(),
                            record=False,
                            detector=SlowDetector(0.1, (src.frame_size[1], src.frame_size[0], 3)))
        result = live.run()
    assert len(result.lags_s) + result.dropped_frames == 60
    if lossless:
        assert result.dropped_frames == 0 and result.gap_frames == 0
        assert result.lags_s[-1] >= 59 * 0.1 - 59 / 30 - 0.05  # taken ~4 s after its time
    else:
        # how many depends on how fast the source itself decodes on a loaded machine (19 of 60
        # in a fresh-clone run); that frames are lost, and the detector told, does not
        assert result.dropped_frames > 0 and result.gap_frames > 0


@pytest.fixture(scope="module")
def live_place(demos_dir, tmp_path_factory):
    """The first 13 s of `place` (the opening, "grasp" and "pick up" pauses) in real time."""
    session = Session.create(tmp_path_factory.mktemp("live") / "session")
    # lossless: paced like a camera, but waiting for a machine too loaded to keep up, so what
    # is prompted and heard does not depend on the load of the machine running the tests
    src = FileSource(demos_dir / "place.webm", realtime=True, stop_s=13.0, lossless=True)
    live = LiveTeaching(src, session, settings=quiet_settings())
    with src:
        result = live.run()
    return result


def test_live_session_prompts_at_each_stop(live_place, ground_truth):
    steps = ground_truth["place"]["steps"]
    prompts = live_place.of(Prompted)
    assert prompts[0].key == "prompt_first_step"
    for step in steps[1:3]:  # "Grasp the spam." (pause from frame 120), "Pick up..." (266)
        start = step["pause_start"] / 30
        near = [p for p in prompts if p.key == "prompt_step" and start - 0.5 <= p.t_s <= start + 1.0]
        assert near, f"no prompt within 1 s of the stop at frame {step['pause_start']}"


def test_live_session_hears_each_instruction_in_its_pause(live_place, ground_truth):
    steps = ground_truth["place"]["steps"]
    heard = live_place.of(Heard)
    for step in steps[:3]:
        a, b = step["speech_start"] / 30, step["speech_end"] / 30
        match = [h for h in heard if h.start_s < b and h.end_s > a]
        assert match, f"nothing heard while {step['text']!r} was said"
        assert match[0].text and match[0].engine.startswith("whisper")


def test_live_session_cuts_segments_with_their_instructions(live_place, ground_truth):
    steps = ground_truth["place"]["steps"]
    segments = live_place.session.state.segments
    assert len(live_place.of(SegmentCut)) >= 3
    first, second = segments[0], segments[1]
    assert first.start_frame == 0 and first.pause[0] == 0  # the opening stretch holds step 1
    grasp = steps[1]
    assert grasp["pause_start"] <= first.end_frame <= grasp["pause_end"]
    assert first.transcript and second.transcript
    assert (live_place.session.root / first.audio_file).is_file()
    assert live_place.session.state.stage == "transcribed"


def test_live_session_is_recorded_and_handed_to_review(live_place):
    from ites_agent.capture.recorder import open_recording
    from ites_agent.media import read_audio

    assert live_place.reason == "source ended"
    assert live_place.manager.phase == "review"
    assert type(live_place.pending[0]).__name__ == "Show"
    recording = open_recording(live_place.session.root)
    assert recording.n_frames == 390  # every slot of 13 s, whatever the machine dropped
    audio = read_audio(recording.audio, 16000)
    assert len(audio) == pytest.approx(13.0 * 16000, abs=32)
    again = Session.open(live_place.session.root)
    assert again.state.n_frames == 390 and again.state.inputs.audio
    said = [t.text for t in live_place.manager.turns if t.speaker == "agent"]
    assert any(text.startswith("Got it") for text in said)  # read back what it heard
