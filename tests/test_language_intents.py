"""Reply intents: each intent, numbered commands, fillers, recognizer slips, the CLI."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from ites_agent.errors import ConfigError
from ites_agent.language.intents import INTENTS, Intent, load_phrases, parse_intent


def _check(text, intent, **fields):
    got = parse_intent(text)
    assert got.intent == intent, (text, got)
    for key, value in fields.items():
        assert getattr(got, key) == value, (text, key, got)
    return got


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
        ("blah blah", "UNKNOWN"), ("", "UNKNOWN"), ("um uh", "UNKNOWN"),
    ],
)
def test_intents(text, intent):
    _check(text, intent)


def test_every_intent_is_tested():
    assert set(INTENTS) == {"CONFIRM", "REJECT", "MERGE", "IGNORE", "REDO", "CORRECT", "UNDO",
                            "HELP"}


@pytest.mark.parametrize(
    ("text", "new_text"),
    [
        ("it should say grasp the cup", "grasp the cup"),
        ("No, grasp the cup.", "grasp the cup"),
        ("I said pick up the spam", "pick up the spam"),
        ("um, change it to release the juice please", "release the juice"),
        ("grasp the cup instead", "grasp the cup"),
        ("it should say drop the can", "drop the can"),  # "drop" inside the text is no command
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


def test_intent_dataclass_and_dict():
    got = parse_intent("segment 3 says close the fridge")
    assert isinstance(got, Intent)
    assert got.to_dict() == {"text": "segment 3 says close the fridge", "intent": "CORRECT",
                             "segment": 3, "segment2": None, "new_text": "close the fridge",
                             "task": None, "direction": None}


def test_malformed_phrase_file_names_it(tmp_path):
    bad = tmp_path / "intents.toml"
    bad.write_text("this is [not toml")
    with pytest.raises(ConfigError, match="intents.toml"):
        load_phrases(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_phrases(tmp_path / "missing.toml")


def test_phrases_come_from_the_file(tmp_path):
    from ites_agent.config import PROJECT_ROOT

    text = (PROJECT_ROOT / "prompts" / "intents.toml").read_text()
    custom = tmp_path / "intents.toml"
    custom.write_text(text.replace('phrases = ["merge",', 'phrases = ["fuse together", "merge",'))
    phrases = load_phrases(custom)
    assert parse_intent("fuse together 2 and 3", phrases).intent == "MERGE"


def test_cli_intent_json_lines():
    from ites_agent.cli import app

    result = CliRunner().invoke(app, ["intent", "--json"],
                                input="merge 2 and 3\nsegment 3 says close the fridge\n\n")
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["intent"] for r in rows] == ["MERGE", "CORRECT"]
    assert {"text", "intent", "segment", "new_text"} <= set(rows[1])
    assert rows[1]["segment"] == 3 and rows[1]["new_text"] == "close the fridge"


def test_cli_recognize_json_lines():
    from ites_agent.cli import app

    result = CliRunner().invoke(app, ["recognize", "--json", "Pick up the red cup", "okay"])
    assert result.exit_code == 0, result.output
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert rows[0] == {"text": "Pick up the red cup", "task": "PTG11",
                       "confidence": rows[0]["confidence"], "object": "cup", "attribute": "red"}
    assert rows[0]["confidence"] > 0.5
    assert rows[1]["task"] == "NONE"


@pytest.mark.parametrize(
    ("text", "intent", "fields"),
    [
        ("segment 2 is wrong", "REJECT", {"segment": 2}),
        ("step 3 is correct", "CONFIRM", {"segment": 3}),
        ("the text is right", "CONFIRM", {"new_text": None}),
        ("wrong, it's place the spam", "CORRECT", {"new_text": "place the spam"}),
        ("no, no, pick it up", "CORRECT", {"new_text": "pick it up"}),
        ("ignore segments 1 and 2", "IGNORE", {"segment": 1, "segment2": 2}),
        ("change step 3 to pouring", "CORRECT", {"segment": 3, "task": "STG5"}),
        ("step 2 is grasp the spam", "CORRECT", {"segment": 2, "new_text": "grasp the spam"}),
    ],
)
def test_verdicts_and_chained_prefixes(text, intent, fields):
    _check(text, intent, **fields)
