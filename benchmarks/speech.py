"""Speech figures: recognition of the real demonstrators' instructions, commands, end of turn.

Run: `.venv/bin/python benchmarks/speech.py [--sections context,instructions,guard,commands,turns]`

0. context (issue 19): stage 1's own transcription (`pipeline.stage1`) on the three real
   demonstrations, with the ground truth's pauses as the segments, both ways: clip by clip
   (`hear_clips`: each instruction clip alone) and in context (`hear_in_context`: the whole
   recording decoded once per pass, each segment given the words timed in its span); then the
   pass that hears out-of-sequence steps again, as `ites encode` runs it. Word error rate
   against the spoken sentences, every step's task (through the sequence rules, as stage 2
   recognizes them), time per instruction, and the words marked low-confidence.

1. instructions: every step's pause of the three real demonstrations (ground_truth.json's
   pause_start..pause_end at 30 fps) transcribed by whisper-base without biasing, with the
   verbs only, with verbs + the scene's object name but no leak guard, and the default (verbs +
   object + guard). Word error rate against the spoken sentence; the share of steps whose task
   comes out right (the trained task recognizer of ites_agent.language, UNKNOWN counted wrong;
   and a plain first-verb check); prompt words that leaked; latency and real-time factor.
2. guard: the annotated speech +-0.5 s decoded with a longer list-style prompt (which leaks
   more), raw and guarded: leaked words and word error rate.
3. commands: review replies synthesized with piper and espeak-ng, pocketsphinx's grammar vs
   whisper with the command prompt: exact-match accuracy (out-of-grammar replies included) and
   latency.
4. turns: end-of-turn delay (decision time - end of speech) on piper sentences and on the real
   recordings streamed in 32 ms chunks.
Peak memory (max RSS of this process) at the end. Timing figures depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RATE = 16000
FPS = 30.0
DIGITS = {
    str(i): w
    for i, w in enumerate(
        "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen "
        "fifteen sixteen seventeen eighteen nineteen twenty".split()
    )
}


def demos_dir() -> Path:
    """Where the real demonstrations are (ITES_DEMOS_DIR or ../shared/data/demos)."""
    env = os.environ.get("ITES_DEMOS_DIR")
    return Path(env) if env else ROOT.parent / "shared" / "data" / "demos"


def tokens(text: str) -> list[str]:
    """Normalized word tokens, digits spelled out (whisper writes 2, the reference two)."""
    from ites_agent.speech.vocabulary import normalize

    return [DIGITS.get(t, t) for t in normalize(text)]


def edit_distance(ref: list[str], hyp: list[str]) -> int:
    """Word-level Levenshtein distance."""
    d = list(range(len(hyp) + 1))
    for i, r in enumerate(ref, 1):
        prev, d[0] = d[0], i
        for j, h in enumerate(hyp, 1):
            prev, d[j] = d[j], min(d[j] + 1, d[j - 1] + 1, prev + (r != h))
    return d[-1]


VERB_TABLE = [
    ("your hand", "PTG12"),
    ("grasp", "GRASP"),
    ("grab", "GRASP"),
    ("pick", "PTG11"),
    ("lift", "PTG11"),
    ("bring", "PTG12"),
    ("carry", "PTG12"),
    ("move", "PTG12"),
    ("place", "PTG13"),
    ("put", "PTG13"),
    ("release", "RELEASE"),
    ("let go", "RELEASE"),
]


def verb_check(text: str) -> str:
    """The task of the earliest task word in the text (a deliberately simple baseline)."""
    t = " " + " ".join(tokens(text)) + " "
    hits = [(t.find(" " + k), label) for k, label in VERB_TABLE if (" " + k) in t]
    return min(hits)[1] if hits else "UNKNOWN"


def leaked(ref: str, hyp: str, prompt: str | None) -> int:
    """Prompt words in the hypothesis beyond what the reference holds."""
    if not prompt:
        return 0
    words = set(tokens(prompt))
    extra = Counter(tokens(hyp)) - Counter(tokens(ref))
    return sum(n for w, n in extra.items() if w in words)


def load_steps():
    """Every step of the three demonstrations with its audio, pause and speech span."""
    from ites_agent.media import read_audio

    gt = json.loads((demos_dir() / "ground_truth.json").read_text())
    steps = []
    for video in gt["videos"]:
        audio = read_audio(demos_dir() / video["file"], RATE)
        obj = "spam" if video["name"] == "place" else "juice"
        for i, s in enumerate(video["steps"]):
            steps.append(
                {
                    "video": video["name"],
                    "index": i,
                    "label": s["label"],
                    "ref": s.get("sentence", s["text"]),
                    "object": obj,
                    "audio": audio,
                    "pause": (s["pause_start"] / FPS, (s["pause_end"] + 1) / FPS),
                    "speech": (s["speech_start"] / FPS, (s["speech_end"] + 1) / FPS),
                }
            )
    return steps


def cut(audio: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Samples between `lo` and `hi` seconds."""
    return audio[int(max(0.0, lo) * RATE) : int(hi * RATE)]


