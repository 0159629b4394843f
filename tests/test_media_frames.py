"""The frame store: each frame decoded once, forward decoding, a bounded cache, exact indices."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from ites_agent import media
from ites_agent.errors import MediaError
from ites_agent.perception.graphs import GraphPool

N_FRAMES = 40
SIZE = (64, 48)


@pytest.fixture(scope="module")
def numbered_video(tmp_path_factory) -> Path:
    """A video whose frame k is a flat grey of level 5 k (MJPG keeps it within a few levels)."""
    path = tmp_path_factory.mktemp("frames") / "numbered.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, SIZE)
    for k in range(N_FRAMES):
        writer.write(np.full((SIZE[1], SIZE[0], 3), 5 * k, np.uint8))
    writer.release()
    return path


def level(frame: np.ndarray) -> int:
    return int(round(float(frame.mean()) / 5))


def test_frames_come_back_at_their_index(numbered_video):
    store = media.FrameStore(numbered_video)
    got = store.read([30, 3, 17])
    assert sorted(got) == [3, 17, 30]
    assert {i: level(f) for i, f in got.items()} == {3: 3, 17: 17, 30: 30}


def test_a_frame_is_decoded_once_and_reading_goes_forward(numbered_video):
    store = media.FrameStore(numbered_video)
    store.read([10])
    assert store.decoded == 11
    store.read([5, 10])  # held: frames on the way were kept
    assert store.decoded == 11
    store.read([20])  # forward from where it stopped, not from the start
    assert store.decoded == 21


def test_a_full_store_keeps_the_frames_asked_for_and_seeks_back_for_dropped_ones(numbered_video):
    one = media.FrameStore(numbered_video).read([0])[0].nbytes
    store = media.FrameStore(numbered_video, max_bytes=3 * one)
    got = store.read([2, 25, 30])
    assert {i: level(f) for i, f in got.items()} == {2: 2, 25: 25, 30: 30}
    assert store.decoded == 31
    store.read([35])  # forward again (31-35); the least recently used frame, 2, makes room
    assert store.decoded == 36
    again = store.read([2])  # no longer held, and behind: from the key frame seen at 2
    assert level(again[2]) == 2
    assert store.decoded == 37 and store.seeks == 1


@pytest.mark.parametrize("cursors", [1, media.FrameStore.CURSORS])
def test_frames_after_a_seek_are_the_sequential_decode_s_byte_for_byte(tmp_path, cursors):
    """Key frames every 10 frames (x264): reads far apart and backwards seek (with one
    decoder; with several a new one starts instead of some seeks), and every frame equals
    OpenCV's full decode at the same index."""
    import av

    path = tmp_path / "keys.mkv"
    with av.open(str(path), "w") as out:
        vs = out.add_stream("libx264", rate=30)
        vs.width, vs.height, vs.pix_fmt = 64, 48, "yuv420p"
        vs.options = {"g": "10", "keyint_min": "10", "bf": "2"}
        rng = np.random.default_rng(0)
        for k in range(120):
            img = np.full((48, 64, 3), 2 * k, np.uint8) + rng.integers(0, 20, (48, 64, 3),
                                                                        dtype=np.uint8)
            for packet in vs.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                out.mux(packet)
        for packet in vs.encode(None):
            out.mux(packet)
    full = dict(media.iter_frames(path))
    store = media.FrameStore(path, max_bytes=4 * full[0].nbytes)
    store.CURSORS = cursors
    order = [[119], [5, 6], [100], [33], [118, 2], [71, 72, 73], [11]]
    for idx in order:
        got = store.read(idx)
        assert sorted(got) == sorted(idx)
        for i, frame in got.items():
            assert np.array_equal(frame, full[i]), i
    assert store.seeks >= (3 if cursors == 1 else 1)
    assert store.decoded < 3 * len(full)


