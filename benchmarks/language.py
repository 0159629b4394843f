"""Benchmark of the language stage: task recognition accuracy, speed, size.

Prints, as issue 5 asks:
- ten-fold stratified cross-validation on the corpus (models/corpus) for our classifier
  (logistic regression on MiniLM embeddings + word n-grams) beside the paper's setup (a random
  forest on fixed sentence embeddings; the paper used BERT, here the same MiniLM) and a
  first-verb lookup table like the paper's public code;
- accuracy on the separate test set (models/testset.jsonl), overall and per style, with the
  abstention rate and the accuracy on the answers given;
- accuracy on the held-out set written apart from the corpus (models/testset_heldout.jsonl,
  see models/README.md): plain and hard (typos, narration, "while" clauses, no verb), UNKNOWN
  counted wrong, per part (A: written first; B: written last, never used to change the
  corpus), with the expected calibration error (15 bins) of the confidences; aims: plain
  >= 97 %, hard >= 90 %, ECE <= 0.05;
- every transcript of the real demonstrations (../shared/data/demos/ground_truth.json), alone
  and through the sequence rules;
- the load time of the encoder and of a first recognition in fresh processes, and the wall
  time of `ites recognize` (aim: under 3 s);
- how far the ONNX encoder's embeddings are from the torch ones the classifier was trained on;
- latency per sentence after loading, model size.

Run: .venv/bin/python benchmarks/language.py [--model FILE] [--sections load,cv,testset,heldout,
encoder,demos,latency]   (a few minutes on a quiet 2-core machine; `--model` measures another
model file, e.g. the previous commit's, on the test sets)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ites_agent.config import load_settings  # noqa: E402
from ites_agent.language import tasks as T  # noqa: E402

FIRST_VERB_TABLE = {
    "grasp": "GRASP", "release": "RELEASE", "pick": "PTG11", "bring": "PTG12", "move": "PTG12",
    "place": "PTG13", "open": "PTG51", "close": "PTG53", "wipe": "STG2", "peel": "STG3",
    "pour": "STG5", "hold": "STG6", "cut": "MTG1",
}
"""13 verbs -> tasks, the idea of the paper's public code (first verb found wins; else NONE)."""


def first_verb(text: str) -> str:
    """The task of the first verb of the table in `text` (NONE when there is none)."""
    for word in T.normalize_text(text).split():
        if word in FIRST_VERB_TABLE:
            return FIRST_VERB_TABLE[word]
    return T.NONE


def timed(fn, *args, **kwargs):
    """(fn's result, seconds it took)."""
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


FRESH_PHASES = {
    "imports": "imports (cli, settings, tasks)",
    "encoder": "MiniLM encoder load",
    "spacy": "spaCy parser load",
    "recognition": "first recognize_many(1 text)",
    "total": "first recognition, all included",
}
_FRESH = """
import json, sys, time
t0 = time.perf_counter()
import ites_agent.cli
from ites_agent.language.tasks import TaskRecognizer
from ites_agent.language import embedding, objects
recognizer = TaskRecognizer.load()
t1 = time.perf_counter(); embedding.get_embedder()
t2 = time.perf_counter(); objects.get_nlp()
t3 = time.perf_counter(); recognizer.recognize_many(["grasp the cup"])
t4 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "encoder": t2 - t1, "spacy": t3 - t2,
                  "recognition": t4 - t3, "total": t4 - t0,
                  "torch": "torch" in sys.modules}))
"""


