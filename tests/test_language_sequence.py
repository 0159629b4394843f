"""Sequence sense: grasp-manipulation-release rules decide unclear steps and flag impossible ones.

Rule logic is tested with a recognizer whose scores are fixed per text (so each rule is
exercised exactly); whole demonstrations run through the real recognizer.
"""

from __future__ import annotations

import pytest

from ites_agent.language.sequence import object_kind, recognize_sequence
from ites_agent.language.tasks import CLASS_LABELS, UNKNOWN, TaskRecognizer


class FixedScores:
    """A recognizer stand-in answering preset probabilities, to test the rules on their own."""

    abstain_below = 0.5

    def __init__(self, table: dict[str, dict[str, float]]) -> None:
        self.table = table

    def classify(self, texts):
        """(task or UNKNOWN, confidence, scores) per text, like `TaskRecognizer.classify`."""
        out = []
        for text in texts:
            given = self.table[text]
            rest = (1.0 - sum(given.values())) / (len(CLASS_LABELS) - len(given))
            scores = {lab: given.get(lab, rest) for lab in CLASS_LABELS}
            best = max(scores, key=scores.get)
            conf = scores[best]
            out.append((best if conf >= self.abstain_below else UNKNOWN, conf, scores))
        return out


@pytest.fixture(scope="module")
def recognizer() -> TaskRecognizer:
    return TaskRecognizer.load()


def test_real_demonstration_captions_in_sequence(recognizer, ground_truth):
    for name, video in ground_truth.items():
        result = recognize_sequence([s["text"] for s in video["steps"]], recognizer)
        assert [s.task for s in result.steps] == [s["label"] for s in video["steps"]], name
        assert result.warnings == [], name


def test_split_caption_fragment_is_decided_by_context(recognizer):
    result = recognize_sequence(["Move your hand here. Grasp", "the juice.", "Pick up the juice."],
                                recognizer)
    assert [s.task for s in result.steps] == ["PTG12", "GRASP", "PTG11"]
    assert result.steps[1].decided_by == "context"
    assert result.steps[1].object == "juice"
    assert result.roles[0] == "approach"


def test_after_grasp_an_unclear_lift_is_picking():
    rec = FixedScores({
        "grasp the cup": {"GRASP": 0.95},
        "up it goes": {"PTG11": 0.35, "PTG12": 0.40},
    })
    result = recognize_sequence(["grasp the cup", "up it goes"], rec)
    assert result.steps[1].task == "PTG11"
    assert result.steps[1].decided_by == "context"
    assert result.steps[1].object == "cup"


def test_unclear_step_with_an_empty_hand_after_approach_is_a_grasp():
    rec = FixedScores({
        "move your hand here": {"PTG12": 0.95},
        "that thing": {"PTG13": 0.30, "GRASP": 0.25},
    })
    steps = recognize_sequence(["move your hand here", "that thing"], rec).steps
    assert steps[1].task == "GRASP"


def test_open_it_after_grasping_a_drawer_handle_is_sliding(recognizer):
    result = recognize_sequence(["Grasp the drawer handle.", "open it", "close it", "let go"],
                                recognizer)
    assert [s.task for s in result.steps] == ["GRASP", "PTG31", "PTG33", "RELEASE"]
    assert result.steps[1].object == "drawer handle"


def test_open_it_after_grasping_a_fridge_handle_is_a_hinge(recognizer):
    result = recognize_sequence(["grab the fridge handle", "open it", "let go"], recognizer)
    assert result.steps[1].task == "PTG51"


def test_after_release_moving_the_hand_is_a_retreat(recognizer):
    result = recognize_sequence(
        ["Move your hand to the red cup.", "Grab it.", "Lift it.", "Bring it over here.",
         "Put it down.", "Let go.", "Move your hand away."], recognizer)
    assert [s.task for s in result.steps] == [
        "PTG12", "GRASP", "PTG11", "PTG12", "PTG13", "RELEASE", "PTG12"]
    assert result.roles == ["approach", None, None, "carry", None, None, "retreat"]
    assert result.steps[-1].object is None
    assert all(s.object == "cup" for s in result.steps[1:6])
    assert result.steps[1].attribute == "red"
    assert result.warnings == []