def rss_mb() -> float:
    """Resident memory of this process now."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def task_recognizer():
    """The trained task recognizer of the language stage, or None."""
    try:
        from ites_agent.language.tasks import default_recognizer

        r = default_recognizer()
        r.recognize("grasp the cup")
        return r
    except Exception as exc:  # the language stage may not be built here
        print(f"  (task recognizer unavailable: {exc}; using the verb check only)")
        return None


def section_instructions(steps, whisper_cls, model_dir) -> None:
    """Section 1: real instructions, four biasing configurations."""
    print("\n== 1. instructions: each step's pause of the real demonstrations (21 steps)")
    tasks = task_recognizer()
    configs = [
        ("plain (no biasing)", dict(biasing=False, guard=False), False),
        ("verb-list prompt + object + guard", dict(prompt_fn=list_prompt), True),
        ("teaching prompt, no object + guard", dict(), False),
        ("teaching prompt + object, no guard", dict(guard=False), True),
        ("teaching prompt + object + guard (default)", dict(), True),
    ]
    header = (
        f"{'configuration':40} {'WER':>6} {'task ok':>8} {'verb ok':>8} {'leaks':>6} "
        f"{'lat mean':>9} {'lat max':>8} {'RTF':>6}"
    )
    print(header)
    details = {}
    for name, options, with_object in configs:
        rec = whisper_cls(model_dir, **options)
        errors = words = ok = vok = leaks = 0
        latencies, audio_s, rows = [], 0.0, []
        for st in steps:
            clip = cut(st["audio"], *st["pause"])
            hints = [st["object"]] if with_object else []
            t0 = time.perf_counter()
            tr = rec.transcribe(clip, RATE, hints=hints)
            latencies.append(time.perf_counter() - t0)
            audio_s += len(clip) / RATE
            ref, hyp = tokens(st["ref"]), tokens(tr.text)
            errors += edit_distance(ref, hyp)
            words += len(ref)
            task = (
                tasks.recognize(tr.text).task if tasks and tr.text else ("NONE" if tasks else "-")
            )
            ok += task == st["label"]
            vok += verb_check(tr.text) == st["label"]
            leaks += leaked(st["ref"], tr.text, rec.last.prompt if rec.last else None)
            rows.append((st, tr.text, task, rec.last.dropped if rec.last else []))
        n = len(steps)
        print(
            f"{name:40} {errors / words:6.3f} {ok:>4}/{n:<3} {vok:>4}/{n:<3} {leaks:>6} "
            f"{np.mean(latencies):8.2f}s {np.max(latencies):7.2f}s {sum(latencies) / audio_s:6.3f}"
        )
        details[name] = rows
    print("\n  per step, default configuration (reference | transcript | task | guard dropped):")
    for st, text, task, dropped in details["teaching prompt + object + guard (default)"]:
        mark = "ok " if task == st["label"] else "BAD"
        print(
            f"  {mark} {st['video']:5} {st['index']} {st['label']:7} {st['ref']:22} | "
            f"{text:28} | {task:7} {dropped or ''}"
        )
    print("\n  plain whisper per step (for comparison):")
    for st, text, task, _ in details["plain (no biasing)"]:
        mark = "ok " if task == st["label"] else "BAD"
        print(f"  {mark} {st['video']:5} {st['index']} {st['ref']:22} | {text:28} | {task}")


def list_prompt(hints) -> str:
    """The comma-separated form tried first: "Move your hand here; grasp, pick up, ... the X."."""
    from ites_agent.speech.vocabulary import CORE_VERBS, _clean_hints

    objects = _clean_hints(hints)[:3] or ["object"]
    return f"Move your hand here; {', '.join(CORE_VERBS)} the {' or the '.join(objects)}."


def section_guard(steps, whisper_cls, model_dir) -> None:
    """Section 2: the leak guard on prompts that leak and hallucinate."""
    from ites_agent.speech.vocabulary import whisper_prompt

    print("\n== 2. leak guard: annotated speech +-0.5 s decoded with a prompt, raw vs guarded")
    rec = whisper_cls(model_dir)
    forms = [
        (
            "reordered verb list",
            lambda o: f"Grasp, pick up, move, bring, place, release the {o}; move your hand here.",
        ),
        ("teaching prompt", lambda o: whisper_prompt([o])),
    ]
    for name, make in forms:
        guard_stress(steps, rec, name, make)


def guard_stress(steps, rec, name, make) -> None:
    """Raw prompted passes vs the guard with one prompt form."""
    from ites_agent.speech import vad
    from ites_agent.speech.vocabulary import guard_words, needs_fill, words_text

    raw_err = g_err = words = raw_leak = g_leak = raw_extra = g_extra = 0
    examples = []
    for st in steps:
        clip = cut(st["audio"], st["speech"][0] - 0.5, st["speech"][1] + 0.5)
        prompt = make(st["object"])
        prompted = rec.decode(clip, prompt)
        raw = words_text(prompted.words)
        speech = vad.speech_intervals(clip, RATE)
        result = guard_words(prompted.words, speech)
        if needs_fill(result, len(prompted.words)):
            result = guard_words(prompted.words, speech, rec.decode(clip, None).words)
        ref = tokens(st["ref"])
        raw_err += edit_distance(ref, tokens(raw))
        g_err += edit_distance(ref, tokens(result.text))
        words += len(ref)
        raw_leak += leaked(st["ref"], raw, prompt)
        g_leak += leaked(st["ref"], result.text, prompt)
        raw_extra += max(0, len(tokens(raw)) - len(ref))
        g_extra += max(0, len(tokens(result.text)) - len(ref))
        if result.dropped:
            examples.append((st["ref"], raw, result.text))
    print(
        f"  {name}: raw WER {raw_err / words:.3f}, leaked prompt words {raw_leak}, "
        f"extra words {raw_extra} | guarded WER {g_err / words:.3f}, leaked {g_leak}, "
        f"extra {g_extra}; {len(examples)} utterances had words dropped"
    )
    for ref, raw, guarded in examples[:4]:
        print(f"    {ref!r}: {raw!r} -> {guarded!r}")


COMMANDS_IN = [
    "Yes.",
    "No.",
    "Okay.",
    "Correct.",
    "Wrong.",
    "Ignore it.",
    "Ignore segment two.",
    "Keep it.",
    "Merge them.",
    "Merge three and four.",
    "Merge with the previous one.",
    "Merge with the next one.",
    "Undo.",
    "Help.",
    "Do it again.",
    "That's all.",
    "Step two is grasping.",
    "Segment five is placing.",
    "Leave it out.",
    "Repeat.",
]
COMMANDS_OUT = [
    "Segment three says close the fridge.",
    "No, it says grab the mug.",
    "What did you say?",
    "Open the drawer.",
]


SYNTHETIC_SCRIPTS = (
    [("Move your hand here.", "PTG12"), ("Grasp the mug.", "GRASP"), ("Pick up the mug.", "PTG11"),
     ("Bring the mug.", "PTG12"), ("Place the mug.", "PTG13"), ("Release the mug.", "RELEASE"),
     ("Move your hand here.", "PTG12")],
    [("Grasp the bottle.", "GRASP"), ("Pick up the bottle.", "PTG11"),
     ("Pour the water into the cup.", "STG5"), ("Place the bottle.", "PTG13"),
     ("Release the bottle.", "RELEASE")],
    [("Open the drawer.", "PTG31"), ("Grasp the sponge.", "GRASP"), ("Wipe the table.", "STG2"),
     ("Release the sponge.", "RELEASE"), ("Close the drawer.", "PTG33")],
)
"""Stop-and-go scripts the synthetic demonstrations say, one instruction per pause."""
SYNTHETIC_VOICES = (("piper joe (en-US)", "piper", None), ("espeak en-us", "espeak", "en-us"),
                    ("espeak en-gb-scotland", "espeak", "en-gb-scotland"))
SYNTHETIC_SNR_DB = 15.0
"""White noise this far below the speech's power (a fan, a room)."""