def test_readers_going_forward_in_turn_each_keep_their_decoder(tmp_path):
    """Two readers walking forward through different parts of a video, in turn (as the hands'
    threads do), each continue their own decoder: every frame is decoded about once, where
    one shared decoder seeked back at every turn; the frames are the full decode's."""
    import av

    path = tmp_path / "keys.mkv"
    with av.open(str(path), "w") as out:
        vs = out.add_stream("libx264", rate=30)
        vs.width, vs.height, vs.pix_fmt = 64, 48, "yuv420p"
        vs.options = {"g": "30", "keyint_min": "30"}
        for k in range(200):
            img = np.full((48, 64, 3), k, np.uint8)
            for packet in vs.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                out.mux(packet)
        for packet in vs.encode(None):
            out.mux(packet)
    full = dict(media.iter_frames(path))
    def walk(store: media.FrameStore) -> int:
        store.read([199])  # a first pass learns where the key frames are
        for k in range(0, 100, 5):
            for i in (k, 100 + k):
                assert np.array_equal(store.read([i])[i], full[i]), i
        return store.decoded - 200

    store = media.FrameStore(path, max_bytes=2 * full[0].nbytes)
    walked = walk(store)
    assert walked <= 200 + 30  # each reader's part once, from the key frame before it
    one = media.FrameStore(path, max_bytes=2 * full[0].nbytes)
    one.CURSORS = 1
    assert walk(one) > 2 * walked


