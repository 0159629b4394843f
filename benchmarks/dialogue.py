"""Dialogue latency, piece by piece: a typed reply -> the next question on screen, and the end of
a spoken reply -> the agent's answer starting.

    .venv/bin/python benchmarks/dialogue.py [--rounds N] [--engines pocketsphinx,same] [--accuracy]

1. Typed (aim < 100 ms): the Textual app on a small session (80x24, headless Pilot, a real
   video for the frame preview); each round types a reply into the answer line and presses
   enter. The clock starts when the line reaches the app and stops when the frame update
   holding the next question is ready for the terminal. Pieces: `manager` (the reply parser,
   the dialogue manager and the one atomic save of the decision) and `to screen` (the redraw:
   from the manager's answer to the frame). Replies alternate "no" (keep segment 1: the next
   question comes) and "undo" (the first question again).
2. Spoken (aim < 1.5 s offline): each reply is synthesized by piper with silence after it and
   streamed in 32 ms chunks through the app's turn listener (`TurnListener.from_settings`).
   Pieces: `end of turn` (stream time from the end of the speech, where the synthesized
   samples fall quiet, to the listener deciding the turn is over: the configured silence plus
   the voice detector's own lag), `recognize` (the grammar, and for a reply it cannot hold the
   free-reply recognizer), `manager`, and `speak` (synthesizing the answer's first sentence,
   when playback can start). Commands and corrections are summarized apart.
3. Whisper's pieces for a correction: the encoder at its 30 s window and at the reply window,
   and the reply decoded as an instruction (word timings, guard) and as a reply (one pass).
4. With `--accuracy`: how many spoken replies (corrections of the 21 real instructions and 24
   commands, in two synthetic voices) the recognizers hear so that they mean what was said.

Timings on a shared machine are noisy; the script prints the load average beside them.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from dialogue_support import RealRecognitionExecutor, make_session, make_video  # noqa: E402

from ites_agent.config import load_settings  # noqa: E402
from ites_agent.dialogue.actions import Listen, Say  # noqa: E402
from ites_agent.dialogue.events import Started  # noqa: E402
from ites_agent.dialogue.manager import DialogueManager  # noqa: E402
from ites_agent.voice.hearing import Hearing as Recognizers  # noqa: E402
from ites_agent.speech.listening import TurnListener, chunked, listen  # noqa: E402

RATE = 16000


def summary(values: list[float]) -> str:
    """Median, 90th percentile and maximum in milliseconds."""
    ms = sorted(v * 1000 for v in values)
    p90 = ms[min(len(ms) - 1, int(0.9 * len(ms)))]
    return (f"median {statistics.median(ms):6.0f} ms  p90 {p90:6.0f} ms  max {ms[-1]:6.0f} ms"
            f"  (n={len(ms)})")


def load() -> str:
    """The 1-minute load average, to print beside a figure."""
    return f"load {os.getloadavg()[0]:.1f}"


async def typed_latency(rounds: int) -> list[tuple[float, float]]:
    """(manager, total) seconds from each typed reply reaching the app to the next question's
    frame."""
    from textual.widgets import Input, Static

    from ites_agent.dialogue.jobs import warm_up
    from ites_agent.tui.app import ItesApp
    from ites_agent.tui.screens.review_screen import ReviewScreen

    settings = load_settings()
    warm_up(settings)
    root = Path(tempfile.mkdtemp(prefix="ites-bench-"))
    video = make_video(root / "demo.avi", n_frames=210)
    session = make_session(root / "session", video=video)
    app = ItesApp(session=session, start_view="review", executor=RealRecognitionExecutor(session),
                  cursor_blink=False, warm=False, settings=settings)

    submitted: list[float] = []
    original = ReviewScreen.on_input_submitted

    def stamped(self, event):  # the moment the typed line reaches the app
        submitted.append(time.perf_counter())
        return original(self, event)

    ReviewScreen.on_input_submitted = stamped
    times: list[tuple[float, float]] = []
    async with app.run_test(size=(80, 24)) as pilot:
        await app.workers.wait_for_complete()
        await pilot.pause()
        writes: list[tuple[float, object]] = []
        display = app._display

        def recorded(screen, renderable) -> None:  # each frame update, and when it is ready
            writes.append((time.perf_counter(), renderable))
            display(screen, renderable)

        app._display = recorded
        handled: list[float] = []
        handle = app.manager.handle

        def timed(event):
            start = time.perf_counter()
            try:
                return handle(event)
            finally:
                handled.append(time.perf_counter() - start)

        app.manager.handle = timed
        question = app.screen.query_one("#question", Static)
        for i in range(rounds):
            reply = "no" if i % 2 == 0 else "undo"
            await pilot.press("a")
            app.screen.query_one("#reply", Input).value = reply
            before = str(question.render())
            writes.clear()
            handled.clear()
            await pilot.press("enter")
            while str(question.render()) == before:
                await asyncio.sleep(0.0005)
            await pilot.pause()
            await pilot.pause()
            words = str(question.render()).split()[:2]
            shown = [t for t, update in writes if update is not None
                     and all(w in _text_of(update, app.console) for w in words)]
            if shown and handled:
                times.append((handled[0], shown[0] - submitted[-1]))
    ReviewScreen.on_input_submitted = original
    return times


def _text_of(update, console) -> str:
    """The characters a compositor update writes (what the terminal would show)."""
    try:
        return update.render_segments(console)
    except AttributeError:
        return str(update)


COMMANDS = ["yes", "no", "ignore segment two", "undo", "merge five and six"]
CORRECTIONS = ["segment five says put down the spam", "step four says pick up the spam"]


def speech_clip(speaker, text: str) -> tuple[np.ndarray, float]:
    """`text` said by `speaker` at 16 kHz with silence around it, and where the speech ends."""
    from scipy.signal import resample_poly

    samples, rate = speaker.synthesize(text)
    x = resample_poly(samples, RATE, rate).astype(np.float32)
    lead = np.zeros(4000, np.float32)
    loud = np.nonzero(np.abs(x) > 0.02)[0]
    end_s = (len(lead) + loud[-1]) / RATE
    return np.concatenate([lead, x, np.zeros(RATE, np.float32)]), end_s


def spoken_latency(speaker, settings, rounds: int) -> list[dict]:
    """The pieces of each spoken reply's latency (seconds), and what was heard."""
    recognizers = Recognizers(settings)
    root = Path(tempfile.mkdtemp(prefix="ites-bench-"))
    clips = {text: speech_clip(speaker, text) for text in COMMANDS + CORRECTIONS}

    def turn_of(clip):
        return listen(chunked(clip), timeout_s=None,
                      listener=TurnListener.from_settings(settings))

    # load the engines once (first-use costs are not per-reply latency)
    warm = turn_of(clips[CORRECTIONS[0]][0])
    warm_listen = Listen("command", "", "", ("spam",))
    recognizers.hear(warm.samples, warm_listen)
    recognizers.free_reply().transcribe(warm.samples, RATE, hints=("spam",))
    speaker.synthesize("Done.")
    out = []
    for r in range(rounds):
        for text in COMMANDS + CORRECTIONS:
            session = make_session(root / f"s{r}-{len(out)}")
            manager = DialogueManager(session, settings=settings)
            manager.handle(Started())
            q = manager.question
            asked = Listen("command", q.text, q.key, manager.object_hints())
            clip, speech_end_s = clips[text]
            heard = turn_of(clip)
            t0 = time.perf_counter()
            event = recognizers.hear(heard.samples, asked)
            t1 = time.perf_counter()
            actions = manager.handle(event)
            t2 = time.perf_counter()
            first = next(a for a in actions if isinstance(a, Say))
            speaker.synthesize(first.text.split(". ")[0])
            t3 = time.perf_counter()
            out.append(dict(text=text, kind="correction" if text in CORRECTIONS else "command",
                            end_of_turn=heard.detected_s - speech_end_s, recognize=t1 - t0,
                            manager=t2 - t1, speak=t3 - t2, heard=event.text,
                            engine=event.engine))
    return out