def synthetic_demos(root: Path) -> list[tuple[str, Path, dict]]:
    """Each script in each voice as a recording: 1.5 s of noise, then each instruction followed
    by 2.5 s of noise (the movement), at `SYNTHETIC_SNR_DB`; its pauses are the speech +-0.5 s
    (what a still hand around an instruction looks like to the segmenter), at 30 fps."""
    from ites_agent import media
    from ites_agent.speech.recognizers.base import to_asr_rate
    from ites_agent.speech.speakers.espeak import EspeakSpeaker
    from ites_agent.speech.speakers.piper import PiperSpeaker

    rng = np.random.default_rng(19)
    out = []
    for vname, kind, code in SYNTHETIC_VOICES:
        try:
            voice = PiperSpeaker(deterministic=True) if kind == "piper" else EspeakSpeaker(code)
        except Exception as exc:  # a voice that is not installed: say so and go on
            print(f"  ({vname} unavailable: {exc})")
            continue
        for k, script in enumerate(SYNTHETIC_SCRIPTS):
            parts, steps, t = [np.zeros(int(1.5 * RATE), np.float32)], [], 1.5
            for text, label in script:
                a, sr = voice.synthesize(text)
                x = to_asr_rate(a, sr)
                steps.append({"text": text, "label": label,
                              "pause_start": int((t - 0.5) * FPS),
                              "pause_end": int((t + len(x) / RATE + 0.5) * FPS)})
                parts += [x, np.zeros(int(2.5 * RATE), np.float32)]
                t += len(x) / RATE + 2.5
            audio = np.concatenate(parts)
            power = np.mean(np.concatenate(parts[1::2]) ** 2)
            audio = audio + rng.normal(0, np.sqrt(power / 10 ** (SYNTHETIC_SNR_DB / 10)),
                                       len(audio)).astype(np.float32)
            file = root / f"synthetic_{kind}_{code or 'joe'}_{k}.wav"
            media.write_wav(file, audio.astype(np.float32), RATE)
            out.append((f"{vname} #{k + 1}", file, {"fps": FPS, "steps": steps,
                                                    "n_frames": int(t * FPS)}))
    return out


