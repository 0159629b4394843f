"""`ites batch` without encoding anything heavy: inputs, keys, retries, reports, the dataset.

A broken recording fails inside the real encode path at its first check (before any model is
used), so the retry rounds, the per-file error, the summary and the Parquet table are checked on
the real serial runner in seconds. The encodings themselves are in test_batch_demos.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ites_agent.batch import expand_inputs, jobs, keys, make_runner, run_batch
from ites_agent.batch.dataset import DATASET_FILE
from ites_agent.batch.jobs import RESULT_FILE, make_jobs, settings_fingerprint
from ites_agent.batch.run import SUMMARY_FILE
from ites_agent.batch.runners import normalize_ray_flag
from ites_agent.config import load_settings
from ites_agent.errors import ItesError


@pytest.fixture
def files(tmp_path: Path) -> Path:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "one.webm").write_bytes(b"not a video 1")
    (tmp_path / "a" / "two.mp4").write_bytes(b"not a video 2")
    (tmp_path / "a" / "notes.txt.md").write_text("ignored")
    (tmp_path / "b.mkv").write_bytes(b"not a video 3")
    return tmp_path


def test_inputs_from_files_folders_globs_and_lists(files, monkeypatch):
    monkeypatch.chdir(files)
    (files / "list.txt").write_text("# the lab's list\nb.mkv\na/one.webm  # again\n")
    got = expand_inputs(["a", "*.mkv", "list.txt", str(files / "a" / "two.mp4")])
    names = [r.video.name for r in got]
    assert names == ["one.webm", "two.mp4", "b.mkv"]  # each once, in the order first named
    assert all(r.video.is_absolute() and r.replies is None for r in got)


def test_inputs_that_match_nothing_are_one_line(files, monkeypatch):
    monkeypatch.chdir(files)
    with pytest.raises(ItesError, match=r"^missing\.webm: no such file"):
        expand_inputs(["missing.webm"])
    with pytest.raises(ItesError, match="matches no file"):
        expand_inputs(["*.avi"])
    (files / "empty").mkdir()
    with pytest.raises(ItesError, match="a folder with no recordings"):
        expand_inputs(["empty"])


def test_reply_scripts_are_found_by_stem(files):
    replies = files / "replies"
    replies.mkdir()
    (replies / "one.jsonl").write_text('{"say": "yes"}\n')
    got = {r.video.name: r.replies for r in expand_inputs([str(files / "a")], replies)}
    assert got == {"one.webm": (replies / "one.jsonl").resolve(), "two.mp4": None}


def test_keys_follow_content_and_settings_not_speed(files):
    settings = load_settings()
    recs = expand_inputs([str(files / "a")])
    first = make_jobs(recs, files / "out", settings)
    again = make_jobs(recs, files / "out", settings)
    assert [j.key for j in first] == [j.key for j in again]
    faster = settings.model_copy(deep=True)
    faster.perception.workers = 7
    faster.asr.whisper_threads = 1
    assert settings_fingerprint(faster) == settings_fingerprint(settings)
    other = settings.model_copy(deep=True)
    other.asr.whisper_beam_size = 1
    assert settings_fingerprint(other) != settings_fingerprint(settings)
    (files / "a" / "one.webm").write_bytes(b"changed")
    changed = make_jobs(recs, files / "out", settings)
    assert changed[0].key != first[0].key and changed[1].key == first[1].key


def test_keys_follow_the_code_and_the_files_the_settings_name(files, monkeypatch):
    settings = load_settings()
    recs = expand_inputs([str(files / "a")])
    first = make_jobs(recs, files / "out", settings)
    # another version of the code (its source, a dependency or the reply-intent model)
    monkeypatch.setattr(jobs, "code_fingerprint", lambda: "another version of the code")
    newer = make_jobs(recs, files / "out", settings)
    assert all(a.key != b.key and a.folder != b.folder for a, b in zip(first, newer, strict=True))
    # the reply phrases are hashed by content, not by their path
    phrases = files / "intents.toml"
    phrases.write_bytes(Path(settings.language.intents_file).read_bytes())
    same = settings.model_copy(deep=True)
    same.language.intents_file = phrases
    assert keys.settings_fingerprint(same) == keys.settings_fingerprint(settings)
    phrases.write_text(phrases.read_text() + "\n# edited\n")
    assert keys.settings_fingerprint(same) != keys.settings_fingerprint(settings)


def test_source_digest_changes_with_any_source_file(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("A = 1\n")
    (package / "sub" / "catalogue.toml").write_text("[x]\n")
    (package / "sub" / "notes.md").write_text("not code")
    before = keys.source_digest(package)
    assert keys.source_digest(package) == before
    (package / "sub" / "notes.md").write_text("still not code")
    assert keys.source_digest(package) == before
    (package / "sub" / "catalogue.toml").write_text("[y]\n")
    assert keys.source_digest(package) != before
    assert len(keys.code_fingerprint()) == 64
    assert keys.dependency_versions()["numpy"] == __import__("numpy").__version__


def test_ray_flag_takes_an_address_or_nothing():
    assert normalize_ray_flag(["x.webm", "--ray"]) == ["x.webm", "--ray=local"]
    assert normalize_ray_flag(["--ray", "x.webm"]) == ["--ray=local", "x.webm"]
    assert normalize_ray_flag(["--ray", "--workers", "2"]) == ["--ray=local", "--workers", "2"]
    for address in ("auto", "ray://head:10001", "head.lab:6379"):
        assert normalize_ray_flag(["--ray", address]) == ["--ray", address]


def test_runner_registry_refuses_unknown_names():
    with pytest.raises(ItesError, match="unknown batch runner 'slurm'"):
        make_runner("slurm")


@pytest.mark.slow
def test_broken_recordings_are_retried_then_reported_per_file(files):
    out = files / "out"
    seen = []
    report = run_batch(expand_inputs([str(files / "b.mkv"), str(files / "a" / "one.webm")]), out,
                       load_settings(), make_runner("serial"), retries=1,
                       on_result=lambda r, done, total: seen.append((r.status, done, total)))
    assert [s for s, _, _ in seen] == ["failed", "failed"] and seen[-1][1:] == (2, 2)
    for result in report.results:
        assert result.status == "failed" and result.attempts == 2
        assert Path(result.video).name in result.error and "\n" not in result.error
        assert not (Path(result.folder) / RESULT_FILE).exists()
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary["failed"] == 2 and summary["done"] == 0
    assert [r["error"] for r in summary["recordings"]] == [r.error for r in report.results]
    table = pq.read_table(out / DATASET_FILE).to_pylist()
    assert [(r["status"], r["task"], r["error"]) for r in table] == [
        ("failed", None, r.error) for r in report.results]
    assert not list(out.rglob(".*.tmp"))


def test_a_copy_with_the_same_name_and_content_is_encoded_once(files):
    (files / "c").mkdir()
    (files / "c" / "one.webm").write_bytes((files / "a" / "one.webm").read_bytes())
    jobs = make_jobs(expand_inputs([str(files / "a" / "one.webm"), str(files / "c")]),
                     files / "out", load_settings())
    assert [Path(j.video).parent.name for j in jobs] == ["a"]


@pytest.mark.slow
def test_copies_under_other_names_are_reported_each(files):
    (files / "b2.mkv").write_bytes((files / "b.mkv").read_bytes())
    report = run_batch(expand_inputs([str(files / "b.mkv"), str(files / "b2.mkv")]),
                       files / "out", load_settings(), make_runner("serial"), retries=0)
    assert [Path(r.video).name for r in report.results] == ["b.mkv", "b2.mkv"]
    assert report.results[0].key == report.results[1].key
    assert report.results[0].folder != report.results[1].folder