PIECES = ("end_of_turn", "recognize", "manager", "speak")


def whisper_pieces(speaker, settings, repeats: int = 5) -> None:
    """Where a spoken correction's recognition time goes: whisper's encoder at its own 30 s
    window and at the reply window, and a reply decoded the instruction way vs the reply way."""
    from ites_agent.speech.recognizers.whisper import WINDOW_S, WhisperRecognizer

    clip, _ = speech_clip(speaker, CORRECTIONS[0])
    reply = WhisperRecognizer.shared(settings, purpose="command")
    instruction = WhisperRecognizer.shared(settings, purpose="instruction")
    model = reply.model

    def best(fn) -> float:
        fn()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        return statistics.median(times)

    print(f"whisper pieces on {CORRECTIONS[0]!r} (median of {repeats}; {load()}):")
    for seconds in (30.0, WINDOW_S):
        frames = np.zeros((80, int(seconds * 100)), np.float32)
        ms = best(lambda f=frames: model.encode(f)) * 1000
        print(f"  encoder, {seconds:4.0f} s window{'':24} {ms:6.0f} ms")
    for name, rec in (("as an instruction (word times, guard)", instruction),
                      ("as a reply (one pass, 20 s window)", reply)):
        ms = best(lambda r=rec: r.transcribe(clip, RATE, hints=("spam",))) * 1000
        print(f"  {name:44} {ms:6.0f} ms  {rec.transcribe(clip, RATE, hints=('spam',)).text!r}")


