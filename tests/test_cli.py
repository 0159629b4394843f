"""The `ites` command as a user runs it: a real subprocess, stdout JSON, one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jsonschema

SECRET = "0123456789abcdefSECRETKEY"


def run(*args: str, env: dict | None = None, stdin: str | None = None):
    full_env = {**os.environ, **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "ites_agent.cli", *args],
        capture_output=True, text=True, env=full_env, input=stdin, timeout=120,
    )


def test_version_and_help():
    r = run("--version")
    assert r.returncode == 0 and r.stdout.startswith("ites ")
    r = run("--help")
    assert r.returncode == 0
    for command in ("demo", "encode", "segment", "transcribe", "recognize", "intent", "train",
                    "schema", "devices", "teach", "review"):
        assert command in r.stdout


def test_schema_prints_valid_json_schema():
    r = run("schema")
    assert r.returncode == 0
    jsonschema.Draft202012Validator.check_schema(json.loads(r.stdout))


def test_user_errors_are_one_line_without_traceback(tmp_path):
    bad = tmp_path / "c.toml"
    bad.write_text("[asr\n")
    r = run("--config", str(bad), "schema")
    assert r.returncode == 1
    assert r.stderr.strip().startswith("ites: error:") and "c.toml" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run("review", str(tmp_path / "nowhere"))
    assert r.returncode in (1, 2) and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_azure_key_never_printed(tmp_path):
    env = {"AZURE_SPEECH_KEY": SECRET, "AZURE_SPEECH_REGION": "westus", "HOME": str(tmp_path)}
    for args in (("--help",), ("schema",), ("-vv", "review", str(tmp_path / "x"))):
        r = run(*args, env=env)
        assert SECRET not in r.stdout and SECRET not in r.stderr


def test_settings_of_config_reach_the_command(tmp_path):
    """The command uses the settings the command line read (`--config`), passed down to the
    recognizer; no module looks up other settings of its own."""
    text = "Pick up the spam."
    r = run("recognize", "--json", text)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["task"] == "PTG11"
    strict = tmp_path / "strict.toml"
    strict.write_text("[language]\nabstain_below = 0.99999\n")
    r = run("--config", str(strict), "recognize", "--json", text)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["task"] == "UNKNOWN"


def test_command_line_errors_without_click_internals():
    r = run()  # `ites` alone: the help on stderr, exit 2
    assert r.returncode == 2 and "Usage: " in r.stderr and "encode" in r.stderr
    r = run("encode", "--bogus")
    assert r.returncode == 2
    line = r.stderr.strip()
    assert line.startswith("ites: error: No such option: --bogus (see ")
    assert line.endswith(" encode --help)") and len(line.splitlines()) == 1


def test_a_file_that_is_no_video_is_one_line_and_a_clean_exit(tmp_path):
    """Refused before any work, with whatever the recording's early hearing had begun still
    running: the process ends with 1 after its one line, and no native abort follows it."""
    notes = tmp_path / "replies.jsonl"
    notes.write_text('{"say": "yes"}\n')
    r = run("encode", str(notes), "--yes")
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"ites: error: {notes}: not a video OpenCV can decode"]