def demo_session(root: Path, file: Path, video: dict):
    """A session of one demonstration whose segments are the given pauses (the clips cut as
    `segment_session` cuts them), ready for stage 1's transcription."""
    from ites_agent import media
    from ites_agent.session import Inputs, SegmentRecord, Session
    from ites_agent.speech import vad
    from ites_agent.speech.cutting import span_of

    session = Session.create(root, Inputs(video=str(file), audio=str(file)))
    audio = media.read_audio(file, RATE)
    speech = vad.speech_intervals(audio, RATE)
    fps, n = float(video["fps"]), int(video["n_frames"])
    steps = video["steps"]
    for i, st in enumerate(steps):
        end = steps[i + 1]["pause_start"] - 1 if i + 1 < len(steps) else n - 1
        pause = (st["pause_start"], st["pause_end"])
        rec = SegmentRecord(index=i + 1, start_frame=st["pause_start"], end_frame=end,
                            start_s=st["pause_start"] / fps, end_s=(end + 1) / fps, pause=pause)
        lo, hi = span_of(pause, speech, fps, len(audio) / RATE)
        rec.audio_file = f"audio/segment_{i + 1:02d}.wav"
        media.write_wav(session.path(rec.audio_file), cut(audio, lo, hi), RATE)
        session.state.segments.append(rec)
    session.state.fps, session.state.n_frames = fps, n
    session.state.extra["segmentation"] = {"speech": [list(map(float, s)) for s in speech]}
    session.save()
    return session


