"""Pipeline logic that needs no models: proposals, GMR operations, inherited parameters."""

from __future__ import annotations

import numpy as np
import pytest

from ites_agent import editing, pipeline
from ites_agent.language.scene import worth_hearing_again
from ites_agent.language.sequence import operations
from ites_agent.pipeline.stage2 import steps
from ites_agent.config import load_settings
from ites_agent.errors import ItesError, MediaError, TaskModelError
from ites_agent.session import SegmentRecord, Session
from ites_agent.taskmodel import inherit_parameters, new_task


def _session(tmp_path, texts, tasks=None):
    s = Session.create(tmp_path / "s")
    s.state.fps = 30.0
    s.state.segments = [
        SegmentRecord(index=i, start_frame=100 * (i - 1), end_frame=100 * i,
                      start_s=(100 * (i - 1)) / 30, end_s=100 * i / 30, transcript=t,
                      task=(tasks[i - 1] if tasks else None))
        for i, t in enumerate(texts, start=1)
    ]
    s.save()
    return s


def test_proposals_ignore_ends_and_merge_middle(tmp_path):
    s = _session(tmp_path, ["", "Grasp the cup.", None, "Place it.", "release", ""])
    pipeline.propose(s, load_settings())
    props = [seg.proposal for seg in s.state.segments]
    assert props == ["ignore", None, "merge_next", None, None, "ignore"]


def test_proposal_merges_a_sentence_spoken_across_two_pauses(tmp_path):
    s = _session(tmp_path, ["Move your hand here. Grasp", "the juice.", "Pick it up."])
    pipeline.propose(s, load_settings())
    assert [seg.proposal for seg in s.state.segments] == ["merge_next", None, None]


def test_instructions_written_as_one_run_on_sentence_are_not_merged(tmp_path):
    """Whisper hears a long recording whole and may write its instructions as one sentence
    with commas; each part is a step of its own, not a sentence cut by a pause."""
    s = _session(tmp_path, ["Grasp the juice,", "pick up the juice,", "bring it over the tray,",
                            "the juice.", "Release it."])
    pipeline.propose(s, load_settings())
    # "bring it over the tray," | "the juice." is still one sentence over two pauses
    assert [seg.proposal for seg in s.state.segments] == [None, None, "merge_next", None, None]


def test_operations_group_grasp_manipulation_release(tmp_path):
    labels = ["PTG12", "GRASP", "PTG11", "PTG12", "PTG13", "RELEASE", "PTG12",
              "GRASP", "RELEASE", "PTG12"]
    s = _session(tmp_path, ["x."] * len(labels), labels)
    groups = operations([seg.task for seg in steps(s)])
    assert groups == [[0, 1, 2, 3, 4, 5, 6], [7, 8, 9]]


def test_inherited_parameters():
    approach, grasp, pick = new_task("PTG12"), new_task("GRASP"), new_task("PTG11")
    approach.parameters["start_position"].value = [0.1, 0.2, 0.3]
    approach.parameters["end_position"].value = [0.4, 0.5, 0.6]
    grasp.parameters["end_position"].value = [0.7, 0.8, 0.9]
    inherit_parameters([approach, grasp, pick])
    assert grasp.parameters["prepre_grasp_position"].value == [0.1, 0.2, 0.3]
    assert grasp.parameters["start_position"].value == [0.4, 0.5, 0.6]
    assert grasp.parameters["start_position"].source == "inherited"
    assert pick.parameters["start_position"].value == [0.7, 0.8, 0.9]


def test_depth_with_wrong_frame_count(tmp_path):
    f = tmp_path / "depth.npy"
    np.save(f, np.zeros((5, 4, 4), np.uint16))
    with pytest.raises(ItesError, match="depth.npy: 5 depth frames, but the video has 7"):
        pipeline.load_depth(f, 7)
    np.save(f, np.zeros((5, 4), np.uint16))
    with pytest.raises(ItesError, match="frames x height x width"):
        pipeline.load_depth(f, 5)


def test_intrinsics_file(tmp_path):
    f = tmp_path / "k.json"
    f.write_text('{"fx": 600, "fy": 600, "cx": 320, "cy": 180, "width": 640, "height": 360}')
    k = pipeline.load_intrinsics(f, load_settings())
    assert (k.fx, k.width) == (600.0, 640)
    f.write_text('{"fx": 600}')
    with pytest.raises(ItesError, match="k.json: intrinsics need numbers"):
        pipeline.load_intrinsics(f, load_settings())


def test_inputs_checked_before_anything_is_written(tmp_path):
    not_video = tmp_path / "notes.webm"
    not_video.write_text("hello")
    with pytest.raises(MediaError, match="notes.webm"):
        pipeline.open_or_create_session(not_video, session_dir=tmp_path / "s",
                                        settings=load_settings())
    assert not (tmp_path / "s").exists()


def test_hearing_again_skips_clips_with_the_object_or_only_the_hand():
    hints = ["juice"]
    assert not worth_hearing_again("Pick up the juice.", hints)
    assert not worth_hearing_again("Move your hand here.", hints)
    assert worth_hearing_again("Move the youth.", hints)
    assert worth_hearing_again("Place and shoot.", hints)
    assert worth_hearing_again("Move your hand to the shoes.", hints)


