"""Task recognizer: every label, the hard cases, recognizer slips, abstaining, the model file.

Uses the committed model (models/task_recognizer.npz) and the real MiniLM encoder, loaded once
per test session (the encoder is a process-wide singleton).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from ites_agent.config import PROJECT_ROOT, LanguageSettings, Settings
from ites_agent.errors import ItesError, ModelFileError
from ites_agent.language import tasks
from ites_agent.language.tasks import (
    CLASS_LABELS,
    NONE,
    TASK_LABELS,
    UNKNOWN,
    TaskRecognizer,
    load_corpus,
    normalize_text,
)

MODELS = PROJECT_ROOT / "models"


@pytest.fixture(scope="session")
def recognizer() -> TaskRecognizer:
    return TaskRecognizer.load()


# One clear instruction per label, phrased unlike the corpus sentences.
EVERY_LABEL = [
    ("Could you grasp the thermos for me?", "GRASP"),
    ("Now let go of the saucepan.", "RELEASE"),
    ("Pick the yogurt pot up off the counter.", "PTG11"),
    ("Carry the colander over to the sink.", "PTG12"),
    ("Set the teapot down on the tray.", "PTG13"),
    ("Pull the cutlery drawer open.", "PTG31"),
    ("Push the cutlery drawer shut.", "PTG33"),
    ("Open the door of the pantry.", "PTG51"),
    ("Close the door of the pantry.", "PTG53"),
    ("Wipe the kitchen counter.", "STG2"),
    ("Peel the sweet potato.", "STG3"),
    ("Pour the lemonade into the glass.", "STG5"),
    ("Keep holding the bowl still.", "STG6"),
    ("Slice the zucchini.", "MTG1"),
    ("Is the microphone on?", NONE),
]


def test_every_label_is_covered_by_the_list():
    assert {label for _, label in EVERY_LABEL} == set(CLASS_LABELS)


@pytest.mark.parametrize(("text", "label"), EVERY_LABEL)
def test_every_label(recognizer, text, label):
    rec = recognizer.recognize(text)
    assert rec.task == label, (text, rec.task, rec.confidence)
    assert rec.confidence >= LanguageSettings().abstain_below
    assert set(rec.scores) == set(CLASS_LABELS)
    assert sum(rec.scores.values()) == pytest.approx(1.0, abs=1e-3)


HARD_CASES = [
    ("Move your hand here.", "PTG12"),
    ("Move the juice.", "PTG12"),
    ("Move it up off the table.", "PTG11"),
    ("Take the mug.", "GRASP"),
    ("Take the mug over to the sink.", "PTG12"),
    ("Take the book off the shelf.", "PTG11"),
    ("Get the bottle.", "GRASP"),
    ("Get it over here.", "PTG12"),
    ("Open the drawer.", "PTG31"),
    ("Open the door.", "PTG51"),
    ("Open the sliding door.", "PTG31"),
    ("Close the drawer.", "PTG33"),
    ("Close the fridge.", "PTG53"),
    ("Open your hand.", "RELEASE"),
    ("Hold it still.", "STG6"),
    ("Hold on a second.", NONE),
    ("hold on let me fix the camera", NONE),
    ("Put it down on the tray.", "PTG13"),
    ("Drop the juice into the bin.", "RELEASE"),
    ("Lift the lid off the pot.", "PTG11"),
]


@pytest.mark.parametrize(("text", "label"), HARD_CASES)
def test_hard_cases(recognizer, text, label):
    assert recognizer.recognize(text).task == label


# What an offline recognizer writes for accented speech (issue 5 / the real demonstrations).
ASR_SLIPS = [
    ("Grab the spam", "GRASP"),
    ("Glass the spam", "GRASP"),
    ("Pick up the spum", "PTG11"),
    ("Please the spam", "PTG13"),
    ("Relieve the spam", "RELEASE"),
    ("move your hand here", "PTG12"),
    ("bring the spum", "PTG12"),
    ("grasp the juice", "GRASP"),
]


@pytest.mark.parametrize(("text", "label"), ASR_SLIPS)
def test_recognizer_slips(recognizer, text, label):
    assert recognizer.recognize(text).task == label


def test_real_demonstration_sentences(recognizer, ground_truth):
    sentences, labels = [], []
    for video in ground_truth.values():
        for step in video["steps"]:
            sentences.append(step.get("sentence") or step["text"])
            labels.append(step["label"])
    got = [r.task for r in recognizer.recognize_many(sentences)]
    assert got == labels


def test_object_and_attribute_come_with_the_task(recognizer):
    rec = recognizer.recognize("Pick up the red cup")
    assert (rec.task, rec.object, rec.attribute) == ("PTG11", "cup", "red")
    assert recognizer.recognize("Move your hand here.").object is None


def test_recognize_many_matches_recognize(recognizer):
    texts = ["Grasp the spam.", "Open the fridge.", "okay"]
    many = recognizer.recognize_many(texts)
    for text, rec in zip(texts, many, strict=True):
        one = recognizer.recognize(text)
        assert (one.task, one.object) == (rec.task, rec.object)
        assert one.confidence == pytest.approx(rec.confidence, abs=1e-4)
    assert recognizer.recognize_many([]) == []


# ----------------------------------------------------------------------------- abstaining
def test_abstains_when_unsure(recognizer):
    rec = recognizer.recognize("the juice")  # no verb: no task can be told from the words
    assert rec.task == UNKNOWN
    assert rec.confidence < LanguageSettings().abstain_below
    assert rec.best_guess in CLASS_LABELS


def test_abstain_threshold_comes_from_the_settings_passed(recognizer):
    text = "Pick up the spam."
    assert recognizer.recognize(text).task == "PTG11"
    strict = Settings(language=LanguageSettings(abstain_below=0.99999))
    configured = tasks.recognizer_for(strict)
    rec = configured.recognize(text)
    assert rec.task == UNKNOWN
    assert rec.best_guess == "PTG11"
    assert configured.weights is tasks.load_cached(LanguageSettings().model_file).weights  # shared
    assert recognizer.recognize(text).task == "PTG11"  # the bundled defaults are untouched
    assert tasks.recognizer_for(Settings()).recognize(text).task == "PTG11"


def test_empty_text_is_unknown(recognizer):
    assert recognizer.recognize("  ...  ").task == UNKNOWN


# ----------------------------------------------------------------------------- model file
def test_missing_model_file_names_it_and_ites_train(tmp_path):
    path = tmp_path / "nothing_here.npz"
    with pytest.raises(ModelFileError) as err:
        TaskRecognizer.load(path)
    assert str(path) in str(err.value) and "ites train" in str(err.value)


@pytest.mark.parametrize(
    "content", [b"", b"this is not a zip file at all", b"PK\x03\x04garbage-zip-header"]
)
def test_corrupt_model_file_names_it_and_ites_train(tmp_path, content):
    path = tmp_path / "task_recognizer.npz"
    path.write_bytes(content)
    with pytest.raises(ModelFileError) as err:
        TaskRecognizer.load(path)
    assert str(path) in str(err.value) and "ites train" in str(err.value)


def test_model_file_with_pickled_objects_is_refused(tmp_path):
    path = tmp_path / "evil.npz"
    np.savez(path, weights=np.array([{"code": "runs"}], dtype=object), bias=np.zeros(2))
    with pytest.raises(ModelFileError, match="ites train"):
        TaskRecognizer.load(path)


def test_model_file_with_wrong_shapes_is_refused(tmp_path, recognizer):
    broken = TaskRecognizer(recognizer.weights[:10], recognizer.bias, recognizer.vocabulary,
                            recognizer.labels, meta=recognizer.meta)
    path = tmp_path / "short.npz"
    broken.save(path)
    with pytest.raises(ModelFileError, match="inconsistent shapes"):
        TaskRecognizer.load(path)


def test_cli_reports_a_missing_model_in_one_line(tmp_path):
    env = {"ITES_LANGUAGE__MODEL_FILE": str(tmp_path / "gone.npz"), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, "-m", "ites_agent.cli", "recognize", "grasp it"],
                          capture_output=True, text=True, env=env, cwd=PROJECT_ROOT, timeout=60)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "gone.npz" in lines[0] and "ites train" in lines[0]
    assert "Traceback" not in proc.stderr


def test_saved_model_round_trips_without_pickle(tmp_path, recognizer):
    path = tmp_path / "copy.npz"
    recognizer.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert all(data[k].dtype != object for k in data.files)
    again = TaskRecognizer.load(path)
    assert again.labels == recognizer.labels and again.vocabulary == recognizer.vocabulary
    np.testing.assert_array_equal(again.weights, recognizer.weights)


def test_committed_model_was_built_from_the_committed_corpus(recognizer):
    assert recognizer.meta["corpus_sha256"] == tasks.corpus_digest(load_corpus()), (
        "models/corpus changed since the model was trained: run `ites train`"
    )
    assert (MODELS / "task_recognizer.npz").stat().st_size < 5 * 1024 * 1024


def test_training_is_deterministic(tmp_path):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    rows = {
        "GRASP": ["grasp the cup", "grab the bottle", "take hold of the mug", "grip the pan"],
        "RELEASE": ["release the cup", "let go of it", "let go of the mug", "drop it"],
        "NONE": ["okay", "is it recording", "hold on", "let me start again"],
    }
    for label, texts in rows.items():
        (corpus / f"{label}.jsonl").write_text(
            "".join(json.dumps({"text": t, "task": label}) + "\n" for t in texts))
    a = tasks.train(corpus, tmp_path / "a.npz")
    tasks.train(corpus, tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert a.n_sentences == 12 and a.per_label == {"GRASP": 4, "NONE": 4, "RELEASE": 4}
    small = TaskRecognizer.load(tmp_path / "a.npz")
    small.abstain_below = 0.0
    assert small.recognize("let go of the cup").task == "RELEASE"


def test_corpus_errors_name_file_and_line(tmp_path):
    (tmp_path / "bad.jsonl").write_text(
        '{"text": "grasp it", "task": "GRASP"}\n{"text": "x", "task": "FLY"}\n')
    with pytest.raises(ItesError, match=r"bad.jsonl:2: unknown task label 'FLY'"):
        load_corpus(tmp_path)
    (tmp_path / "bad.jsonl").write_text("not json\n")
    with pytest.raises(ItesError, match=r"bad.jsonl:1"):
        load_corpus(tmp_path)
    with pytest.raises(ItesError, match="no training corpus"):
        load_corpus(tmp_path / "empty")


# ----------------------------------------------------------------------------- the data
def _testset() -> list[dict]:
    lines = (MODELS / "testset.jsonl").read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def test_corpus_has_at_least_100_distinct_sentences_per_label():
    pairs = load_corpus()
    for label in CLASS_LABELS:
        texts = [t for t, lab in pairs if lab == label]
        assert len({normalize_text(t) for t in texts}) >= 100, label
    normalized = [normalize_text(t) for t, _ in pairs]
    assert len(normalized) == len(set(normalized)), "duplicate corpus sentences"


def test_testset_is_separate_and_covers_every_label():
    corpus = {normalize_text(t) for t, _ in load_corpus()}
    rows = _testset()
    for label in CLASS_LABELS:
        assert sum(r["task"] == label for r in rows) >= 20, label
    overlap = [r["text"] for r in rows if normalize_text(r["text"]) in corpus]
    assert not overlap, overlap
    assert {r["style"] for r in rows} == {"plain", "chatty", "asr", "hard"}


def test_plain_testset_accuracy(recognizer):
    rows = [r for r in _testset() if r["style"] == "plain"]
    got = [r.best_guess for r in recognizer.recognize_many([r["text"] for r in rows])]
    accuracy = np.mean([g == r["task"] for g, r in zip(got, rows, strict=True)])
    assert accuracy >= 0.97, accuracy


def test_labels_match_the_task_catalogue():
    assert len(TASK_LABELS) == 14 and len(set(TASK_LABELS)) == 14
    try:
        from ites_agent.taskmodel import TASK_LABELS as CATALOGUE
    except ImportError:  # pragma: no cover - the task model module is the lead's
        pytest.skip("ites_agent.taskmodel not importable")
    assert set(TASK_LABELS) == set(CATALOGUE)


def test_normalize_text_ignores_case_and_punctuation():
    assert normalize_text("Grasp, the SPAM!") == normalize_text("grasp the spam")
    assert re.fullmatch(r"[a-z0-9' ]*", normalize_text("Don’t—drop it…"))


# ----------------------------------------------------------------------------- issue 19
# The phrasings issue 19 found unrecognized, in sentences that are in neither the corpus nor the
# held-out set: less common verbs, a typo, a hold beside the other hand's "while I", gripper
# words, a placing without its verb.
ISSUE_19_PHRASINGS = [
    ("Heave the toolbox up off the bench.", "PTG11"),
    ("Mince the chives.", "MTG1"),
    ("Nudge the saucer toward the teapot.", "PTG12"),
    ("Steady the jug.", "STG6"),
    ("Keep the tin still while I prise the lid off.", "STG6"),
    ("Close the gripper on the sponge.", "GRASP"),
    ("Open the gripper and let the sponge go.", "RELEASE"),
    ("grasp teh sponge", "GRASP"),
    ("relaese the sponge", "RELEASE"),
    ("Onto the plate with it.", "PTG13"),
]


@pytest.mark.parametrize(("text", "label"), ISSUE_19_PHRASINGS)
def test_issue_19_phrasings(recognizer, text, label):
    rec = recognizer.recognize(text)
    assert rec.task == label, (text, rec.task, rec.confidence)


def _heldout() -> list[dict]:
    lines = (MODELS / "testset_heldout.jsonl").read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def _trigrams(text: str) -> set[str]:
    padded = f" {normalize_text(text)} "
    return {padded[i:i + 3] for i in range(len(padded) - 2)}


def test_heldout_set_is_written_apart_from_the_corpus():
    corpus = [_trigrams(t) for t, _ in load_corpus()]
    rows = _heldout()
    assert {r["style"] for r in rows} == {"plain", "hard"}
    for label in CLASS_LABELS:
        assert sum(r["task"] == label for r in rows) >= 8, label
    near = []
    for r in rows:
        grams = _trigrams(r["text"])
        closest = max(len(grams & g) / len(grams | g) for g in corpus)
        if closest >= 0.8:  # the dedup rule of models/README.md
            near.append((r["text"], round(closest, 2)))
    assert not near, near


def test_heldout_accuracy_counts_unknown_wrong(recognizer):
    rows = _heldout()
    got = [r.task for r in recognizer.recognize_many([r["text"] for r in rows])]
    for style, aim in (("plain", 0.97), ("hard", 0.90)):
        pairs = [(g, r["task"]) for g, r in zip(got, rows, strict=True) if r["style"] == style]
        accuracy = np.mean([g == want for g, want in pairs])
        assert accuracy >= aim, (style, accuracy)


def test_character_ngrams_let_a_typo_land_near_its_word():
    right, typo, other = (set(tasks.char_ngrams(t)) for t in ("grasp", "grapss", "release"))
    assert len(right & typo) > len(right & other)
    assert tasks.char_ngrams("Grasp!") == tasks.char_ngrams("grasp")


def test_expected_calibration_error():
    conf = np.array([0.9] * 10)
    assert tasks.expected_calibration_error(conf, np.array([1] * 9 + [0])) == pytest.approx(0.0)
    assert tasks.expected_calibration_error(conf, np.zeros(10)) == pytest.approx(0.9)


def test_temperature_is_fitted_and_kept_in_the_file(tmp_path, recognizer):
    assert recognizer.temperature != 1.0 and "calibration" in recognizer.meta
    path = tmp_path / "copy.npz"
    recognizer.save(path)
    again = TaskRecognizer.load(path)
    assert again.temperature == recognizer.temperature
    assert again.char_vocabulary == recognizer.char_vocabulary
    overconfident = np.array([[10.0, 0.0], [10.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    assert tasks.fit_temperature(overconfident, ["a", "b", "a", "b"], ["a", "b"]) > 1.0
    underconfident = np.array([[0.5, 0.0], [0.0, 0.5]])
    assert tasks.fit_temperature(underconfident, ["a", "b"], ["a", "b"]) < 1.0