def section_context(synthetic: bool = True) -> None:
    """Section 0: stage 1 clip by clip vs in context, on the real and synthetic demos."""
    import tempfile

    from ites_agent.config import load_settings
    from ites_agent.language.sequence import recognize_sequence
    from ites_agent.pipeline import stage1
    from ites_agent.speech.recognizers import make_recognizer

    print("\n== 0. context: stage 1 clip by clip vs the whole recording (segments = the "
          "annotated pauses)")
    settings = load_settings()
    tasks = task_recognizer()
    recognizer = make_recognizer(settings, purpose="instruction")
    quiet = lambda *_a: None  # noqa: E731 - no progress lines in the figures
    with tempfile.TemporaryDirectory() as tmp:
        real = [(v["name"], demos_dir() / v["file"], v)
                for v in json.loads((demos_dir() / "ground_truth.json").read_text())["videos"]]
        sets = [("real demonstrations (3 videos, 21 steps)", real)]
        if synthetic:
            made = synthetic_demos(Path(tmp))
            sets.append((f"synthetic: {len(SYNTHETIC_SCRIPTS)} scripts x "
                         f"{len(made) // len(SYNTHETIC_SCRIPTS)} voices, white noise at "
                         f"{SYNTHETIC_SNR_DB:.0f} dB SNR", made))
        for title, demos in sets:
            print(f"\n  {title}")
            print(f"  {'way':9} {'WER p1-2':>8} {'tasks p1-2':>10} {'WER +p3':>8} "
                  f"{'tasks +p3':>9} {'s/instr':>8} {'low words':>9}")
            for way in ("clips", "context"):
                context_way(Path(tmp) / way / title[:4], way, demos, settings, recognizer,
                            tasks, stage1, recognize_sequence, quiet, detail=demos is real)


def context_way(root, way, demos, settings, recognizer, tasks, stage1, recognize_sequence,
                quiet, detail: bool) -> None:
    """One way of hearing over a set of demonstrations, with its figures (and per step)."""
    errors = errors3 = words = ok = ok3 = n = low = 0
    seconds = 0.0
    rows = []
    for name, file, video in demos:
        session = demo_session(root / name.replace(" ", "_"), file, video)
        segs = session.state.segments
        t0 = time.perf_counter()
        if way == "context":
            assert stage1.hear_in_context(session, settings, recognizer, quiet)
        else:
            stage1.hear_clips(session, settings, recognizer, quiet, list(segs))
        after2 = [s.transcript or "" for s in segs]
        stage1.rehear_out_of_sequence(session, settings, recognizer,
                                      list(session.state.extra.get("object_hints", [])))
        seconds += time.perf_counter() - t0
        after3 = [s.transcript or "" for s in segs]
        want = [st["label"] for st in video["steps"]]
        got2 = [s.task for s in recognize_sequence(after2, tasks).steps]
        got3 = [s.task for s in recognize_sequence(after3, tasks).steps]
        heard = session.state.extra.get("heard_words", {})
        for i, st in enumerate(video["steps"]):
            ref = tokens(st.get("sentence", st["text"]))
            errors += edit_distance(ref, tokens(after2[i]))
            errors3 += edit_distance(ref, tokens(after3[i]))
            words += len(ref)
            marked = [w["text"] for w in heard.get(str(i + 1), {}).get("words", []) if w["low"]]
            low += len(marked)
            rows.append((name, i, st["label"], st.get("sentence", st["text"]), after3[i],
                         got3[i], marked))
        ok += sum(a == b for a, b in zip(got2, want, strict=True))
        ok3 += sum(a == b for a, b in zip(got3, want, strict=True))
        n += len(want)
    print(f"  {way:9} {errors / words:8.3f} {ok:>6}/{n:<3} {errors3 / words:8.3f} "
          f"{ok3:>5}/{n:<3} {seconds / n:7.2f}s {low:>9}")
    for name, i, label, ref, text, task, marked in rows:
        if detail or task != label:
            mark = "ok " if task == label else "BAD"
            print(f"      {mark} {name[:12]:12} {i} {label:7} {ref:22} | {text:30} | {task:7} "
                  f"{'low: ' + ', '.join(marked) if marked else ''}")


