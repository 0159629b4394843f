"""The review asks about the unsure word that matters ("Segment 1: did you say "Rasp"?").

Which words are asked about is checked on the words and probabilities stage 1 really heard on
the three real demonstrations (copied here from their sessions, so the test is the same on
every CPU); the dialogue is driven with the real reply parser and task recognizer, by hand
and through the scripted runner.
"""

from __future__ import annotations

import pytest
from dialogue_support import RealRecognitionExecutor, make_session

from ites_agent.dialogue.actions import Listen, Say
from ites_agent.dialogue.events import KeyPressed, Started, UtteranceHeard
from ites_agent.dialogue.manager import DialogueManager
from ites_agent.dialogue.unsure import (
    MAX_WORD_QUESTIONS,
    answer_word,
    candidates,
    replace_word,
    to_ask,
)
from ites_agent.drivers.script import Reply, read_dialogue_log, run_script
from ites_agent.session import Session
from ites_agent.speech.context import Heard, words_json
from ites_agent.speech.recognizers.base import Word
from ites_agent.taskmodel import read

#: Each segment's words and probabilities as stage 1 heard the real demonstrations in context
#: (whisper base, ../shared/data/demos; `ites encode` sessions of place, shelf and throw).
DEMO_WORDS = {
    "place": [
        [("Move", 0.67), ("your", 0.93), ("hand", 0.2065), ("here.", 0.1529)],
        [("Grasp", 0.4626), ("the", 0.89), ("spam.", 0.1892)],
        [("Pick", 0.96), ("up", 0.96), ("the", 0.99), ("spam.", 1.0)],
        [("Bring", 0.98), ("the", 1.0), ("spam.", 1.0)],
        [("Place", 0.78), ("the", 0.78), ("spam.", 1.0)],
        [("Release", 0.99), ("the", 0.95), ("spam.", 1.0)],
        [("Move", 0.99), ("your", 0.96), ("hand", 0.91), ("here.", 0.99)],
    ],
    "shelf": [
        [("Rasp", 0.4888), ("the", 0.4301), ("juice.", 0.53)],  # said: "Grasp the juice."
        [("Pick", 0.95), ("up", 0.99), ("the", 0.99), ("juice.", 0.99)],
        [("Move", 0.96), ("the", 0.91), ("juice.", 1.0)],
        [("Move", 0.98), ("the", 0.99), ("juice.", 1.0)],
        [("Move", 0.99), ("the", 1.0), ("juice.", 0.99)],
        [("Place", 0.92), ("the", 0.85), ("juice.", 1.0)],
        [("Release", 0.75), ("the", 0.99), ("juice.", 0.99)],
        [("Move", 0.97), ("your", 0.89), ("hand", 0.77), ("here.", 0.97)],
    ],
    "throw": [
        [("Move", 0.4673), ("your", 0.98), ("hand", 0.84), ("here.", 0.93)],
        [("Grasp", 0.4347), ("the", 0.97), ("juice.", 0.79)],
        [("Pick", 0.95), ("up", 0.99), ("the", 0.99), ("juice.", 0.99)],
        [("Bring", 0.97), ("the", 0.99), ("juice.", 1.0)],
        [("Release", 0.5), ("the", 0.99), ("juice.", 1.0)],
        [("Move", 0.98), ("your", 0.99), ("hand", 0.99), ("here.", 0.98)],
    ],
}


def heard_session(root, words_per_segment, proposals=None, video=None,
                  how: str = "context") -> Session:
    """A session whose transcripts are the heard words, with the words kept as stage 1
    keeps them (`context.words_json`)."""
    proposals = proposals or {}
    texts = [" ".join(w for w, _ in words) for words in words_per_segment]
    session = make_session(root, [(t, proposals.get(i + 1)) for i, t in enumerate(texts)],
                           video=video)
    for i, words in enumerate(words_per_segment, start=1):
        heard = Heard([Word(w, float(k), float(k) + 0.5, p) for k, (w, p) in enumerate(words)])
        session.state.extra.setdefault("heard_words", {})[str(i)] = {
            "text": heard.text, "words": words_json(heard), "how": how}
    session.save()
    return session


