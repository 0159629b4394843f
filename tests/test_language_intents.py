"""Reply intents: the learned classifier and its slots, the defects it fixes, every phrase the
agent teaches, the corpus and model files, the CLI, and that no text makes it raise."""

from __future__ import annotations

import json
import random
import re
import tomllib

import pytest
from dialogue_support import RealRecognitionExecutor, make_session
from typer.testing import CliRunner

from ites_agent.config import PROJECT_ROOT
from ites_agent.dialogue.actions import Emit, Run, Say
from ites_agent.dialogue.events import Started, UtteranceHeard
from ites_agent.dialogue.manager import DialogueManager
from ites_agent.errors import ConfigError, ModelFileError
from ites_agent.language import intents as it
from ites_agent.language.intents import INTENTS, Intent, load_phrases, parse_intent
from ites_agent.session import SplitPlan


def _check(text, intent, **fields):
    got = parse_intent(text)
    assert got.intent == intent, (text, got)
    for key, value in fields.items():
        assert getattr(got, key) == value, (text, key, got)
    return got


# -- each intent, numbered commands, fillers, slips -------------------------------------------
@pytest.mark.parametrize(
    ("text", "intent"),
    [
        ("yes", "CONFIRM"), ("Yeah, that's right.", "CONFIRM"), ("okay", "CONFIRM"),
        ("uh huh", "CONFIRM"), ("sure thing", "CONFIRM"), ("no, it's fine", "CONFIRM"),
        ("looks good to me", "CONFIRM"),
        ("no", "REJECT"), ("Nope, that's wrong.", "REJECT"), ("not right", "REJECT"),
        ("that's not correct", "REJECT"), ("don't merge them", "REJECT"),
        ("no, do not ignore it", "REJECT"),
        ("merge", "MERGE"), ("combine them", "MERGE"), ("yes merge them", "MERGE"),
        ("ignore it", "IGNORE"), ("skip this one", "IGNORE"), ("that's not a step", "IGNORE"),
        ("redo", "REDO"), ("Let me do it again.", "REDO"), ("start over", "REDO"),
        ("one more time", "REDO"),
        ("undo", "UNDO"), ("take that back", "UNDO"), ("scratch that", "UNDO"),
        ("help", "HELP"), ("what can I say?", "HELP"), ("I don't understand", "HELP"),
        ("keep segment 2", "KEEP"), ("bring back 4", "KEEP"),
        ("split 3", "SPLIT"), ("segment 2 is two steps", "SPLIT"),
        ("say again", "REPEAT"), ("repeat that", "REPEAT"), ("pardon?", "REPEAT"),
        ("save", "SAVE"), ("write the task model", "SAVE"),
        ("blah blah", "UNKNOWN"), ("", "UNKNOWN"), ("um uh", "UNKNOWN"),
    ],
)
def test_intents(text, intent):
    _check(text, intent)


def test_the_intents():
    assert set(INTENTS) == {"CONFIRM", "REJECT", "MERGE", "IGNORE", "KEEP", "SPLIT", "REDO",
                            "REPEAT", "CORRECT", "UNDO", "HELP", "SAVE"}
    assert it.CLASS_LABELS == INTENTS + ("UNKNOWN",)


@pytest.mark.parametrize(
    ("text", "new_text"),
    [
        ("it should say grasp the cup", "grasp the cup"),
        ("No, grasp the cup.", "grasp the cup"),
        ("I said pick up the spam", "pick up the spam"),
        ("um, change it to release the juice please", "release the juice"),
        ("grasp the cup instead", "grasp the cup"),
        ("it should say drop the can", "drop the can"),  # "drop" inside the text is no command
        ("it should say skip to the shelf", "skip to the shelf"),
        ("The text should be: pour the water.", "pour the water"),
    ],
)
def test_correct_with_new_text(text, new_text):
    _check(text, "CORRECT", new_text=new_text, segment=None)