def section_commands(whisper_cls, model_dir) -> None:
    """Section 3: command replies, pocketsphinx vs whisper."""
    from ites_agent.speech.recognizers.base import to_asr_rate
    from ites_agent.speech.recognizers.pocketsphinx import PocketSphinxRecognizer
    from ites_agent.speech.speakers.espeak import EspeakSpeaker
    from ites_agent.speech.speakers.piper import PiperSpeaker

    print("\n== 3. command replies: pocketsphinx JSGF vs whisper (command prompt)")
    voices = [("piper", PiperSpeaker(deterministic=True))]
    try:
        voices.append(("espeak", EspeakSpeaker()))
    except Exception as exc:
        print(f"  (espeak-ng unavailable: {exc})")
    rng = np.random.default_rng(0)
    clips = []
    for vname, voice in voices:
        for text in COMMANDS_IN + COMMANDS_OUT:
            a, sr = voice.synthesize(text)
            x = to_asr_rate(a, sr)
            x = np.concatenate([np.zeros(8000), x, np.zeros(8000)]).astype(np.float32)
            x += rng.normal(0, 0.002, len(x)).astype(np.float32)
            clips.append((vname, text, text in COMMANDS_IN, x))
    t0 = time.perf_counter()
    ps = PocketSphinxRecognizer()
    ps_load = time.perf_counter() - t0
    engines = [
        ("pocketsphinx", ps),
        ("whisper+prompt", whisper_cls(model_dir, purpose="command")),
        ("whisper plain", whisper_cls(model_dir, purpose="command", biasing=False)),
    ]
    print(
        f"  pocketsphinx loads in {ps_load:.2f}s; {len(clips)} clips "
        f"({len(COMMANDS_IN)} in-grammar + {len(COMMANDS_OUT)} out-of-grammar, "
        f"x{len(voices)} voices)"
    )
    print(
        f"  {'engine':14} {'in-grammar ok':>14} {'out-of-grammar ok':>18} {'all ok':>8} "
        f"{'lat mean':>9} {'lat max':>8} {'RTF':>6}"
    )
    for name, eng in engines:
        ok_in = ok_out = 0
        lats, dur = [], 0.0
        misses = []
        for vname, text, inside, x in clips:
            t = time.perf_counter()
            hyp = eng.transcribe(x, RATE).text
            lats.append(time.perf_counter() - t)
            dur += len(x) / RATE
            good = tokens(hyp) == tokens(text)
            if inside:
                ok_in += good
            else:
                ok_out += good
            if not good:
                misses.append(f"{vname}:{text!r}->{hyp!r}")
        n_in, n_out = len(COMMANDS_IN) * len(voices), len(COMMANDS_OUT) * len(voices)
        print(
            f"  {name:14} {ok_in:>8}/{n_in:<5} {ok_out:>12}/{n_out:<5} "
            f"{ok_in + ok_out:>4}/{n_in + n_out:<3} "
            f"{np.mean(lats):8.3f}s {np.max(lats):7.3f}s {sum(lats) / dur:6.3f}"
        )
        for m in misses[:12]:
            print(f"      miss {m}")