def test_concurrent_readers_get_the_full_decode_s_frames(numbered_video):
    """Four threads reading overlapping frames at once get each frame at its index."""
    store = media.FrameStore(numbered_video)
    errors: list[str] = []

    def reader(offset: int) -> None:
        for i in range(offset, N_FRAMES, 4):
            got = store.read([i, N_FRAMES - 1 - i])
            if level(got[i]) != i or level(got[N_FRAMES - 1 - i]) != N_FRAMES - 1 - i:
                errors.append(f"frame {i}")

    threads = [threading.Thread(target=reader, args=(k,)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors


def test_frames_past_the_end_are_left_out(numbered_video):
    store = media.FrameStore(numbered_video)
    assert sorted(store.read([N_FRAMES - 1, N_FRAMES, N_FRAMES + 50])) == [N_FRAMES - 1]
    decoded = store.decoded
    assert store.read([N_FRAMES + 3]) == {}  # the end is known now: nothing decoded
    assert store.decoded == decoded


def test_shared_frames_are_read_only(numbered_video):
    frame = media.read_frames(numbered_video, [4])[4]
    with pytest.raises(ValueError):
        frame[0, 0, 0] = 1


def test_one_store_per_file_and_a_clear_error_for_a_missing_one(numbered_video, tmp_path):
    assert media.frame_store(numbered_video) is media.frame_store(numbered_video)
    with pytest.raises(MediaError, match="nothing.avi: file not found"):
        media.read_frames(tmp_path / "nothing.avi", [0])


def test_a_file_that_is_no_video_names_itself(tmp_path):
    bad = tmp_path / "bad.webm"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(MediaError, match="bad.webm"):
        media.read_frames(bad, [0])


def test_probe_is_remembered_until_the_file_changes(tmp_path):
    path = tmp_path / "v.avi"
    for n in (5, 9):
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, SIZE)
        for _ in range(n):
            writer.write(np.zeros((SIZE[1], SIZE[0], 3), np.uint8))
        writer.release()
        assert media.probe_video(path).n_frames == n


def test_graph_pool_lends_each_concurrent_caller_its_own_instance():
    made: list[object] = []
    pool = GraphPool(lambda: made.append(object()) or made[-1], size=2)
    inside = threading.Barrier(2, timeout=5)
    held: list[object] = []

    def borrow() -> None:
        with pool.lend() as item:
            held.append(item)
            inside.wait()  # both are inside at once: two instances exist

    threads = [threading.Thread(target=borrow) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(made) == 2 and set(map(id, held)) == set(map(id, made))
    with pool.lend() as again:  # reused, not made anew
        assert again in made
    assert pool.made == 2


def test_graph_pool_makes_no_more_than_its_size():
    pool = GraphPool(object, size=1)
    order: list[str] = []

    def second() -> None:
        with pool.lend():
            order.append("second")

    with pool.lend():
        t = threading.Thread(target=second)
        t.start()
        time.sleep(0.1)
        order.append("first done")
    t.join(timeout=5)
    assert order == ["first done", "second"] and pool.made == 1


def test_the_speech_check_agrees_with_the_whole_recording(demos_dir):
    """`media_checks.has_speech` looks at the first seconds first; its answer is the whole
    recording's: speech said only after them is found, hiss alone is not speech."""
    from ites_agent.media_checks import SPEECH_LOOK_S, has_speech
    from ites_agent.speech.vad import speech_intervals

    rate = 16000
    samples = media.read_audio(demos_dir / "throw.webm", rate)
    late = samples.copy()
    first = speech_intervals(samples, rate)[0][0]
    late[:int((first + SPEECH_LOOK_S) * rate)] = 0.0  # nothing said in the first seconds
    hiss = np.random.default_rng(0).normal(0, 0.01, len(samples)).astype(np.float32)
    for audio in (samples, late, hiss):
        assert has_speech(audio, rate) == bool(speech_intervals(audio, rate))
    assert has_speech(late, rate) and not has_speech(hiss, rate)


def test_key_frames_read_from_the_packets_are_the_ones_decoding_finds(tmp_path):
    """Key frames every 10 frames with B-frames (x264, packets out of display order): the
    packets' key frames by index equal those a full decode learns, and a new store of the
    probed file starts with them, so its first far read seeks instead of decoding from 0."""
    import av

    path = tmp_path / "keys.mkv"
    with av.open(str(path), "w") as out:
        vs = out.add_stream("libx264", rate=30)
        vs.width, vs.height, vs.pix_fmt = 64, 48, "yuv420p"
        vs.options = {"g": "10", "keyint_min": "10", "bf": "2"}
        for k in range(60):
            img = np.full((48, 64, 3), 3 * k, np.uint8)
            for packet in vs.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                out.mux(packet)
        for packet in vs.encode(None):
            out.mux(packet)
    info = media.probe_video(path)
    learnt = media.FrameStore(path)
    learnt.read([info.n_frames - 1])
    keys = media._key_frames(path.resolve(), info.n_frames)
    assert keys and keys == learnt._keys
    assert media._key_frames(path.resolve(), info.n_frames + 1) == {}  # not one a frame
    store = media.frame_store(path)
    full = dict(media.iter_frames(path))
    assert np.array_equal(store.read([55])[55], full[55])
    assert store.decoded <= 10 and store.seeks == 1


def test_frames_passed_on_the_way_come_back_as_the_full_decode_s(numbered_video):
    """Frames decoded on the way to an asked one are kept as decoded and converted when asked
    for, even after their decoder was closed: no decoding, the full decode's bytes."""
    full = dict(media.iter_frames(numbered_video))
    store = media.FrameStore(numbered_video)
    store.read([30])
    for cursor in store._cursors:
        cursor.release()
    decoded = store.decoded
    got = store.read([3, 17, 29])
    assert store.decoded == decoded
    for i, frame in got.items():
        assert np.array_equal(frame, full[i]), i
        assert not frame.flags.writeable


def test_a_track_read_by_two_threads_at_once_is_decoded_once(tmp_path, monkeypatch):
    """The input checks and the early hearing read the recording's track at the same time:
    the second waits for the first's decode instead of decoding it again."""
    path = media.write_wav(tmp_path / "tone.wav",
                           np.sin(np.arange(16000, dtype=np.float32) / 10.0) * 0.5, 16000)
    calls: list[int] = []
    decode = media._decode_audio

    def slow(p, rate):
        calls.append(rate)
        time.sleep(0.2)
        return decode(p, rate)

    monkeypatch.setattr(media, "_decode_audio", slow)
    ahead = media.read_audio_ahead(path, 16000)
    time.sleep(0.05)
    samples = media.read_audio(path, 16000)
    ahead.join()
    assert calls == [16000] and len(samples) == 16000
    samples[:] = 0.0  # the caller's copy
    assert media.read_audio(path, 16000).any()
