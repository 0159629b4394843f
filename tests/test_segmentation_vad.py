"""Voice activity: the torch-free silero wrapper matches silero's own helper, and the streaming
form reports the same speech live."""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent.speech.vad import (
    SpeechStarted,
    borrowed_vad,
    SpeechStopped,
    StreamingVad,
    speech_intervals,
    to_vad_rate,
)


@pytest.fixture(scope="module")
def shelf_audio(demos_dir):
    from ites_agent.media import read_audio

    return read_audio(demos_dir / "shelf.webm", 16000)


def test_same_intervals_as_silero_get_speech_timestamps(shelf_audio):
    torch = pytest.importorskip("torch")
    import silero_vad

    model = silero_vad.load_silero_vad(onnx=True)
    audio = torch.from_numpy(shelf_audio)
    ref = silero_vad.get_speech_timestamps(audio, model, sampling_rate=16000)
    mine = speech_intervals(shelf_audio, 16000)
    assert [(round(a * 16000), round(b * 16000)) for a, b in mine] == [
        (r["start"], r["end"]) for r in ref
    ]


def test_one_interval_per_instruction(shelf_audio, ground_truth):
    intervals = speech_intervals(shelf_audio, 16000)
    steps = ground_truth["shelf"]["steps"]
    assert len(intervals) == len(steps)
    for (a, b), step in zip(intervals, steps):
        middle = (step["speech_start"] + step["speech_end"]) / 2 / 30.0
        assert a <= middle <= b


def test_streaming_vad_reports_the_same_speech(shelf_audio):
    offline = speech_intervals(shelf_audio, 16000)
    vad = StreamingVad(16000, start_s=0.1, stop_s=0.1)
    events = []
    for i in range(0, len(shelf_audio), 320):  # 20 ms chunks, as a microphone gives them
        events += vad.push(shelf_audio[i : i + 320])
    starts = [e.t for e in events if isinstance(e, SpeechStarted)]
    stops = [e.t for e in events if isinstance(e, SpeechStopped)]
    assert len(starts) == len(stops) == len(offline)
    for (a, b), s, e in zip(offline, starts, stops):
        assert abs(s - a) < 0.1 and abs(e - b) < 0.15


def test_silence_has_no_speech_and_rates_convert():
    assert speech_intervals(np.zeros(16000, np.float32), 16000) == []
    assert speech_intervals(np.zeros(0, np.float32), 16000) == []
    stereo = np.zeros((48000, 2), np.float32)
    assert to_vad_rate(stereo, 48000).shape == (16000,)
    vad = StreamingVad(48000)
    assert vad.push(np.zeros(4800, np.float32)) == [] and not vad.speaking


def test_threads_hearing_at_once_each_step_a_model_of_their_own(shelf_audio):
    """The pipeline hears on one thread while another segments: each borrows its own model
    (one shared state stepped by both gave other speech stretches, so other words)."""
    import threading

    with borrowed_vad() as a, borrowed_vad() as b:
        assert a is not b
    alone = speech_intervals(shelf_audio, 16000)
    results: list = []
    threads = [threading.Thread(target=lambda: results.append(speech_intervals(shelf_audio,
                                                                              16000)))
               for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == [alone] * 3
