"""The dialogue manager on small sessions built in code, with the real reply parser and the
real task recognizer: every command at every kind of question, undo, the live protocol.

The session imitates the real recordings (an approach and a retreat with no speech, a sentence
spoken across two pauses); stage 2's skill-parameter daemons are left out (see
`dialogue_support.RealRecognitionExecutor`), the real-demonstration tests run them.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from dialogue_support import RealRecognitionExecutor, make_session

from ites_agent import editing, pipeline
from ites_agent.config import Settings
from ites_agent.dialogue.actions import Emit, Finish, Listen, NoteInstruction, Run, Say, Show
from ites_agent.dialogue.events import (
    CommandGiven,
    HandMoving,
    HandStopped,
    KeyPressed,
    SegmentTranscribed,
    Started,
    StepEncoded,
    UtteranceHeard,
)
from ites_agent.dialogue.manager import (
    DialogueManager,
    sentence,
    task_from_words,
    without_short_tail,
)
from ites_agent.drivers.script import (
    EXIT_NO_END,
    EXIT_REPLIES_RAN_OUT,
    RepliesError,
    Reply,
    load_replies,
    read_dialogue_log,
    run_script,
)
from ites_agent.taskmodel import read


class Harness:
    """Drive a manager by hand: `say(text)` answers, `jobs` run as the scripted runner runs them."""

    def __init__(self, session, **kw) -> None:
        self.session = session
        self.execute = RealRecognitionExecutor(session)
        self.manager = DialogueManager(session, **kw)
        self.actions: list = []
        self._feed(self.manager.handle(Started()))

    def _feed(self, actions) -> None:
        queue = list(actions)
        while queue:
            action = queue.pop(0)
            self.actions.append(action)
            if isinstance(action, (Run, Emit)):
                queue.extend(self.manager.handle(self.execute(action)))

    def send(self, event) -> list:
        start = len(self.actions)
        self._feed(self.manager.handle(event))
        return self.actions[start:]

    def say(self, text: str) -> list:
        return self.send(UtteranceHeard(text))

    @property
    def question(self):
        return self.manager.question

    def said(self, actions) -> list[str]:
        return [a.text for a in actions if isinstance(a, Say)]


@pytest.fixture
def session(tmp_path):
    return make_session(tmp_path / "session")


def kinds(session) -> list[str]:
    return [s.state for s in session.state.segments]


def test_first_question_is_the_first_proposal_after_the_read_back(session):
    h = Harness(session)
    said = h.said(h.actions)
    assert said[0].startswith("I found 7 segments")
    assert any("Segment 2, 1.0 to 2.0 seconds: Grasp the spam." == s for s in said)
    assert h.question.kind == "ignore" and h.question.segment == 1
    assert isinstance(h.actions[-1], Listen) and h.actions[-1].purpose == "command"
    assert any(isinstance(a, Show) and a.view == "review" and a.segment == 1 for a in h.actions)


def test_all_yes_equals_accepting_every_proposal(session, tmp_path):
    twin = make_session(tmp_path / "twin")
    out = tmp_path / "out.json"
    result = run_script(session, [Reply(say="yes", repeat=True)], output=out,
                        execute=RealRecognitionExecutor(session))
    assert result.code == 0 and result.taskmodel == out
    editing.accept_proposals(twin)
    pipeline.recognize_tasks(twin, Settings())
    expected = pipeline.build_task_model(twin, {})
    assert read(out).to_json() | {"rawdata_path": None} == expected.to_json() | {
        "rawdata_path": None}
    assert [t.task for t in read(out).tasks] == ["GRASP", "PTG11", "PTG13", "RELEASE"]
    log = read_dialogue_log(tmp_path / "out.dialogue.jsonl")
    assert {line["speaker"] for line in log} == {"agent", "user"}
    assert log[-1]["speaker"] == "agent" and "wrote the task model" in log[-1]["text"]


def test_every_answer_is_saved_at_once_in_one_atomic_write(session, monkeypatch):
    """A decision reaches session.json before the manager answers, in one write (one fsync):
    also an answer that makes two decisions (a new transcript and a task) and its undo."""
    from ites_agent import session as session_module
    from ites_agent.session import Session

    h = Harness(session)
    writes: list[int] = []
    real = session_module.atomic_write_text

    def counted(path, text):
        if Path(path).name == "session.json":
            writes.append(1)
        return real(path, text)

    monkeypatch.setattr(session_module, "atomic_write_text", counted)

    def on_disk():
        return [(s.state, s.transcript, s.task, s.proposal)
                for s in Session.open(session.root).state.segments]

    for answer in (UtteranceHeard("ignore segment 2"), UtteranceHeard("no"),
                   CommandGiven("CORRECT", segment=5, new_text="grasp the spam", task="GRASP"),
                   UtteranceHeard("undo"), UtteranceHeard("merge 5 and 6")):
        writes.clear()
        h.manager.handle(answer)
        assert len(writes) == 1, answer
        assert on_disk() == [(s.state, s.transcript, s.task, s.proposal)
                             for s in session.state.segments]
    assert session.segment(5).state == "kept" and session.segment(6).state == "merged"
    assert session.segment(5).transcript == "Place the spam. Release the spam."


def test_numbered_ignore_at_another_question(session):
    h = Harness(session)
    out = h.say("ignore segment 2")
    assert session.segment(2).state == "ignored"
    assert "Segment 2 is left out." in h.said(out)
    assert h.question.kind == "ignore" and h.question.segment == 1  # asked again


def test_undo_restores_the_last_decision(session):
    h = Harness(session)
    h.say("ignore segment 2")
    before = len(session.state.decisions)
    out = h.say("undo")
    assert session.segment(2).state == "kept"
    assert len(session.state.decisions) == before - 1
    assert any(s.startswith("Undone: leaving out segment 2") for s in h.said(out))
    assert h.say("undo") and session.segment(2).state == "kept"
    assert "There is nothing to undo." in h.said(h.actions[-4:])


def test_no_keeps_the_segment_and_undo_asks_again(session):
    h = Harness(session)
    h.say("no")
    assert session.segment(1).state == "kept" and session.segment(1).proposal is None
    assert h.question.kind == "merge"
    h.say("undo")
    assert session.segment(1).proposal == "ignore"
    assert h.question.kind == "ignore" and h.question.segment == 1


def test_merge_commands(session):
    h = Harness(session)
    h.say("yes")  # ignore 1
    assert h.question.kind == "merge" and (h.question.segment, h.question.other) == (3, 4)
    h.say("merge 5 and 6")
    assert session.segment(6).state == "merged" and session.segment(6).merged_into == 5
    assert session.segment(5).transcript == "Place the spam. Release the spam."
    assert h.question.kind == "merge"  # the open proposal is still asked
    h.say("merge with the previous one")  # about segment 3: joins 2 and 3
    assert session.segment(3).state == "merged" and session.segment(3).merged_into == 2


def test_merge_that_cannot_be_done_is_explained(session):
    h = Harness(session)
    decisions = len(session.state.decisions)
    out = h.say("merge 2 and 5")
    assert any("not adjacent" in s for s in h.said(out))
    assert len(session.state.decisions) == decisions
    assert h.question.kind == "ignore"


def test_numbered_correction_changes_transcript_and_task(session):
    h = Harness(session, confirm_below=0.0)
    for _ in range(3):
        h.say("yes")  # ignore 1, merge 3+4, ignore 7
    assert h.question.kind == "save"
    assert session.segment(6).task == "RELEASE"
    out = h.say("segment 6 says let go of the spam")
    assert session.segment(6).transcript == "Let go of the spam."
    assert session.segment(6).corrected
    assert session.segment(6).task == "RELEASE"
    out = h.say("segment 3 says bring the spam to the tray")
    assert session.segment(3).transcript == "Bring the spam to the tray."
    assert session.segment(3).task == "PTG12"
    assert 'Segment 3 now says "Bring the spam to the tray."' in h.said(out)
    assert h.question.kind == "save" and "bring the spam" in h.question.text.lower()


def test_a_word_corrected_once_is_offered_for_the_other_segments_that_say_it(session):
    h = Harness(session, confirm_below=0.0)
    for _ in range(3):
        h.say("yes")  # ignore 1, merge 3+4, ignore 7
    out = h.say("segment 2 says grasp the spoon")
    assert session.segment(2).transcript == "Grasp the spoon."
    assert session.segment(3).transcript == "Pick up the spam."  # asked first, not done
    assert h.question.kind == "same_word"
    assert h.question.text == ('"spam" is also in segments 3, 5 and 6. '
                               'Shall I change it to "spoon" there too?')
    out = h.say("yes")
    assert 'Changed "spam" to "spoon" in segments 3, 5 and 6.' in h.said(out)
    assert [session.segment(i).transcript for i in (3, 5, 6)] == [
        "Pick up the spoon.", "Place the spoon.", "Release the spoon."]
    assert h.question.kind == "save"
    h.say("undo")  # one undo takes back the three
    assert session.segment(3).transcript == "Pick up the spam."
    assert session.segment(2).transcript == "Grasp the spoon."
    assert h.question.kind == "save"


def test_no_to_the_same_word_leaves_the_others_and_a_new_step_is_not_offered(session):
    h = Harness(session, confirm_below=0.0)
    for _ in range(3):
        h.say("yes")
    h.say("segment 2 says grasp the spoon")
    out = h.say("no")
    assert "All right." in h.said(out) and h.question.kind == "save"
    assert session.segment(5).transcript == "Place the spam."
    h.say("segment 5 says lift the spam")  # a task verb changed: a new step, not a slip
    assert h.question.kind != "same_word"
    h.say("segment 6 says release the spam now")  # a word added: not one word changed
    assert h.question.kind != "same_word"


def test_correction_of_the_segment_in_question(session):
    h = Harness(session)
    h.say("yes")
    assert h.question.segment == 3
    h.say("no, it says pick up the spam")
    assert session.segment(3).transcript == "Pick up the spam."
    assert session.segment(3).proposal == "merge_next"  # a correction answers no proposal


def test_step_is_task_sets_the_users_task(session):
    h = Harness(session)
    h.say("step 5 is releasing")
    assert session.segment(5).task == "RELEASE" and session.segment(5).task_from_user
    for _ in range(3):
        h.say("yes")
    assert session.segment(5).task == "RELEASE"  # recognition respects the user's task


def test_help_and_nonsense_ask_the_same_question_again(session):
    h = Harness(session)
    q = h.question.text
    out = h.say("help")
    assert any(s.startswith("You can say yes or no") for s in h.said(out))
    assert h.said(out)[-1] == q
    out = h.say("purple elephants")
    assert h.said(out)[0].startswith("Sorry, I did not understand")
    assert h.said(out)[-1] == q
    out = h.say("   ")
    assert h.said(out)[0] == "Sorry, I did not hear anything."


def test_low_confidence_task_is_asked_and_undo_takes_back_the_answer(session):
    h = Harness(session, confirm_below=1.01)  # every recognized task counts as unsure
    for _ in range(3):
        h.say("yes")
    assert h.question.kind == "task_unsure" and h.question.segment == 2
    h.say("yes")
    assert h.question.kind == "task_unsure" and h.question.segment == 3
    h.say("undo")
    assert h.question.kind == "task_unsure" and h.question.segment == 2
    h.say("no")
    assert h.question.kind == "task_which" and h.question.segment == 2
    h.say("holding")
    assert session.segment(2).task == "STG6" and session.segment(2).task_from_user
    assert h.question.segment == 3


def test_unknown_task_asks_which(tmp_path):
    session = make_session(tmp_path / "s", [("Grasp the cup.", None),
                                            ("Do the thing with it.", None)])
    h = Harness(session)
    assert session.segment(2).task == "UNKNOWN"
    assert h.question.kind == "task_unknown" and h.question.segment == 2
    h.say("it is picking up")
    assert session.segment(2).task == "PTG11"


def test_sequence_warning_is_asked(tmp_path):
    session = make_session(tmp_path / "s", [("Place the cup.", None), ("Grasp the cup.", None),
                                            ("Release the cup.", None)])
    h = Harness(session)
    assert h.question.kind == "warning"
    assert "segment 1" in h.question.text.lower()
    h.say("yes")
    assert h.question.kind in ("warning", "save")


def test_no_at_a_sequence_warning_asks_what_to_change_not_the_same_warning(tmp_path):
    session = make_session(tmp_path / "s", [("Place the cup.", None), ("Grasp the cup.", None),
                                            ("Release the cup.", None)])
    h = Harness(session)
    warning = h.question
    assert warning.kind == "warning"
    h.send(KeyPressed("n"))
    assert h.question.kind == "what_change", h.question.text
    h.send(KeyPressed("u"))  # undoing the "no" asks the warning again
    assert h.question == warning


def test_save_no_asks_what_to_change_then_yes_writes(session, tmp_path):
    h = Harness(session, output=tmp_path / "m.json")
    for _ in range(3):
        h.say("yes")
    h.say("no")
    assert h.question.kind == "what_change"
    h.say("ignore segment 2")
    assert h.question.kind == "warning"  # a pick-up with no grasp before it
    assert "segment 3" in h.question.text.lower()
    h.say("yes")
    assert h.question.kind == "save"
    out = h.say("yes")
    assert any(isinstance(a, Finish) and a.code == 0 for a in out)
    assert [t.task for t in read(tmp_path / "m.json").tasks] == ["PTG11", "PTG13", "RELEASE"]


def test_keys_act_on_the_selected_segment(session):
    h = Harness(session)
    h.send(KeyPressed("i", segment=2))
    assert session.segment(2).state == "ignored"
    h.send(KeyPressed("k", segment=2))
    assert session.segment(2).state == "kept"
    h.send(KeyPressed("m", segment=5))
    assert session.segment(6).merged_into == 5
    h.send(KeyPressed("u"))
    assert session.segment(6).state == "kept"
    h.send(KeyPressed("y", segment=5))  # y answers the question (about segment 1)
    assert session.segment(1).state == "ignored"
    h.send(CommandGiven("CORRECT", segment=5, new_text="put the spam down"))
    assert session.segment(5).transcript == "Put the spam down."
    h.send(CommandGiven("CORRECT", segment=5, task="PTG13"))
    assert session.segment(5).task_from_user


def test_live_stop_and_go_protocol(session):
    m = DialogueManager(session, live=True, parse=None)
    out = m.handle(Started(live=True))
    assert isinstance(out[-1], Listen) and out[-1].purpose == "instruction"
    assert any(isinstance(a, Say) and "Pause your hand" in a.text for a in out)
    out = m.handle(UtteranceHeard("Grasp the spam."))
    assert isinstance(out[0], NoteInstruction) and out[0].text == "Grasp the spam."
    assert m.handle(HandMoving(t_s=2.0)) == [Show("teach")]
    out = m.handle(HandStopped(t_s=4.0))
    assert isinstance(out[-1], Listen) and out[-1].purpose == "instruction"
    out = m.handle(SegmentTranscribed(2, "Grasp the spam."))
    assert not [a for a in out if isinstance(a, Say)]  # said back already ("Got it: ...")
    out = m.handle(SegmentTranscribed(3, "Pick up the spam."))
    assert out[0].text == 'Step 3: "Pick up the spam."'
    out = m.handle(StepEncoded(2, "GRASP", 0.99))
    assert out[0].text == "Step 2 is grasping."
    out = m.handle(UtteranceHeard("Grasp the shoes."))  # no question open: still a step
    assert isinstance(out[0], NoteInstruction)
    out = m.handle(UtteranceHeard("undo"))
    assert not any(isinstance(a, NoteInstruction) for a in out)
    out = m.handle(UtteranceHeard("that's all"))
    assert m.phase == "review" and m.question.kind == "ignore"


def test_live_words_recognized_after_the_next_stop_are_acknowledged_briefly(session):
    """A slow recognizer: the first step's words come after the hand stopped again and the
    agent asked for the next step. "Show me, and pause" would be stale there, and the next
    step's question stays open for the words said in this pause."""
    m = DialogueManager(session, live=True, parse=None)
    m.handle(Started(live=True))
    m.handle(HandMoving(t_s=2.0))
    m.handle(HandStopped(t_s=4.0))
    asked = m.question
    out = m.handle(UtteranceHeard("Move your hand here.", via="speech", earlier=True))
    assert isinstance(out[0], NoteInstruction) and out[0].text == "Move your hand here."
    assert [a.text for a in out if isinstance(a, Say)] == ['Got it: "Move your hand here."']
    assert m.question is asked and m.question.key == "prompt_step"
    out = m.handle(UtteranceHeard("Grasp the spam.", via="speech"))
    assert out[-1].text.startswith('Got it: "Grasp the spam." Show me')
    assert m.question is None


