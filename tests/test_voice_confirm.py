"""Ask instead of guess: a spoken command below the confirm threshold is read back and done
only on yes; another command replaces it, no drops it; a segment that does not exist is never
acted on; typed replies are trusted. The dialogue log records each hearing.

The manager is fed the events the voice loop gives it (`UtteranceHeard` with the hearing's
confidence); the reply parser is the real one.
"""

from __future__ import annotations

import pytest
from dialogue_support import RealRecognitionExecutor, make_session

from ites_agent.dialogue.actions import Emit, Listen, Run, Say
from ites_agent.dialogue.events import Started, UtteranceHeard
from ites_agent.dialogue.manager import DialogueManager


class Dialogue:
    """A manager driven by hand, its jobs run for real (task recognition)."""

    def __init__(self, session) -> None:
        self.session = session
        self.execute = RealRecognitionExecutor(session)
        self.manager = DialogueManager(session, confirm_below=0.7)
        self.run(self.manager.handle(Started()))

    def run(self, actions) -> list:
        out, queue = [], list(actions)
        while queue:
            action = queue.pop(0)
            out.append(action)
            if isinstance(action, (Run, Emit)):
                queue.extend(self.manager.handle(self.execute(action)))
        return out

    def hear(self, text: str, confidence: float = 0.95, **kw) -> list[str]:
        actions = self.run(self.manager.handle(
            UtteranceHeard(text, confidence=confidence, via="speech", engine="whisper", **kw)))
        self.last = actions
        return [a.text for a in actions if isinstance(a, Say)]

    def typed(self, text: str) -> list[str]:
        actions = self.run(self.manager.handle(UtteranceHeard(text, confidence=1.0)))
        return [a.text for a in actions if isinstance(a, Say)]


@pytest.fixture
def dialogue(tmp_path):
    return Dialogue(make_session(tmp_path / "s"))


def states(session) -> list[str]:
    return [s.state for s in session.state.segments]


def test_an_unsure_command_is_read_back_and_done_only_on_yes(dialogue):
    said = dialogue.hear("ignore segment 3", confidence=0.3,
                         alternatives=("ignore segment 2",))
    assert said == ["Did you mean: leave segment 3 out?"]
    assert states(dialogue.session)[2] == "kept"  # not carried out
    listen = dialogue.last[-1]
    assert isinstance(listen, Listen) and listen.expect.answers == ("yesno",)
    assert listen.expect.segments == 7
    dialogue.hear("yes")
    assert states(dialogue.session)[2] == "ignored"
    log = [t.to_json() for t in dialogue.manager.turns if t.speaker == "user"]
    assert log[-2] == {"speaker": "user", "text": "ignore segment 3", "key": "q_ignore",
                       "via": "speech", "confidence": 0.3, "engine": "whisper",
                       "confirmation": "asked", "alternatives": ["ignore segment 2"]}
    assert log[-1]["confirmation"] == "confirmed"


def test_no_drops_the_read_back_command(dialogue):
    before = list(dialogue.session.state.decisions)
    dialogue.hear("merge 5 and 6", confidence=0.4)
    said = dialogue.hear("no")
    assert said[0] == "All right, I will not do that."
    assert dialogue.session.state.decisions == before
    assert dialogue.manager.question.kind == "ignore"  # the question it interrupted, again


def test_a_new_command_replaces_the_one_read_back(dialogue):
    dialogue.hear("ignore segment 3", confidence=0.3)
    dialogue.hear("ignore segment 4")  # sure: done, and segment 3 is left alone
    assert states(dialogue.session)[2:4] == ["kept", "ignored"]


def test_a_misheard_yes_to_a_proposal_is_confirmed_first(dialogue):
    said = dialogue.hear("yes", confidence=0.2)
    assert said == ["Did you mean: yes, leave segment 1 out?"]
    assert states(dialogue.session)[0] == "kept"
    dialogue.hear("yes", confidence=0.9)
    assert states(dialogue.session)[0] == "ignored"


def test_a_segment_that_does_not_exist_is_never_acted_on(dialogue):
    before = list(dialogue.session.state.decisions)
    said = dialogue.hear("ignore segment 9", confidence=0.99)
    assert said[0] == "There is no segment 9: the segments are numbered 1 to 7."
    said = dialogue.typed("merge 7 and 8")
    assert said[0] == "There is no segment 8: the segments are numbered 1 to 7."
    assert dialogue.session.state.decisions == before


def test_typed_replies_and_sure_hearings_are_done_at_once(dialogue):
    dialogue.typed("ignore segment 3")
    dialogue.hear("ignore segment 4", confidence=0.92)
    assert states(dialogue.session)[2:4] == ["ignored", "ignored"]
    last = dialogue.manager.turns
    assert [t.confirmation for t in last if t.speaker == "user"] == [None, "sure"]


def test_silence_after_a_read_back_asks_once_more_then_drops_it(dialogue):
    dialogue.hear("undo", confidence=0.3)
    said = dialogue.hear("", confidence=0.0)
    assert said[-1] == "Please say yes or no. Did you mean: undo the last change?"
    said = dialogue.hear("", confidence=0.0)
    assert said[0] == "All right, I will not do that."