@pytest.mark.parametrize(
    ("text", "intent", "fields"),
    [
        ("ignore segment 1", "IGNORE", {"segment": 1}),
        ("Ignore the first one.", "IGNORE", {"segment": 1}),
        ("ignore number 2", "IGNORE", {"segment": 2}),
        ("skip step three", "IGNORE", {"segment": 3}),
        ("merge 2 and 3", "MERGE", {"segment": 2, "segment2": 3}),
        ("Merge segments two and three.", "MERGE", {"segment": 2, "segment2": 3}),
        ("merge to and three", "MERGE", {"segment": 2, "segment2": 3}),
        ("combine 4 & 5", "MERGE", {"segment": 4, "segment2": 5}),
        ("merge segment one and two", "MERGE", {"segment": 1, "segment2": 2}),
        ("merge segment 4 with the previous one", "MERGE",
         {"segment": 4, "direction": "previous"}),
        ("Merge with the previous one.", "MERGE", {"segment": None, "direction": "previous"}),
        ("merge it with the next", "MERGE", {"direction": "next"}),
        ("merge this one with the next one", "MERGE", {"segment": None, "direction": "next"}),
        ("redo segment 2", "REDO", {"segment": 2}),
        ("segment 3 says close the fridge", "CORRECT",
         {"segment": 3, "new_text": "close the fridge", "task": None}),
        ("Segment three should say close the fridge.", "CORRECT",
         {"segment": 3, "new_text": "close the fridge"}),
        ("segment for says wipe the table", "CORRECT",
         {"segment": 4, "new_text": "wipe the table"}),
        ("step 2 is grasping", "CORRECT", {"segment": 2, "task": "GRASP", "new_text": None}),
        ("step two is actually pouring", "CORRECT", {"segment": 2, "task": "STG5"}),
        ("the second one is placing", "CORRECT", {"segment": 2, "task": "PTG13"}),
        ("step 5 is sliding open", "CORRECT", {"segment": 5, "task": "PTG31"}),
        ("the third segment is nothing", "IGNORE", {"segment": 3}),
        ("segment 2 is wrong", "REJECT", {"segment": 2}),
        ("step 3 is correct", "CONFIRM", {"segment": 3}),
        ("wrong, it's place the spam", "CORRECT", {"new_text": "place the spam"}),
        ("no, no, pick it up", "CORRECT", {"new_text": "pick it up"}),
        ("change step 3 to pouring", "CORRECT", {"segment": 3, "task": "STG5"}),
        ("step 2 is grasp the spam", "CORRECT", {"segment": 2, "new_text": "grasp the spam"}),
    ],
)
def test_numbered_commands(text, intent, fields):
    _check(text, intent, **fields)


@pytest.mark.parametrize(
    ("text", "intent", "fields"),
    [
        ("um, march with the previous one", "MERGE", {"direction": "previous"}),
        ("march 2 and 3", "MERGE", {"segment": 2, "segment2": 3}),
        ("marge with the necks one", "MERGE", {"direction": "next"}),
        ("uh so like merge it with the previews one please", "MERGE", {"direction": "previous"}),
        ("ignored segment 2", "IGNORE", {"segment": 2}),
        ("re do", "REDO", {}),
        ("un do", "UNDO", {}),
        ("okay so um ignore the sediment to", "IGNORE", {"segment": 2}),
        ("Yeah.", "CONFIRM", {}),
    ],
)
def test_fillers_and_recognizer_slips(text, intent, fields):
    _check(text, intent, **fields)


# -- the measured defects (issue 18) --------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "intent", "fields"),
    [
        ("keep it as one step", "CONFIRM", {"segment": None, "segment2": None}),
        ("correct 2", "CORRECT", {"segment": 2, "new_text": None, "task": None}),
        ("save", "SAVE", {}),
        ("split 3", "SPLIT", {"segment": 3}),
        ("say again", "REPEAT", {}),
        ("repeat that", "REPEAT", {}),
        # other words for ignore, merge, redo, help
        ("get rid of segment 4", "IGNORE", {"segment": 4}),
        ("throw away step two", "IGNORE", {"segment": 2}),
        ("stick 3 and 4 together", "MERGE", {"segment": 3, "segment2": 4}),
        ("put it together with the one before", "MERGE", {"direction": "previous"}),
        ("let me show that again", "REDO", {}),
        ("i messed up, let me try again", "REDO", {}),
        ("i'm lost, what are my options", "HELP", {}),
        # a correction said as a contrast
        ("not grasp the cup, pick up the cup", "CORRECT", {"new_text": "pick up the cup"}),
        ("pick up the cup, not grasp the cup", "CORRECT", {"new_text": "pick up the cup"}),
        ("not placing, releasing", "CORRECT", {"task": "RELEASE"}),
        ("it's pouring not wiping", "CORRECT", {"task": "STG5"}),
        ("ignore five, sorry, six", "IGNORE", {"segment": 6}),
        ("not 3, ignore 4", "IGNORE", {"segment": 4}),
    ],
)
def test_measured_defects(text, intent, fields):
    _check(text, intent, **fields)