class Harness:
    """A manager over a session; jobs run as the scripted runner runs them."""

    def __init__(self, session, **kw) -> None:
        self.session = session
        self.execute = RealRecognitionExecutor(session)
        self.manager = DialogueManager(session, **kw)
        self.said: list[str] = []
        self.listens: list[Listen] = []
        self._feed(self.manager.handle(Started()))

    def _feed(self, actions) -> None:
        queue = list(actions)
        while queue:
            action = queue.pop(0)
            if isinstance(action, Say):
                self.said.append(action.text)
            if isinstance(action, Listen):
                self.listens.append(action)
            if type(action).__name__ in ("Run", "Emit"):
                queue.extend(self.manager.handle(self.execute(action)))

    def send(self, event) -> list[str]:
        start = len(self.said)
        self._feed(self.manager.handle(event))
        return self.said[start:]

    def say(self, text: str, **kw) -> list[str]:
        return self.send(UtteranceHeard(text, **kw))

    @property
    def question(self):
        return self.manager.question


@pytest.fixture
def shelf(tmp_path) -> Session:
    return heard_session(tmp_path / "shelf", DEMO_WORDS["shelf"])


# -- which words ------------------------------------------------------------------------------


@pytest.mark.parametrize("name, asked", [("place", []), ("shelf", [(1, "Rasp")]),
                                         ("throw", [])])
def test_on_the_real_demonstrations_only_the_wrong_word_is_asked_about(tmp_path, name, asked):
    """8 of their 71 words are underlined (below 0.5); 7 are right ("here." 0.15, "spam."
    0.19, "Grasp" 0.43...) and a function word, a task verb or a word heard surely in
    another segment; the one wrong word, "Rasp" (said "Grasp"), is asked about."""
    session = heard_session(tmp_path / name, DEMO_WORDS[name])
    assert [(u.segment, u.word) for u in to_ask(session, set())] == asked


def test_one_question_per_segment_and_at_most_a_few_per_session(tmp_path):
    words = [[("Grab", 0.9), ("the", 0.9), ("stem.", 0.3 + i / 100)] for i in range(5)]
    words[2] = [("Wobble", 0.2), ("the", 0.9), ("stem.", 0.1)]  # two unsure words: the least
    words.append([("Grasp", 0.2), ("it.", 0.1)])  # a task verb heard faintly; "it" is no object
    session = heard_session(tmp_path / "s", words)
    asked = [(u.segment, u.word) for u in candidates(session)]
    assert len(asked) == MAX_WORD_QUESTIONS == 3
    assert asked == [(1, "stem."), (3, "stem."), (6, "Grasp")]  # the least sure, in order


def test_words_heard_clip_by_clip_are_not_asked_about(tmp_path):
    """Stage 1's fallback hears each segment alone, where whisper is unsure of right words;
    only the words heard in context are asked about (and sessions that do not say how)."""
    words = DEMO_WORDS["shelf"]
    assert to_ask(heard_session(tmp_path / "context", words), set())
    assert to_ask(heard_session(tmp_path / "clip", words, how="clip"), set()) == []


@pytest.mark.parametrize("reply, word", [
    ("door", "door"), ("no, door", "door"), ("I said door", "door"),
    ("it's the door", "door"), ("door, not drawer", "door"), ("not drawer but door", "door"),
    ("um, the door please", "door"), ("the red door", "red door"),
    ("drawer", "drawer"), ("yes, drawer", "drawer"),
    ("yes", None), ("no", None), ("no, drawer", None), ("no, it says open the door", None),
])
def test_the_word_an_answer_says(reply, word):
    assert answer_word(reply, "drawer.") == word


def test_a_word_replaced_keeps_the_sentence():
    assert replace_word("Rasp the juice.", "Rasp", "grasp") == "Grasp the juice."
    assert replace_word("Open the drawer.", "drawer.", "door") == "Open the door."
    assert replace_word("Bring the stem.", "stem.", "red spam") == "Bring the red spam."


# -- the dialogue -----------------------------------------------------------------------------