def test_unclear_move_back_after_release_is_a_retreat():
    rec = FixedScores({
        "grab it": {"GRASP": 0.9},
        "let go": {"RELEASE": 0.9},
        "back": {"PTG33": 0.30, "PTG12": 0.28},
    })
    result = recognize_sequence(["grab it", "let go", "back"], rec)
    assert result.steps[2].task == "PTG12" and result.roles[2] == "retreat"


def test_place_before_any_grasp_is_flagged(recognizer):
    result = recognize_sequence(["Place the cup on the table.", "Release it."], recognizer)
    assert result.steps[0].task == "PTG13"  # kept as said: the user is asked
    assert len(result.warnings) == 1
    warning = result.warnings[0]
    assert warning.step_index == 0 and "before any grasp" in warning.message


def test_release_while_empty_is_flagged(recognizer):
    result = recognize_sequence(["Grab the cup.", "Let go.", "Release it."], recognizer)
    assert [w.step_index for w in result.warnings] == [2]
    assert "after the release" in result.warnings[0].message


def test_grasp_while_holding_and_ending_while_holding_are_flagged(recognizer):
    result = recognize_sequence(["grab the cup", "grab the bottle", "lift it"], recognizer)
    messages = [(w.step_index, w.message) for w in result.warnings]
    assert messages[0][0] == 1 and "still holds cup" in messages[0][1]
    assert messages[1][0] == 2 and "no release" in messages[1][1]
    assert result.steps[2].object == "bottle"


def test_unsure_forbidden_step_is_redecided_from_context():
    rec = FixedScores({
        "grab it": {"GRASP": 0.9},
        "take it": {"GRASP": 0.55, "PTG12": 0.30},
        "let go": {"RELEASE": 0.9},
    })
    result = recognize_sequence(["grab it", "take it", "let go"], rec)
    assert result.steps[1].task == "PTG12" and result.steps[1].decided_by == "context"
    assert result.warnings == []


def test_talk_between_steps_changes_nothing(recognizer):
    result = recognize_sequence(["Grasp the spam.", "um okay", "Pick it up.", "Release it."],
                                recognizer)
    assert [s.task for s in result.steps] == ["GRASP", "NONE", "PTG11", "RELEASE"]
    assert result.steps[2].object == "spam"
    assert result.warnings == []


def test_unrecognized_step_is_reported():
    rec = FixedScores({"grab it": {"GRASP": 0.9}, "mumble": {"NONE": 0.3, "STG3": 0.3}})
    result = recognize_sequence(["grab it", "mumble"], rec)
    assert result.steps[1].task == UNKNOWN
    assert any(w.step_index == 1 and "not recognized" in w.message for w in result.warnings)


@pytest.mark.parametrize(
    ("name", "attribute", "kind"),
    [("drawer handle", None, "slide"), ("fridge door", None, "hinge"), ("door", "sliding", "slide"),
     ("fridge drawer", None, "slide"), ("microwave", None, "hinge"), ("cup", None, None),
     (None, None, None)],
)
def test_object_kind(name, attribute, kind):
    assert object_kind(name, attribute) == kind


def test_bringing_an_object_before_any_grasp_is_flagged(recognizer):
    result = recognize_sequence(["Bring the spam.", "Release it."], recognizer)
    assert result.roles[0] == "carry"
    assert [w.step_index for w in result.warnings] == [0]
    assert "before any grasp" in result.warnings[0].message


def test_a_bare_grasp_takes_the_object_the_hand_approached(recognizer):
    result = recognize_sequence(["Move your hand to the kettle.", "Grasp.", "Lift."], recognizer)
    assert [s.task for s in result.steps][:2] == ["PTG12", "GRASP"]
    assert result.steps[1].object == "kettle" and result.steps[2].object == "kettle"


def test_a_task_the_user_set_is_kept_and_the_sequence_follows_it(recognizer):
    texts = ["Hmm, that one.", "Place it on the tray.", "Release it."]
    alone = recognize_sequence(texts, recognizer)
    assert any(w.step_index == 1 for w in alone.warnings)  # a place before any grasp
    told = recognize_sequence(texts, recognizer, fixed={0: "GRASP"})
    assert (told.steps[0].task, told.steps[0].decided_by) == ("GRASP", "user")
    assert [s.task for s in told.steps[1:]] == ["PTG13", "RELEASE"]
    assert told.warnings == []