@pytest.mark.parametrize(("word", "number"), [("to", 2), ("too", 2), ("for", 4), ("ate", 8),
                                              ("tree", 3), ("won", 1), ("two", 2)])
def test_a_spoken_correction_with_a_homophone_number(word, number):
    got = _check(f"segment {word} says grab the cup", "CORRECT", segment=number,
                 new_text="grab the cup")
    assert got.problem is None and got.confidence > 0.8


def test_a_number_heard_as_another_word_is_recovered_but_flagged():
    got = _check("segment hate says open the door", "CORRECT", segment=8,
                 new_text="open the door")
    assert got.problem and "hate" in got.problem
    assert got.confidence <= it.GUESSED_NUMBER_CAP
    # no guess where no number must stand
    assert parse_intent("okay so um ignore the sediment to").segment == 2


def test_segments_outside_the_session_are_flagged():
    assert parse_intent("merge 2 and 3", segments=2).problem == \
        "segment 3 does not exist (there are 2)"
    assert parse_intent("merge 1 and 2", segments=2).problem is None
    assert parse_intent("ignore segment 1", segments=None).problem is None


def test_confidence_is_a_probability_and_low_when_unclear():
    clear = [parse_intent(t) for t in ("yes", "merge 2 and 3", "undo", "ignore segment 1")]
    assert all(0.9 <= g.confidence <= 1.0 for g in clear), clear
    for text in ("yes or no", "merge or ignore"):
        got = parse_intent(text)
        assert got.intent == "UNKNOWN" or got.confidence < 0.7, got


# -- in the dialogue: the defects that changed data -------------------------------------------
class Talk:
    """A manager on a small session, answered by typed replies."""

    def __init__(self, session) -> None:
        self.execute = RealRecognitionExecutor(session)
        self.manager = DialogueManager(session)
        self.actions: list = []
        self.feed(self.manager.handle(Started()))

    def feed(self, actions) -> list:
        start = len(self.actions)
        queue = list(actions)
        while queue:
            action = queue.pop(0)
            self.actions.append(action)
            if isinstance(action, Run | Emit):
                queue.extend(self.manager.handle(self.execute(action)))
        return self.actions[start:]

    def say(self, text: str) -> list:
        return self.feed(self.manager.handle(UtteranceHeard(text)))


def _split_session(tmp_path):
    session = make_session(tmp_path / "s", [("Grasp the cup.", None),
                                            ("Pick up the cup. Place the cup.", "split"),
                                            ("Release the cup.", None)])
    seg = session.segment(2)
    seg.split = SplitPlan(frame=seg.start_frame + 15, first="Pick up the cup.",
                          second="Place the cup.")
    session.save()
    return session


def test_keep_it_as_one_step_at_a_split_keeps_it(tmp_path):
    session = _split_session(tmp_path)
    talk = Talk(session)
    assert talk.manager.question.kind == "split"
    talk.say("keep it as one step")
    assert [s.index for s in session.kept_segments()] == [1, 2, 3]
    assert session.segment(2).proposal is None
    assert not any(d.kind == "merge" for d in session.state.decisions)


def test_split_3_splits_at_the_proposed_stop(tmp_path):
    session = _split_session(tmp_path)
    talk = Talk(session)
    out = talk.say("split 2")
    assert [s.transcript for s in session.kept_segments()] == [
        "Grasp the cup.", "Pick up the cup.", "Place the cup.", "Release the cup."]
    assert any(isinstance(a, Say) and a.key == "done_split" for a in out)
    talk.say("undo")
    assert len(session.state.segments) == 3