def section_turns(steps) -> None:
    """Section 4: end-of-turn delay on synthesized and real speech."""
    from ites_agent.speech.listening import TurnListener, chunked, listen
    from ites_agent.speech.recognizers.base import to_asr_rate
    from ites_agent.speech.speakers.piper import PiperSpeaker

    print("\n== 4. end of turn (decision time - end of speech), 32 ms chunks, silero VAD")
    speaker = PiperSpeaker(deterministic=True)
    delays = []
    for text in [
        "Grasp the cup.",
        "Pick up the red box and bring it here.",
        "Yes.",
        "Merge three and four.",
        "Open the fridge.",
        "Move your hand here.",
    ]:
        a, sr = speaker.synthesize(text)
        x = to_asr_rate(a, sr)
        loud = np.nonzero(np.abs(x) > 0.02)[0]
        end = 1.0 + loud[-1] / RATE
        sig = np.concatenate([np.zeros(RATE), x, np.zeros(2 * RATE)]).astype(np.float32)
        sig += np.random.default_rng(0).normal(0, 0.002, len(sig)).astype(np.float32)
        u = listen(chunked(sig))
        delays.append(u.detected_s - end)
    print(
        f"  piper sentences: delay mean {np.mean(delays):.3f}s, "
        f"max {np.max(delays):.3f}s (n={len(delays)})"
    )
    real = []
    by_video = {}
    for st in steps:
        by_video.setdefault(st["video"], (st["audio"], []))[1].append(st)
    turn = TurnListener()
    for audio, vsteps in by_video.values():
        ends = []
        turn.reset()
        offset = 0.0
        for chunk in chunked(audio):
            u = turn.feed(chunk)
            if u is not None:
                ends.append((offset + u.end_s, offset + u.detected_s))
                offset += turn._consumed / RATE
                turn.reset()
        for st in vsteps:
            spoken_end = st["speech"][1]
            near = [d for e, d in ends if abs(e - spoken_end) < 0.6]
            if near:
                real.append(near[0] - spoken_end)
    if real:
        print(
            f"  real recordings: {len(real)}/{len(steps)} instructions ended a turn; delay mean "
            f"{np.mean(real):.3f}s, max {np.max(real):.3f}s (annotations have 33 ms resolution)"
        )


def main() -> None:
    """Run the chosen sections and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sections", default="context,instructions,guard,commands,turns")
    args = parser.parse_args()
    sections = set(args.sections.split(","))
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from ites_agent.speech.recognizers.whisper import WhisperRecognizer, load_model
    from ites_agent.speech.weights import whisper_base_dir

    print(
        f"speech benchmark; {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f} "
        "(timings are noisy under load)"
    )
    t0 = time.perf_counter()
    model_dir = whisper_base_dir()
    t1 = time.perf_counter()
    before = rss_mb()
    load_model(model_dir)
    t2 = time.perf_counter()
    print(
        f"weights ready in {t1 - t0:.2f}s; whisper-base (int8, 2 threads) loads in {t2 - t1:.2f}s, "
        f"+{rss_mb() - before:.0f} MB RSS"
    )
    if "context" in sections:
        section_context()
    steps = load_steps() if sections & {"instructions", "guard", "turns"} else []
    if "instructions" in sections:
        section_instructions(steps, WhisperRecognizer, model_dir)
    if "guard" in sections:
        section_guard(steps, WhisperRecognizer, model_dir)
    if "commands" in sections:
        section_commands(WhisperRecognizer, model_dir)
    if "turns" in sections:
        section_turns(steps)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak memory (max RSS of this process): {peak:.0f} MB")


if __name__ == "__main__":
    main()