def test_replies_running_out_names_the_question_and_keeps_the_session(session, tmp_path):
    result = run_script(session, [Reply(say="ignore segment 2")], output=tmp_path / "o.json",
                        execute=RealRecognitionExecutor(session))
    assert result.code == EXIT_REPLIES_RAN_OUT
    assert result.unanswered.startswith("Segment 1: no instruction was spoken")
    reopened = type(session).open(session.root)
    assert reopened.segment(2).state == "ignored"
    log = read_dialogue_log(tmp_path / "o.dialogue.jsonl")
    assert log[-1]["speaker"] == "agent" and log[-1]["text"] == result.unanswered


def test_a_dialogue_going_round_in_circles_stops(session, tmp_path):
    result = run_script(session, [Reply(say="help", repeat=True)], output=tmp_path / "o.json",
                        execute=RealRecognitionExecutor(session))
    assert result.code == EXIT_NO_END


@pytest.mark.parametrize("line, message", [
    ("{not json", "not valid JSON"),
    ('{"say": "yes", "wav": "a.wav"}', 'exactly one of "say" or "wav"'),
    ('{"wav": "missing.wav"}', "WAV file not found"),
    ('{"shout": "yes"}', "unknown key 'shout'"),
    ('["yes"]', "expected an object"),
])
def test_bad_replies_file_is_one_line_naming_file_and_line(tmp_path, line, message):
    path = tmp_path / "replies.jsonl"
    path.write_text('{"say": "yes"}\n' + line + "\n")
    with pytest.raises(RepliesError, match=rf"replies.jsonl:2: .*{message}"):
        load_replies(path)