def test_correct_2_asks_and_writes_nothing(tmp_path):
    session = make_session(tmp_path / "s", [("Grasp the cup.", None), ("Release the cup.", None)])
    talk = Talk(session)
    assert talk.manager.question.kind == "save"
    out = talk.say("correct 2")
    assert not any(isinstance(a, Emit) for a in out)
    assert any(isinstance(a, Say) and a.key == "need_correction" for a in out)
    assert session.state.taskmodel_file is None and talk.manager.question.kind == "save"


def test_the_save_question_asked_again_is_short_until_say_again(tmp_path):
    """The steps are read out once: the save question after "Here are the steps..." and
    after an answer that changes no step is short (at 80x24 the full read-back pushed the
    answer itself out of view); "say again" reads them in full, and so does a change."""
    session = make_session(tmp_path / "s", [("Grasp the cup.", None), ("Release the cup.", None)])
    talk = Talk(session)
    told = [t.text for t in talk.manager.turns if t.speaker == "agent"]
    assert sum(t.startswith("Here are the steps") for t in told) == 1, told
    assert sum("That makes 2 steps" in t for t in told) == 0, told  # not the list again
    assert "again" in talk.manager.question.text.lower()
    for reply in ("correct 2", "split 1", "the weather is nice"):
        out = [a for a in talk.say(reply) if isinstance(a, Say)]
        assert out[0].key != "q_save" and out[-1].key == "q_save", reply  # the answer first
        assert "Grasp the cup" not in out[-1].text and "again" in out[-1].text.lower()
    full = [a.text for a in talk.say("say again") if isinstance(a, Say)]
    assert len(full) == 1 and "Grasp the cup" in full[0] and "Release the cup" in full[0]
    talk.say("segment 1 says grasp the mug")
    assert talk.manager.question.kind == "same_word"  # "cup" is in segment 2 as well
    talk.say("no")  # the steps changed: read out in full once more
    assert "Grasp the mug" in talk.manager.question.text


def test_say_again_repeats_the_question_and_changes_nothing(tmp_path):
    session = make_session(tmp_path / "s", [("Grasp the cup.", None), ("Release the cup.", None)])
    talk = Talk(session)
    decisions = len(session.state.decisions)
    said = []
    for text in ("say again", "repeat that"):
        said.append([a.text for a in talk.say(text) if isinstance(a, Say)])
    assert said[0] == said[1] and len(said[0]) == 1 and "Grasp the cup" in said[0][0]
    assert len(session.state.decisions) == decisions


# -- every phrase the agent teaches does what it says ---------------------------------------
def _alternatives(phrase: str) -> list[str]:
    """ "merge with the previous or next one" -> both; "yes or no" -> "yes", "no"."""
    m = re.search(r"\b(\w+) or (\w+)\b", phrase)
    if not m:
        return [phrase]
    if phrase.strip() == m.group(0):
        return [m.group(1), m.group(2)]
    return [phrase.replace(m.group(0), m.group(1)), phrase.replace(m.group(0), m.group(2))]


def _examples(text: str, commas: bool = False) -> list[str]:
    """The phrases of a "You can say a; b, or c" (or with `commas`, "For example: a, b, or c")
    sentence."""
    out = []
    for chunk in re.split(r";|, or |, (?=[a-z])" if commas else r";|, or ", text):
        chunk = re.sub(r"^\s*(you can say|or|for example:?|say,? for example,?)\s+", "",
                       chunk.strip(), flags=re.I).strip().rstrip(".")
        if chunk:
            out += _alternatives(chunk)
    return out


def taught_phrases() -> list[str]:
    """What the README, the help and the prompts tell the user to say, read from the files."""
    # whitespace collapsed: the paragraph is found whatever its line breaks
    readme = " ".join((PROJECT_ROOT / "README.md").read_text(encoding="utf-8").split())
    para = readme[readme.lower().index("the same phrases work spoken or typed"):]
    para = para[: para.index("A scripted reply file")]
    phrases = re.findall(r'"([^"]+)"', para)
    say = tomllib.loads((PROJECT_ROOT / "prompts" / "dialogue.toml").read_text())["say"]
    phrases += _examples(say["help"])
    for key in ("q_what_change", "need_correction", "need_task", "need_segment"):
        text = say[key].format(n=2, example="ignore segment 2")
        for sentence in re.findall(r"(?:For example:?|Say, for example,)\s*([^.]+)\.", text):
            phrases += _examples(sentence, commas=True)
    for text in say.values():
        phrases += ["yes" for _ in re.findall(r"\bSay yes\b", str(text))]
        phrases += ["say again" for _ in re.findall(r"\bSay again\b", str(text))]
    phrases.append(say["q_split"].rsplit('"', 1)[-1].strip().rstrip("?").lower())
    return sorted({p.strip() for p in phrases if p.strip()})