def _motion(n_frames: int, dips: list[int]) -> list[float]:
    """A moving hand (1.0) that nearly stops (0.05) for a third of a second at each dip."""
    signal = np.ones(n_frames)
    for d in dips:
        signal[d - 5:d + 5] = 0.05
    return signal.tolist()


def test_two_instructions_are_split_at_the_stop_inside_under_yes(tmp_path):
    from ites_agent import editing

    s = _session(tmp_path, ["Move your hand here.", "Grasp the cup. Pick it up.", "Place it."])
    s.state.extra["segmentation"] = {"signal": _motion(300, [100, 160, 200])}
    s.state.segments[2].state = "merged"  # a merged segment points at its number
    s.state.segments[2].merged_into = 2
    pipeline.propose(s, load_settings())
    seg = s.segment(2)
    assert seg.proposal == "split" and seg.split is not None
    assert abs(seg.split.frame - 160) <= 3
    assert (seg.split.first, seg.split.second) == ("Grasp the cup.", "Pick it up.")
    cut = seg.split.frame
    done = editing.accept_proposals(s)
    assert any(line.startswith("split segment 2") for line in done)
    spans = [(x.index, x.start_frame, x.end_frame, x.transcript) for x in s.state.segments]
    assert spans == [(1, 0, 100, "Move your hand here."), (2, 100, cut, "Grasp the cup."),
                     (3, cut, 200, "Pick it up."), (4, 200, 300, "Place it.")]
    assert s.segment(3).audio_file is None and s.segment(2).task is None
    assert s.segment(4).merged_into == 2  # merged into the first part, which kept number 2
    s.undo()
    assert [x.index for x in s.state.segments] == [1, 2, 3]
    assert s.segment(2).transcript == "Grasp the cup. Pick it up."


def test_no_split_without_a_stop_inside(tmp_path):
    s = _session(tmp_path, ["Grasp the cup. Pick it up."])
    s.state.extra["segmentation"] = {"signal": _motion(100, [])}
    pipeline.propose(s, load_settings())
    seg = s.segment(1)
    assert seg.proposal == "split" and seg.split is None
    assert "no second stop" in seg.proposal_reason
    from ites_agent import editing

    assert editing.accept_proposals(s) == []
    assert len(s.state.segments) == 1


def test_the_scene_object_is_one_named_at_least_twice():
    assert pipeline.scene_objects(["Pick up the juice.", "Move the shoes.", "Move the juice."]) \
        == ["juice"]
    assert pipeline.scene_objects(["Grasp.", "Bring the stem.", "Pick up this time."]) == []
    assert pipeline.scene_objects([None, "", "Move your hand here."]) == []


def test_sequence_warnings_follow_the_task_the_user_set(tmp_path):
    from ites_agent import editing

    s = _session(tmp_path, ["Hmm, that one.", "Place it on the tray.", "Release it."])
    assert any(w.startswith("step 2:") for w in pipeline.recognize_tasks(s, load_settings()))
    editing.set_task(s, 1, "GRASP")
    assert pipeline.recognize_tasks(s, load_settings()) == []
    assert s.segment(1).task == "GRASP"


def test_a_review_that_keeps_no_step_writes_no_task_model(tmp_path):
    """Issue 16: an empty task model with exit 0 reads as success; it is a one-line error."""
    s = _session(tmp_path, ["Grasp the cup.", "Release it."])
    for seg in list(s.state.segments):
        editing.ignore(s, seg.index)
    with pytest.raises(TaskModelError, match="no step to write") as err:
        pipeline.run_stage2(s, load_settings(), output=tmp_path / "out.json")
    assert "\n" not in str(err.value)
    assert not (tmp_path / "out.json").exists()
    assert not s.path("taskmodel.json").exists()


def test_rehearing_windows_group_spans_within_one_whisper_window():
    from ites_agent.pipeline.stage1 import REHEARING_WINDOW_S, rehearing_windows

    spans = [(2.0, 4.0), (10.0, 12.0), (29.0, 33.0), (100.0, 103.0), (170.0, 175.5)]
    windows = rehearing_windows(spans, duration_s=176.0)
    assert [m for _, _, m in windows] == [[0, 1], [2], [3], [4]]
    assert windows[0][:2] == (1.0, 13.0) and windows[-1][:2] == (169.0, 176.0)
    for a, b, members in windows:  # every span inside its window, none longer than allowed
        assert all(a <= spans[k][0] and spans[k][1] <= b for k in members)
        assert b - a <= REHEARING_WINDOW_S + 2.0


class _Hearing:
    """What run_stage1 is handed as the caller's early hearing (`stage1.EarlyHearing`'s
    `path` and `cancel`), recording whether it was cancelled."""

    def __init__(self, path) -> None:
        self.path, self.cancelled = path.resolve(), False

    def cancel(self) -> None:
        self.cancelled = True

    def result(self):
        raise AssertionError("a hearing the session does not need was waited for")


@pytest.mark.parametrize("other_file", [False, True])
def test_stage1_cancels_an_early_hearing_it_does_not_need(tmp_path, other_file):
    from ites_agent.session import Inputs

    video = tmp_path / "demo.webm"
    session = Session.create(tmp_path / "s", Inputs(video=str(video)))
    session.state.extra["transcription_pass"] = 3
    session.advance("transcribed")  # resumed after stage 1: nothing left to hear
    early = _Hearing(tmp_path / "other.wav" if other_file else video)
    pipeline.run_stage1(session, load_settings(), early=early)
    assert early.cancelled