def test_the_word_is_asked_before_the_tasks_and_the_right_word_replaces_it(shelf):
    h = Harness(shelf)
    q = h.question
    assert q.kind == "word" and q.segment == 1 and q.word == "Rasp"
    assert q.text == ('Segment 1: did you say "Rasp" in "Rasp the juice"? '
                      'Say yes, no, or the right word.')
    assert h.listens[-1].expect.answers == ("yesno", "word")
    assert "recognize" not in h.execute.jobs  # asked in the read-back, before recognition
    out = h.say("no, grasp")
    assert out[0] == 'Segment 1 now says "Grasp the juice."'
    seg = shelf.segment(1)
    assert seg.transcript == "Grasp the juice." and seg.corrected and seg.task == "GRASP"
    assert h.question.kind != "word"
    assert shelf.state.decisions[-1].kind == "correct"


def test_yes_keeps_the_word_and_it_is_not_asked_again(shelf):
    h = Harness(shelf)
    assert h.send(KeyPressed("y"))[0] == "All right."
    assert shelf.segment(1).transcript == "Rasp the juice."
    assert h.question.kind not in ("word", "word_which")  # the tasks are recognized next
    assert "recognize" in h.execute.jobs
    reopened = Harness(Session.open(shelf.root))
    assert reopened.question.kind not in ("word", "word_which")


def test_no_asks_which_word_and_undo_takes_the_correction_back(shelf):
    h = Harness(shelf)
    h.send(KeyPressed("n"))
    assert h.question.kind == "word_which"
    assert h.question.text.startswith('What did you say instead of "Rasp" in segment 1?')
    h.say("I said grasp")
    assert shelf.segment(1).transcript == "Grasp the juice."
    h.say("undo")
    assert shelf.segment(1).transcript == "Rasp the juice."
    assert h.question.kind == "word_which"  # as it stood before the answer undone
    h.say("yes")  # keep "Rasp"
    assert h.question.kind not in ("word", "word_which")
    assert shelf.segment(1).transcript == "Rasp the juice."


def test_a_whole_transcript_or_another_command_is_carried_out_as_said(tmp_path, shelf):
    h = Harness(shelf)
    h.say("no, it says grab the juice")
    assert shelf.segment(1).transcript == "Grab the juice."
    other = Harness(heard_session(tmp_path / "other", DEMO_WORDS["shelf"]))
    other.say("ignore segment 1")
    assert other.session.segment(1).state == "ignored"
    assert other.question.kind != "word"


def test_a_spoken_word_heard_unsure_is_read_back_first(shelf):
    h = Harness(shelf)
    out = h.say("grasp", confidence=0.5, via="speech")
    assert out == ['Did you mean: segment 1 says "Grasp the juice"?']
    assert shelf.segment(1).transcript == "Rasp the juice."
    h.say("yes", confidence=0.95, via="speech")
    assert shelf.segment(1).transcript == "Grasp the juice."
    user = [t for t in h.manager.turns if t.speaker == "user"]
    assert [t.confirmation for t in user] == ["asked", "confirmed"]
    assert user[0].word == "Rasp"


def test_scripted_dialogue_logs_the_word_question_and_its_answer(shelf, tmp_path):
    out = tmp_path / "shelf.json"
    result = run_script(shelf, [Reply(say="no"), Reply(say="grasp"),
                                Reply(say="yes", repeat=True)], output=out,
                        execute=RealRecognitionExecutor(shelf))
    assert result.code == 0, result.messages
    log = read_dialogue_log(tmp_path / "shelf.dialogue.jsonl")
    about = [line for line in log if line.get("word")]
    assert [(line["speaker"], line["key"], line["text"]) for line in about] == [
        ("agent", "q_word", 'Segment 1: did you say "Rasp" in "Rasp the juice"? '
                            'Say yes, no, or the right word.'),
        ("user", "q_word", "no"),
        ("agent", "q_word_which", 'What did you say instead of "Rasp" in segment 1? Say the '
                                  'word, or yes to keep "Rasp".'),
        ("user", "q_word_which", "grasp"),
    ]
    assert about[0]["probability"] == pytest.approx(0.4888)
    readback = next(line for line in log if line.get("key") == "readback_segment")
    assert readback["text"].endswith("Rasp the juice.")
    assert readback["unsure"] == ["Rasp", "the"]  # the read-back marks them as the table does
    after = log[log.index(about[-1]) + 1]
    assert after == {**after, "speaker": "agent", "text": 'Segment 1 now says "Grasp the juice."'}
    tasks = read(out).tasks
    assert tasks[0].task == "GRASP" and tasks[0].verbal_input == "Grasp the juice."