EXPECTED = [  # (pattern over a taught phrase, the intent it must give)
    (r"^yes$", "CONFIRM"), (r"^no$", "REJECT"), (r"^no, it says ", "CORRECT"),
    (r"^ignore\b", "IGNORE"), (r"^merge\b", "MERGE"), (r"^keep segment\b", "KEEP"),
    (r"^keep it as one step$", "CONFIRM"), (r"^split\b", "SPLIT"), (r"^redo\b", "REDO"),
    (r"^(segment|step) \d+ says ", "CORRECT"), (r"^step \d+ is \w+", "CORRECT"),
    (r"^undo$", "UNDO"), (r"^help$", "HELP"), (r"^say again$", "REPEAT"), (r"^save$", "SAVE"),
]


def test_taught_phrases_are_read_from_the_files():
    phrases = taught_phrases()
    for needed in ("ignore segment 1", "merge 2 and 3", "segment 3 says close the fridge",
                   "step 2 is grasping", "no, it says grab the mug", "undo", "help", "yes",
                   "no", "merge with the previous one", "merge with the next one",
                   "keep it as one step"):
        assert needed in phrases, (needed, phrases)


@pytest.mark.parametrize("phrase", taught_phrases())
def test_every_taught_phrase_does_what_it_says(phrase):
    expected = [intent for pattern, intent in EXPECTED if re.search(pattern, phrase)]
    assert expected, f"a phrase the agent teaches has no expected meaning here: {phrase!r}"
    got = parse_intent(phrase)
    assert got.intent == expected[0], (phrase, got)
    numbers = [int(n) for n in re.findall(r"\b\d+\b", phrase)]
    assert [n for n in (got.segment, got.segment2) if n is not None] == numbers, (phrase, got)
    for direction in ("previous", "next"):
        if direction in phrase:
            assert got.direction == direction, (phrase, got)
    if " says " in phrase:
        assert got.new_text == it.clean_words(phrase.split(" says ", 1)[1]), got
    assert got.confidence > 0.8, got


def test_the_task_names_the_question_teaches():
    """ "Which task is segment 2 then? For example grasping, ..." : each name sets that task."""
    from ites_agent.dialogue.manager import task_from_words

    say = tomllib.loads((PROJECT_ROOT / "prompts" / "dialogue.toml").read_text())["say"]
    names = _examples(re.search(r"For example ([^.]+)\.", say["q_task_which"]).group(1),
                      commas=True)
    assert len(names) >= 4, names
    for name in names:
        got = parse_intent(name)
        assert got.intent in ("CORRECT", "UNKNOWN"), (name, got)  # never an edit of its own
        label = got.task if got.intent == "CORRECT" else task_from_words(name)
        assert label and label == task_from_words(name), (name, got)


# -- never raises ---------------------------------------------------------------------------
ODD = ["", " ", "\n\t", "...", ",,,", "not", "not,", "not , ,", "instead", "no instead",
       "segment", "segment segment says", "segment 0 says", "segment 99999999999999999999 says x",
       "step -3 is grasping", "merge and and and", "🙂 yes 🙂", "ＹＥＳ", "naïve café",
       "x" * 5000, "merge " * 300, "segment hate says", "says says says", "it should say",
       "not not not grasp", "the the", "'", "\"", "\x00\x01", "one two three four five six",
       "twelve and thirteen", "for to too ate", "segment won says won", "no, not, no"]