def test_replies_file_paths_and_repeat(tmp_path):
    (tmp_path / "a.wav").write_bytes(b"RIFF")
    path = tmp_path / "replies.jsonl"
    path.write_text('# a comment\n{"wav": "a.wav"}\n\n{"say": "yes", "repeat": true}\n')
    replies = load_replies(path)
    assert replies[0].wav == tmp_path / "a.wav" and replies[1].repeat


def test_text_helpers():
    assert sentence("  pick up   the spam ") == "Pick up the spam."
    assert sentence("Pick up the spam.") == "Pick up the spam."
    assert task_from_words("it is picking") == "PTG11"
    assert task_from_words("rotating a hinge to open") == "PTG51"
    assert task_from_words("GRASP") == "GRASP"
    assert task_from_words("purple") is None
    assert without_short_tail("bring the spam. Thank you.") == "bring the spam."
    assert without_short_tail("grasp it. Then lift it up.") == "grasp it. Then lift it up."


def test_prompts_file_is_checked(tmp_path):
    from ites_agent.dialogue.prompts import Prompts
    from ites_agent.errors import ConfigError

    text = (Path(__file__).parent.parent / "prompts" / "dialogue.toml").read_text()
    broken = tmp_path / "dialogue.toml"
    broken.write_text(text.replace("{reason}", "{raeson}"))
    with pytest.raises(ConfigError, match=r"q_ignore uses \{raeson\}"):
        Prompts.load(broken)
    broken.write_text(text.replace("help = ", "hlep = "))
    with pytest.raises(ConfigError, match=r"\[say\] help is missing"):
        Prompts.load(broken)


def test_talk_in_a_kept_segment_is_asked_about(tmp_path):
    session = make_session(tmp_path / "s", [("Grasp the cup.", None),
                                            ("Okay, is it recording?", None),
                                            ("Release the cup.", None)])
    h = Harness(session)
    assert session.segment(2).task == "NONE"
    assert h.question.kind == "task_none" and h.question.segment == 2
    assert "sounds like talk" in h.question.text
    h.say("no")
    assert h.question.kind == "task_which"
    h.say("holding")
    assert session.segment(2).task == "STG6"
    assert h.question.kind == "save" and "3 steps" in h.question.text


def test_a_reopened_session_does_not_ask_answered_questions_again(session):
    h = Harness(session, confirm_below=1.01)
    for _ in range(4):
        h.say("yes")  # three proposals, then "yes, segment 2 is grasping"
    assert h.question.kind == "task_unsure" and h.question.segment == 3
    again = Harness(type(session).open(session.root), confirm_below=1.01)
    assert again.question.kind == "task_unsure" and again.question.segment == 3
