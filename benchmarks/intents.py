"""How well the reply parser understands replies: intent and slot accuracy on the held-out test
split, ten-fold cross-validation on the training corpus, calibration, latency, the errors.

Run: `.venv/bin/python benchmarks/intents.py` (about two minutes on 2 cores: the ten folds refit
the classifier). `--quick` measures the test split and latency only; `--ablation` also fits
without the MiniLM block, to show what the embedding adds.

The test split (`models/intents/test.jsonl`) is kept out of training (the corpus generator
drops any reply it holds) and was written by hand in other styles; see models/intents/README.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ites_agent.language import intents as it  # noqa: E402

SLOT_NAMES = it.SLOTS


def expected_calibration_error(confidence: np.ndarray, correct: np.ndarray,
                               bins: int = 10) -> float:
    """Weighted gap between confidence and accuracy over equal-width confidence bins."""
    edges = np.linspace(0.0, 1.0, bins + 1)
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (confidence > lo) & (confidence <= hi)
        if inside.any():
            total += inside.mean() * abs(confidence[inside].mean() - correct[inside].mean())
    return float(total)


def slots_right(got: it.Intent, want: it.Reply) -> bool:
    """Every slot the label names is extracted exactly, and no other slot is set."""
    for name in SLOT_NAMES:
        value = getattr(got, name)
        expected = want.slots.get(name)
        if name == "new_text" and expected is not None:
            expected = it.clean_words(expected)
            value = it.clean_words(value) if value else value
        if value != expected:
            return False
    return True


def evaluate_test(replies: list[it.Reply]) -> dict:
    """Run `parse_intent` on every test reply."""
    rows = []
    for r in replies:
        got = it.parse_intent(r.text)
        rows.append((r, got))
    intent_ok = np.array([got.intent == r.intent for r, got in rows])
    slot_ok = np.array([got.intent == r.intent and slots_right(got, r) for r, got in rows])
    conf = np.array([got.confidence for _, got in rows])
    by_style: dict[str, list[bool]] = {}
    for (r, _), ok in zip(rows, intent_ok, strict=True):
        by_style.setdefault(r.style, []).append(bool(ok))
    return {"rows": rows, "intent_acc": float(intent_ok.mean()), "full_acc": float(slot_ok.mean()),
            "ece": expected_calibration_error(conf, intent_ok.astype(float)),
            "conf_right": float(conf[intent_ok].mean()) if intent_ok.any() else 0.0,
            "conf_wrong": float(conf[~intent_ok].mean()) if (~intent_ok).any() else float("nan"),
            "by_style": {k: (sum(v) / len(v), len(v)) for k, v in sorted(by_style.items())}}


def cross_validate(replies: list[it.Reply], folds: int, use_embedding: bool = True) -> dict:
    """Ten-fold CV of the classifier on the training corpus (slots are rules: not refitted)."""
    lexical, embedded = it.corpus_views([r.text for r in replies])
    labels = [r.intent for r in replies]
    embeddings = it.embed_views(embedded)
    logits = it.out_of_fold_logits(lexical, labels, embeddings, folds=folds,
                                   use_embedding=use_embedding)
    classes = [lab for lab in it.CLASS_LABELS if lab in set(labels)]
    t = it.default_model().temperature
    z = logits / t
    z -= z.max(axis=1, keepdims=True)
    p = np.exp(z)
    p /= p.sum(axis=1, keepdims=True)
    pred = [classes[i] for i in p.argmax(axis=1)]
    correct = np.array([a == b for a, b in zip(pred, labels, strict=True)])
    return {"acc": float(correct.mean()),
            "ece": expected_calibration_error(p.max(axis=1), correct.astype(float))}


def latency(texts: list[str], repeats: int = 3) -> dict:
    """Seconds of the first call (model and encoder load) and per reply after it."""
    it._models.clear()
    started = time.perf_counter()
    it.parse_intent("merge 2 and 3")
    first = time.perf_counter() - started
    times, again = [], []
    for _ in range(repeats):
        it._embedding.cache_clear()
        for t in texts:  # a reply not heard before: the encoder runs
            s = time.perf_counter()
            it.parse_intent(t)
            times.append(time.perf_counter() - s)
        for t in texts:  # the same reply again ("yes", "undo"): its embedding is cached
            s = time.perf_counter()
            it.parse_intent(t)
            again.append(time.perf_counter() - s)
    from ites_agent.language.embedding import embed

    encoder = []
    for t in texts:
        s = time.perf_counter()
        embed([t])
        encoder.append(time.perf_counter() - s)
    return {"first_s": first, "median_ms": 1000 * statistics.median(times),
            "p95_ms": 1000 * float(np.percentile(times, 95)),
            "encoder_ms": 1000 * statistics.median(encoder),
            "again_ms": 1000 * statistics.median(again)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="test split and latency only")
    parser.add_argument("--ablation", action="store_true", help="also fit without MiniLM")
    parser.add_argument("--folds", type=int, default=10)
    args = parser.parse_args()

    train = it.load_replies(it.TRAIN_FILE)
    test = it.load_replies(it.TEST_FILE)
    train_keys = {it.clean_words(r.text) for r in train}
    overlap = sum(it.clean_words(r.text) in train_keys for r in test)
    print(f"corpus: {len(train)} training replies ({min(Counter(r.intent for r in train).values())}"
          f"+ per intent), {len(test)} test replies, {overlap} test replies also in training")

    lat = latency([r.text for r in test])
    res = evaluate_test(test)
    print(f"held-out test split: intent {res['intent_acc']:.1%}, intent+slots {res['full_acc']:.1%}"
          f" ({len(test)} replies)")
    styles = res["by_style"].items()
    print("  by style: " + ", ".join(f"{k} {a:.0%} of {n}" for k, (a, n) in styles))
    print(f"  calibration: ECE {res['ece']:.3f}; mean confidence {res['conf_right']:.2f} when "
          f"right, {res['conf_wrong']:.2f} when wrong")
    print(f"latency: first call {lat['first_s']:.2f} s (loads the model and MiniLM), then "
          f"median {lat['median_ms']:.1f} ms, p95 {lat['p95_ms']:.1f} ms per reply "
          f"(of which the MiniLM encoder alone: median {lat['encoder_ms']:.1f} ms); a reply "
          f"said before: median {lat['again_ms']:.2f} ms")
    errors = [(r, g) for r, g in res["rows"] if g.intent != r.intent or not slots_right(g, r)]
    confusion = Counter((r.intent, g.intent) for r, g in errors if g.intent != r.intent)
    print("confusion of the errors (expected -> got: count): "
          + (", ".join(f"{a}->{b}: {n}" for (a, b), n in confusion.most_common()) or "none"))
    for r, g in errors:
        got = {k: getattr(g, k) for k in SLOT_NAMES if getattr(g, k) is not None}
        print(f"  {r.intent:8s} -> {g.intent:8s} {g.confidence:.2f} {r.text!r} "
              f"want {r.slots} got {got}")
    if args.quick:
        return
    cv = cross_validate(train, args.folds)
    print(f"{args.folds}-fold CV on the training corpus: intent {cv['acc']:.1%}, "
          f"ECE {cv['ece']:.3f}")
    if args.ablation:
        lexical, embedded = it.corpus_views([r.text for r in train])
        labels = [r.intent for r in train]
        emb = it.embed_views(embedded)
        plain = it.fit(lexical, labels, emb, use_embedding=False)
        plain.temperature = it.default_model().temperature
        ok = 0
        for r in test:
            got = it.parse_intent(r.text, model=plain)
            ok += got.intent == r.intent
        print(f"ablation without MiniLM: held-out intent {ok / len(test):.1%}")


if __name__ == "__main__":
    main()