def test_never_raises_on_any_text():
    rng = random.Random(18)
    phrases = load_phrases()
    vocab = (list(phrases.numbers) + list(phrases.slot_numbers) + list(phrases.guessed_numbers)
             + list(phrases.segment_words) + list(phrases.instruction_verbs)
             + list(phrases.task_names) + list(phrases.correct_explicit)
             + ["not", "no", ",", ".", "but", "instead", "says", "is", "and", "the", "?", "!"])
    texts = ODD + [" ".join(rng.choice(vocab) for _ in range(rng.randint(1, 12)))
                   for _ in range(300)]
    for text in texts:
        for segments in (None, 0, 3):
            got = parse_intent(text, segments=segments)
            assert got.intent in it.CLASS_LABELS
            assert 0.0 <= got.confidence <= 1.0
            for n in (got.segment, got.segment2):
                assert n is None or isinstance(n, int)


# -- the files --------------------------------------------------------------------------------
def test_corpus_sizes_and_the_test_split_kept_apart():
    train = it.load_replies(it.TRAIN_FILE)
    test = it.load_replies(it.TEST_FILE)
    per_intent = {lab: sum(r.intent == lab for r in train) for lab in it.CLASS_LABELS}
    assert min(per_intent.values()) >= 60, per_intent
    assert {r.intent for r in test} == set(it.CLASS_LABELS)
    train_keys = {it.clean_words(r.text) for r in train}
    assert not [r.text for r in test if it.clean_words(r.text) in train_keys]


def test_the_model_was_trained_on_this_corpus():
    model = it.IntentModel.load()
    assert model.meta["corpus_sha256"] == it.corpus_digest(it.load_replies(it.TRAIN_FILE)), \
        "train.jsonl changed: run `ites train --intents`"
    assert model.labels == list(it.CLASS_LABELS)
    assert 0.1 < model.temperature < 10


def test_a_broken_model_file_names_itself(tmp_path):
    bad = tmp_path / "intents.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="intents.npz"):
        it.IntentModel.load(bad)
    with pytest.raises(ModelFileError, match="not found"):
        it.IntentModel.load(tmp_path / "missing.npz")


def test_save_load_round_trip(tmp_path):
    model = it.IntentModel.load()
    out = tmp_path / "copy.npz"
    model.save(out)
    again = it.IntentModel.load(out)
    assert again.vocabulary == model.vocabulary and again.temperature == model.temperature
    assert parse_intent("merge 2 and 3", model=again) == parse_intent("merge 2 and 3")


def test_malformed_phrase_file_names_it(tmp_path):
    bad = tmp_path / "intents.toml"
    bad.write_text("this is [not toml")
    with pytest.raises(ConfigError, match="intents.toml"):
        load_phrases(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_phrases(tmp_path / "missing.toml")


def test_slips_come_from_the_file(tmp_path):
    text = (PROJECT_ROOT / "prompts" / "intents.toml").read_text()
    custom = tmp_path / "intents.toml"
    custom.write_text(text.replace("[slips]\n", '[slips]\nzorch = "ignore"\n'))
    assert parse_intent("zorch segment 2", load_phrases(custom)).intent == "IGNORE"
    assert parse_intent("zorch segment 2").intent != "IGNORE" or \
        parse_intent("zorch segment 2").confidence < 0.6


def test_intent_dataclass_and_dict():
    got = parse_intent("segment 3 says close the fridge")
    assert isinstance(got, Intent)
    d = got.to_dict()
    assert d == {"text": "segment 3 says close the fridge", "intent": "CORRECT", "segment": 3,
                 "segment2": None, "new_text": "close the fridge", "task": None,
                 "direction": None, "confidence": d["confidence"], "problem": None}
    assert json.loads(json.dumps(d)) == d


def test_cli_intent_json_lines():
    from ites_agent.cli import app

    result = CliRunner().invoke(app, ["intent", "--json"],
                                input="merge 2 and 3\nsegment 3 says close the fridge\n\n")
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["intent"] for r in rows] == ["MERGE", "CORRECT"]
    assert rows[1]["segment"] == 3 and rows[1]["new_text"] == "close the fridge"
    assert all(0.9 < r["confidence"] <= 1.0 for r in rows)


def test_cli_recognize_json_lines():
    from ites_agent.cli import app

    result = CliRunner().invoke(app, ["recognize", "--json", "Pick up the red cup", "okay"])
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert rows[0] == {"text": "Pick up the red cup", "task": "PTG11",
                       "confidence": rows[0]["confidence"], "object": "cup", "attribute": "red"}
    assert rows[0]["confidence"] > 0.5
    assert rows[1]["task"] == "NONE"