def fresh_process_load() -> dict:
    """Load phases of a first recognition, timed inside a new interpreter."""
    out = subprocess.run([sys.executable, "-c", _FRESH], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert not result["torch"], "a first recognition imported torch"
    return result


def cli_wall() -> float:
    """Wall time of `ites recognize "grasp the cup"` in a new process, start to exit."""
    ites = Path(sys.executable).with_name("ites")
    start = time.perf_counter()
    subprocess.run([str(ites), "recognize", "grasp the cup"], capture_output=True, check=True)
    return time.perf_counter() - start


def encoder_difference(texts: list[str], emb: np.ndarray, recognizer, ttexts, temb) -> None:
    """Compare the ONNX embeddings with torch's (the encoder the classifier was trained on)."""
    from ites_agent.language.encoder_export import torch_embed

    (old, t_old) = timed(torch_embed, texts)
    diff = np.abs(old - emb)
    decimals = T.EMBEDDING_DECIMALS
    flips = int(np.sum(np.round(old, decimals) != np.round(emb, decimals)))
    told = torch_embed(ttexts)
    new_pred = [task for task, _, _ in recognizer.classify(ttexts, temb)]
    old_pred = [task for task, _, _ in recognizer.classify(ttexts, told)]
    changed = sum(a != b for a, b in zip(new_pred, old_pred, strict=True))
    print(f"\n## ONNX encoder vs the torch one (corpus, {len(texts)} sentences; torch took "
          f"{t_old:.1f} s)")
    print(f"max abs difference per component   {diff.max():.1e} (mean {diff.mean():.1e})")
    print(f"components whose {decimals}-decimal rounding differs (training input): {flips} of "
          f"{diff.size}")
    print(f"test-set answers that differ        {changed} of {len(ttexts)}; max abs difference "
          f"{np.abs(told - temb).max():.1e}")


SECTIONS = ("load", "cv", "testset", "heldout", "encoder", "demos", "latency")
HELDOUT = ROOT / "models" / "testset_heldout.jsonl"


def heldout_figures(recognizer, embed) -> None:
    """Accuracy (UNKNOWN counted wrong) and calibration on the held-out set, per part/style."""
    rows = [json.loads(line) for line in HELDOUT.read_text(encoding="utf-8").splitlines()
            if line.strip()]
    texts = [r["text"] for r in rows]
    results = recognizer.classify(texts, embed(texts))
    gold = np.array([r["task"] for r in rows])
    got = np.array([task for task, _, _ in results])
    best = np.array([max(s, key=s.get) for _, _, s in results])
    conf = np.array([c for _, c, _ in results])
    style = np.array([r["style"] for r in rows])
    part = np.array([r.get("part", "A") for r in rows])
    kind = np.array([r.get("kind", r["style"]) for r in rows])
    print(f"\n## held-out set written apart from the corpus ({len(rows)} sentences, "
          f"{HELDOUT.name}; UNKNOWN counted wrong; abstain below {recognizer._threshold()})")
    print(f"{'subset':22} {'n':>4} {'right':>7} {'unknown':>8} {'ECE':>6}")

    def line(name: str, mask: np.ndarray) -> None:
        right = np.mean(got[mask] == gold[mask])
        ece = T.expected_calibration_error(conf[mask], best[mask] == gold[mask])
        print(f"{name:22} {mask.sum():4d} {right * 100:6.1f}% "
              f"{np.mean(got[mask] == T.UNKNOWN) * 100:7.1f}% {ece:6.3f}")

    for s in ("plain", "hard"):
        line(f"{s} (aim {'97' if s == 'plain' else '90'} %)", style == s)
        for p in ("A", "B"):
            line(f"  {s}, part {p}", (style == s) & (part == p))
    for k in sorted(set(kind[style == "hard"])):
        line(f"  hard: {k}", (style == "hard") & (kind == k))
    line("all (ECE aim 0.05)", np.ones(len(rows), bool))
    for r, g, c in zip(rows, got, conf, strict=True):
        if g != r["task"]:
            print(f"  wrong: {r['task']:7} -> {g:7} ({c:.2f}, {r['style']}/{r.get('kind')}) "
                  f"{r['text']}")


def main() -> None:
    """Print the figures of the chosen sections."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, help="model file to measure (default: settings)")
    parser.add_argument("--sections", default=",".join(SECTIONS))
    args = parser.parse_args()
    sections = set(args.sections.split(","))
    settings = load_settings()
    print("language benchmark (timings are noisy while other jobs share the 2 cores)")

    # ------------------------------------------------------------------ loading
    if "load" in sections:
        print("\n## loading, in fresh processes (median of 3; aim: a first recognition under 3 s)")
        fresh = [fresh_process_load() for _ in range(3)]
        for key, name in FRESH_PHASES.items():
            print(f"{name:34} {np.median([f[key] for f in fresh]):5.2f} s "
                  f"(runs: {', '.join(f'{f[key]:.2f}' for f in fresh)})")
        walls = [cli_wall() for _ in range(3)]
        label = '`ites recognize "grasp the cup"`'
        print(f"{label:34} {np.median(walls):5.2f} s wall "
              f"(runs: {', '.join(f'{w:.2f}' for w in walls)}; "
              f"load average {os.getloadavg()[0]:.2f})")
    model_path = Path(args.model or settings.language.model_file)
    recognizer, t_file = timed(T.TaskRecognizer.load, model_path)
    from ites_agent.language import embedding, objects

    _, t_embedder = timed(embedding.get_embedder)
    _, t_spacy = timed(objects.get_nlp)
    print("in this process:")
    print(f"model file          {model_path.name}: {model_path.stat().st_size / 1024:.0f} KiB, "
          f"{len(recognizer.vocabulary)} word features, loads in {t_file * 1000:.0f} ms")
    encoder_file = embedding.get_embedder().encoder_file
    print(f"MiniLM encoder      loads in {t_embedder:.2f} s (ONNX Runtime, "
          f"{encoder_file.stat().st_size / 2**20:.0f} MB {encoder_file})")
    print(f"spaCy parser        loads in {t_spacy:.2f} s")
    print(f"total first load    {t_file + t_embedder + t_spacy:.2f} s")
    print(f"temperature         {recognizer.temperature} (calibration: "
          f"{recognizer.meta.get('calibration', 'none')}); "
          f"{len(recognizer.char_vocabulary)} character n-grams")
    if "heldout" in sections:
        heldout_figures(recognizer, embedding.embed)

    # ------------------------------------------------------------------ corpus CV
    pairs = T.load_corpus(settings.language.corpus_dir)
    texts = np.array([t for t, _ in pairs], dtype=object)
    labels = np.array([lab for _, lab in pairs])
    emb, t_emb = timed(embedding.embed, list(texts))
    if "cv" in sections:
        cross_validate(texts, labels, emb, t_emb, recognizer.temperature)
    if "testset" in sections or "encoder" in sections:
        old_testset(recognizer, embedding, texts, labels, emb, sections)
    if "demos" in sections:
        demos(recognizer)
    if "latency" in sections:
        latency(recognizer)


def cross_validate(texts, labels, emb, t_emb, temperature: float) -> None:
    """Ten-fold CV of ours beside the paper's forest and the first-verb table; the folds'
    answers with the trained model's temperature give the CV calibration error."""
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.model_selection import StratifiedKFold

    print(f"\n## ten-fold cross-validation on the corpus ({len(texts)} sentences, "
          f"{len(set(labels))} labels, min {min(Counter(labels).values())} per label; "
          f"embedded in {t_emb:.1f} s)")
    folds = StratifiedKFold(n_splits=10, shuffle=True, random_state=0)
    acc = defaultdict(list)
    confusions: Counter = Counter()
    conf_all, right_all = [], []
    for train_idx, test_idx in folds.split(texts, labels):
        ours = T.fit(list(texts[train_idx]), list(labels[train_idx]), emb[train_idx])
        ours.temperature = temperature
        probs = ours.predict_proba(list(texts[test_idx]), emb[test_idx])
        pred = np.array(ours.labels)[probs.argmax(axis=1)]
        acc["ours"].append(float(np.mean(pred == labels[test_idx])))
        conf_all.extend(probs.max(axis=1))
        right_all.extend(pred == labels[test_idx])
        confusions.update((g, p) for g, p in zip(labels[test_idx], pred, strict=True) if g != p)
        forest = RandomForestClassifier(n_estimators=300, random_state=0, n_jobs=1)
        forest.fit(emb[train_idx], labels[train_idx])
        acc["forest"].append(float(np.mean(forest.predict(emb[test_idx]) == labels[test_idx])))
        verb = [first_verb(t) for t in texts[test_idx]]
        acc["verb"].append(float(np.mean(np.array(verb) == labels[test_idx])))
    names = {"ours": "ours: logistic regression on MiniLM + word + character n-grams",
             "forest": "paper's setup: random forest (300 trees) on fixed MiniLM embeddings",
             "verb": "first-verb lookup, 13 words (like the paper's public code)"}
    for key, name in names.items():
        print(f"{name:72} {np.mean(acc[key]) * 100:5.1f}% (+-{np.std(acc[key]) * 100:.1f})")
    ece = T.expected_calibration_error(np.array(conf_all), np.array(right_all))
    print(f"ours, expected calibration error of the folds' answers (temperature {temperature}): "
          f"{ece:.3f}")
    print("most frequent CV confusions (gold -> predicted):",
          ", ".join(f"{g}->{p} x{n}" for (g, p), n in confusions.most_common(6)))


def old_testset(recognizer, embedding, texts, labels, emb, sections: set[str]) -> None:
    """The project's first test split (models/testset.jsonl, per style) and the ONNX check."""
    from sklearn.ensemble import RandomForestClassifier

    lines = (ROOT / "models" / "testset.jsonl").read_text(encoding="utf-8").splitlines()
    rows = [json.loads(line) for line in lines if line.strip()]
    ttexts = [r["text"] for r in rows]
    gold = np.array([r["task"] for r in rows])
    styles = np.array([r["style"] for r in rows])
    temb = embedding.embed(ttexts)
    if "testset" in sections:
        results = recognizer.classify(ttexts, temb)
        best = np.array([max(s, key=s.get) for _, _, s in results])
        answered = np.array([task != T.UNKNOWN for task, _, _ in results])
        forest = RandomForestClassifier(n_estimators=300, random_state=0, n_jobs=1)
        fpred = forest.fit(emb, labels).predict(temb)
        vpred = np.array([first_verb(t) for t in ttexts])
        print(f"\n## the project's first test set ({len(rows)} sentences, {len(set(gold))} "
              f"labels, min {min(Counter(gold).values())} per label; models/testset.jsonl)")
        print(f"{'style':8} {'n':>4} {'ours':>7} {'answered':>9} {'right|ans':>10} "
              f"{'forest':>7} {'verb':>6}")
        for style in ["plain", "chatty", "asr", "hard", "all"]:
            mask = np.ones(len(rows), bool) if style == "all" else styles == style
            right = best[mask] == gold[mask]
            ans = answered[mask]
            print(f"{style:8} {mask.sum():4d} {right.mean() * 100:6.1f}% "
                  f"{ans.mean() * 100:8.1f}% "
                  f"{(right & ans).sum() / max(ans.sum(), 1) * 100:9.1f}% "
                  f"{np.mean(fpred[mask] == gold[mask]) * 100:6.1f}% "
                  f"{np.mean(vpred[mask] == gold[mask]) * 100:5.1f}%")
        print(f"(abstain threshold {recognizer._threshold()}; 'ours' counts the best class even "
              "when abstaining)")
        for r, p, (_, conf, _) in zip(rows, best, results, strict=True):
            if p != r["task"]:
                print(f"  wrong: {r['task']:7} -> {p:7} ({conf:.2f}, {r['style']}) {r['text']}")
    if "encoder" in sections:
        encoder_difference(list(texts), emb, recognizer, ttexts, temb)


def demos(recognizer) -> None:
    """Every caption text of the real demonstrations, alone and through the sequence rules."""
    from ites_agent.language.sequence import recognize_sequence

    gt_path = Path(os.environ.get("ITES_DEMOS_DIR", ROOT.parent / "shared" / "data" / "demos"))
    gt_path = gt_path / "ground_truth.json"
    print("\n## real demonstrations")
    if not gt_path.is_file():
        print(f"skipped: {gt_path} not found")
        return
    videos = json.loads(gt_path.read_text())["videos"]
    sentences, expected = [], []
    for video in videos:
        for step in video["steps"]:
            sentences.append(step.get("sentence") or step["text"])
            expected.append(step["label"])
    alone = recognizer.recognize_many(sentences)
    ok = sum(r.task == g for r, g in zip(alone, expected, strict=True))
    print(f"each sentence alone: {ok}/{len(expected)} right")
    for r, g in zip(alone, expected, strict=True):
        if r.task != g:
            print(f"  wrong: {r.text!r} -> {r.task}, expected {g}")
    total = right = 0
    for video in videos:
        result = recognize_sequence([s["text"] for s in video["steps"]], recognizer)
        got = [s.task for s in result.steps]
        want = [s["label"] for s in video["steps"]]
        right += sum(a == b for a, b in zip(got, want, strict=True))
        total += len(want)
        by_context = [s.text for s in result.steps if s.decided_by == "context"]
        print(f"  {video['name']:6} caption texts in sequence: "
              f"{sum(a == b for a, b in zip(got, want, strict=True))}/{len(want)} "
              f"(decided by context: {by_context}; warnings: {len(result.warnings)})")
    print(f"caption texts through the sequence rules: {right}/{total} right")


def latency(recognizer) -> None:
    """Per-sentence latency after loading, and the reply parser's for comparison."""
    lines = (ROOT / "models" / "testset.jsonl").read_text(encoding="utf-8").splitlines()
    ttexts = [json.loads(line)["text"] for line in lines if line.strip()]
    sample = ttexts[:60]
    for text in sample:  # warm: the first runs of each input shape are slower
        recognizer.recognize(text)
    start = time.perf_counter()
    for text in sample:
        recognizer.recognize(text)
    single = (time.perf_counter() - start) / len(sample)
    _, batch = timed(recognizer.recognize_many, ttexts)
    start = time.perf_counter()
    for text in sample:
        recognizer.classify([text])
    classify_only = (time.perf_counter() - start) / len(sample)
    print("\n## latency after loading")
    print(f"recognize(text), one at a time     {single * 1000:6.1f} ms per sentence")
    print(f"  of which task only (no spaCy)    {classify_only * 1000:6.1f} ms per sentence")
    print(f"recognize_many({len(ttexts)} texts)         "
          f"{batch / len(ttexts) * 1000:6.1f} ms per sentence")
    from ites_agent.language.intents import parse_intent

    replies = ["yes", "merge 2 and 3", "um march with the previous one",
               "segment 3 says close the fridge", "step 2 is grasping", "no"] * 20
    parse_intent("warm up")
    _, t_int = timed(lambda: [parse_intent(r) for r in replies])
    print(f"parse_intent(reply)                {t_int / len(replies) * 1000:6.2f} ms per reply")


if __name__ == "__main__":
    main()
