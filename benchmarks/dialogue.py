"""Dialogue latency: typed reply -> next question on screen, and end of a spoken reply -> the
agent's answer starting.

    .venv/bin/python benchmarks/dialogue.py [--rounds N]

1. Typed (aim < 100 ms): the Textual app on a small session (80x24, headless Pilot); each
   round types a reply into the answer line and presses enter; the clock starts when the
   line reaches the app and stops when the frame update holding the next question is ready
   for the terminal (the reply parser, the manager, the session saved to disk, the redraw).
   Replies alternate "no" (keep segment 1: the next question comes) and "undo" (the first
   question again).
2. Spoken (aim < 1.5 s offline): each reply is synthesized by piper with silence after it and
   streamed through the live turn listener (`speech.listening`, `asr.end_of_turn_s`); the
   latency is the end-of-turn wait (stream time from the end of speech to its detection) plus
   the wall time to recognize the reply, run the manager and synthesize the agent's first
   sentence (when playback can start).
   Measured for the command grammar with the whisper fallback (`asr.command_engine =
   pocketsphinx`) and for whisper alone (the default `same`).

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
from ites_agent.dialogue.actions import Say  # noqa: E402
from ites_agent.dialogue.events import Started  # noqa: E402
from ites_agent.dialogue.manager import DialogueManager  # noqa: E402
from ites_agent.dialogue.voice import Recognizers  # noqa: E402
from ites_agent.speech.listening import chunked, listen  # noqa: E402


def summary(values: list[float]) -> str:
    """Median, 90th percentile and maximum in milliseconds."""
    ms = sorted(v * 1000 for v in values)
    p90 = ms[min(len(ms) - 1, int(0.9 * len(ms)))]
    return (f"median {statistics.median(ms):7.1f} ms   p90 {p90:7.1f} ms   max {ms[-1]:7.1f} ms"
            f"   (n={len(ms)})")


async def typed_latency(rounds: int) -> list[float]:
    """Seconds from each typed reply reaching the app to the next question's frame."""
    from textual.widgets import Input, Static

    from ites_agent.dialogue.jobs import warm_up
    from ites_agent.tui.app import ItesApp

    warm_up()
    root = Path(tempfile.mkdtemp(prefix="ites-bench-"))
    video = make_video(root / "demo.avi", n_frames=210)
    session = make_session(root / "session", video=video)
    app = ItesApp(session=session, start_view="review", executor=RealRecognitionExecutor(session),
                  cursor_blink=False, warm=False)
    from ites_agent.tui.screens.review_screen import ReviewScreen

    submitted: list[float] = []
    original = ReviewScreen.on_input_submitted

    def stamped(self, event):  # the moment the typed line reaches the app
        submitted.append(time.perf_counter())
        return original(self, event)

    ReviewScreen.on_input_submitted = stamped
    times: list[float] = []
    async with app.run_test(size=(80, 24)) as pilot:
        await app.workers.wait_for_complete()
        await pilot.pause()
        writes: list[tuple[float, object]] = []
        display = app._display

        def recorded(screen, renderable) -> None:  # each frame update, and when it is ready
            writes.append((time.perf_counter(), renderable))
            display(screen, renderable)

        app._display = recorded
        question = app.screen.query_one("#question", Static)
        for i in range(rounds):
            reply = "no" if i % 2 == 0 else "undo"
            await pilot.press("a")
            app.screen.query_one("#reply", Input).value = reply
            before = str(question.render())
            writes.clear()
            await pilot.press("enter")
            while str(question.render()) == before:
                await asyncio.sleep(0.0005)
            await pilot.pause()
            await pilot.pause()
            words = str(question.render()).split()[:2]
            shown = [t for t, update in writes if update is not None
                     and all(w in _text_of(update, app.console) for w in words)]
            if shown:
                times.append(shown[0] - submitted[-1])
    ReviewScreen.on_input_submitted = original
    return times


def _text_of(update, console) -> str:
    """The characters a compositor update writes (what the terminal would show)."""
    try:
        return update.render_segments(console)
    except AttributeError:
        return str(update)


REPLIES = ["yes", "no", "ignore segment two", "undo", "merge five and six",
           "segment five says put down the spam"]


def spoken_latency(speaker, settings, rounds: int) -> list[tuple[str, float, float, str]]:
    """(reply, end-of-turn wait, processing until the answer can play, text heard) per reply."""
    from scipy.signal import resample_poly

    recognizers = Recognizers(settings)
    root = Path(tempfile.mkdtemp(prefix="ites-bench-"))
    out = []
    clips = {}
    for text in REPLIES:
        samples, rate = speaker.synthesize(text)
        x = resample_poly(samples, 16000, rate).astype(np.float32)
        clips[text] = np.concatenate([np.zeros(4000, np.float32), x, np.zeros(16000, np.float32)])
    asr = settings.asr

    def turn_of(clip):
        return listen(chunked(clip), timeout_s=None, end_of_turn_s=asr.end_of_turn_s)

    # load the engines once (first-use costs are not per-reply latency)
    warm = turn_of(clips["yes"])
    from ites_agent.dialogue.actions import Listen

    for purpose in ("command", "instruction"):
        recognizers.get(purpose).transcribe(warm.samples, 16000, hints=("spam",))
    for r in range(rounds):
        for text in REPLIES:
            session = make_session(root / f"s{r}-{len(out)}")
            manager = DialogueManager(session)
            manager.handle(Started())
            q = manager.question
            asked = Listen("command", q.text, q.key, manager.object_hints())
            heard = turn_of(clips[text])
            wait = heard.detected_s - heard.end_s
            start = time.perf_counter()
            event = recognizers.hear(heard.samples, asked)
            actions = manager.handle(event)
            first = next(a for a in actions if isinstance(a, Say))
            speaker.synthesize(first.text.split(". ")[0])
            work = time.perf_counter() - start
            out.append((text, wait, work, event.text))
    return out


def main() -> None:
    """Print both latencies."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20, help="typed rounds (spoken: /10)")
    args = parser.parse_args()
    print(f"load average: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    typed = asyncio.run(typed_latency(args.rounds))
    print(f"typed reply -> next question on screen: {summary(typed)}   aim < 100 ms")

    from ites_agent.speech.speakers import make_speaker

    for engine in ("pocketsphinx", "same"):
        settings = load_settings()
        settings.asr.command_engine = engine
        speaker = make_speaker(settings)
        rows = spoken_latency(speaker, settings, max(1, args.rounds // 10))
        label = "grammar + whisper fallback" if engine == "pocketsphinx" else "whisper only"
        print(f"spoken reply -> answer starts ({label}, end-of-turn wait included):")
        for text in REPLIES:
            mine = [(w, k, h) for t, w, k, h in rows if t == text]
            total = [w + k for w, k, _ in mine]
            print(f"  {text!r:42} {statistics.median(total) * 1000:7.0f} ms"
                  f"  (wait {statistics.median(w for w, _, _ in mine) * 1000:4.0f} ms)"
                  f"  heard {mine[-1][2]!r}")
        print(f"  all: {summary([w + k for _, w, k, _ in rows])}   aim < 1500 ms")


if __name__ == "__main__":
    main()