def reply_accuracy(settings) -> None:
    """How often a spoken reply is understood as said: the 21 real instructions said back as
    corrections ("segment two says grasp the juice") and the speech benchmark's 24 commands,
    in the piper and espeak-ng voices, through the same recognizers as the app."""
    import json

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import speech as bench_speech

    from ites_agent.language.intents import parse_intent
    from ites_agent.speech.speakers.espeak import EspeakSpeaker
    from ites_agent.speech.speakers.piper import PiperSpeaker

    numbers = "one two three four five six seven eight nine ten".split()
    truth = json.loads((bench_speech.demos_dir() / "ground_truth.json").read_text())
    said = []
    for video in truth["videos"]:
        obj = "spam" if video["name"] == "place" else "juice"
        for i, step in enumerate(video["steps"]):
            text = step.get("sentence", step["text"]).rstrip(".").lower()
            said.append(("correction", f"Segment {numbers[i % 10]} says {text}.", obj))
    said += [("command", t, "spam") for t in bench_speech.COMMANDS_IN + bench_speech.COMMANDS_OUT]
    recognizers = Recognizers(settings)

    def meaning(text: str) -> tuple:
        got = parse_intent(text)
        return got.intent, got.segment, bench_speech.tokens(got.new_text or "")

    right: dict[str, list[bool]] = {"command": [], "correction": []}
    for voice in (PiperSpeaker(deterministic=True), EspeakSpeaker()):
        for kind, text, obj in said:
            clip, _ = speech_clip(voice, text)
            event = recognizers.hear(clip, Listen("command", "", "", (obj,)))
            right[kind].append(meaning(event.text) == meaning(text))
    for kind, hits in right.items():
        print(f"  {kind + 's':12} understood as said: {sum(hits)}/{len(hits)}")


def main() -> None:
    """Print both latencies and their pieces."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20, help="typed rounds (spoken: /10)")
    parser.add_argument("--engines", default="pocketsphinx",
                        help="asr.command_engine values to measure, comma-separated "
                             "(pocketsphinx: the grammar with the free-reply fallback; same: "
                             "the free-reply recognizer alone)")
    parser.add_argument("--accuracy", action="store_true",
                        help="also count the spoken replies understood as said")
    args = parser.parse_args()
    print(f"{load()} on {os.cpu_count()} cores")

    typed = asyncio.run(typed_latency(args.rounds))
    print(f"typed reply -> next question on screen ({load()}), aim < 100 ms:")
    print(f"  total      {summary([t for _, t in typed])}")
    print(f"  manager    {summary([m for m, _ in typed])}   (parse, decide, one atomic save)")
    print(f"  to screen  {summary([t - m for m, t in typed])}   (redraw until the frame)")

    from ites_agent.speech.speakers import make_speaker

    for engine in args.engines.split(","):
        settings = load_settings()
        settings.asr.command_engine = engine
        speaker = make_speaker(settings)
        rows = spoken_latency(speaker, settings, max(1, args.rounds // 10))
        label = ("grammar, free replies to whisper" if engine == "pocketsphinx"
                 else "whisper for every reply")
        print(f"spoken reply -> answer starts ({label}; end of turn "
              f"{settings.asr.end_of_turn_s:.2f} s of silence; {load()}), aim < 1500 ms:")
        for text in COMMANDS + CORRECTIONS:
            mine = [x for x in rows if x["text"] == text]
            parts = "  ".join(
                f"{p.replace('_', ' ')} {statistics.median(x[p] for x in mine) * 1000:4.0f}"
                for p in PIECES)
            total = statistics.median(sum(x[p] for p in PIECES) for x in mine)
            print(f"  {text!r:40} {total * 1000:5.0f} ms  ({parts})  heard {mine[-1]['heard']!r}"
                  f" [{mine[-1]['engine']}]")
        for kind in ("command", "correction"):
            mine = [x for x in rows if x["kind"] == kind]
            print(f"  {kind + 's':12} total {summary([sum(x[p] for p in PIECES) for x in mine])}")
            for p in PIECES:
                print(f"    {p.replace('_', ' '):12} {summary([x[p] for x in mine])}")
    whisper_pieces(make_speaker(load_settings()), load_settings())
    if args.accuracy:
        for engine in args.engines.split(","):
            settings = load_settings()
            settings.asr.command_engine = engine
            print(f"spoken replies understood (command_engine = {engine}; {load()}):")
            reply_accuracy(settings)


if __name__ == "__main__":
    main()
