"""The voice loop on spoken replies: right actions, wrong actions, and how fast it answers.

    nice -n 10 .venv/bin/python benchmarks/voice.py [--quick]

A reply set (commands, corrections, yes/no, a segment that does not exist, help, say again) is
synthesized in five voices (piper at the agent's pace and slower, espeak-ng en-us at two speeds
and en-gb; each voice's words per minute are measured and printed: aim 130-180), clean and with
white noise at 15 dB SNR, and each reply is heard through the real loop: `VoiceLoop.hear` over
the recording as the microphone (voice activity, end of turn, the per-question pocketsphinx
grammar and whisper's n-best rescored in context), then the real `DialogueManager` over a
7-segment session, asked its first question ("Segment 1: ... Shall I leave it out?"). When the
manager reads a command back ("Did you mean: ...?"), the simulated user answers by voice, in
the same voice and noise: "yes" when the read-back is what they meant, "no" otherwise.

Printed:
- right action after at most one confirmation: the session ends as the same reply typed
  leaves it (typed replies are trusted), with at most one read-back (aim >= 95 %);
- wrong actions carried out: the session changed, and not as the typed reply changes it
  (aim 0);
- not done: nothing changed where something should have (not understood, or the user said
  no to a wrong read-back): safe, but a second try for the user;
- end of speech -> start of the agent's answer: each reply's recording is read in real time,
  as a microphone delivers it (`--not-realtime`: at once), and the time is wall time from
  where the synthesized speech falls quiet to the answer's first sample going to the player:
  the end-of-turn wait (voice activity falling, then `asr.end_of_turn_s`; the hearing starts
  ahead during it), recognizing (what is left of `Hearing.hear` once the turn ended),
  deciding (the manager: the intent and what to do) and synthesizing the answer's first piece
  (`VoiceLoop.say` with piper at the agent's pace). Median and the median of each part are
  printed. Aim: median < 1.0 s on 2 cores.
- the first answer of a fresh process, with the engines warmed in the background at start
  (`VoiceLoop.warm`) and without: a subprocess starts cold, builds the loop, and a reply
  ends 4 s later in a real-time recording (the agent asking its first question meanwhile).

The machine may be shared: the load average is printed beside the timings.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from dialogue_support import make_session  # noqa: E402

from ites_agent.config import load_settings  # noqa: E402
from ites_agent.dialogue.actions import Listen, Say  # noqa: E402
from ites_agent.dialogue.events import Started, UtteranceHeard  # noqa: E402
from ites_agent.dialogue.manager import DialogueManager  # noqa: E402
from ites_agent.speech.audio import RATE, resample  # noqa: E402
from ites_agent.speech.speakers.registry import SPEECH_LENGTH_SCALE  # noqa: E402
from ites_agent.voice.events import Answered, HeardSpeech  # noqa: E402
from ites_agent.voice.hearing import Hearing, action_key  # noqa: E402
from ites_agent.voice.loop import VoiceLoop  # noqa: E402
from ites_agent.voice.sources import Recording  # noqa: E402

#: The replies, as the user means them (typed, they are the reference).
REPLIES = [
    "yes",
    "no",
    "ignore segment three",
    "ignore segment five",
    "merge two and three",
    "merge five and six",
    "segment four says put down the spam",
    "segment two says grasp the spam",
    "step two is grasping",
    "undo",
    "help",
    "say again",
    "ignore segment nine",
    "keep it as one step",
]
QUICK = ["yes", "ignore segment three", "merge five and six",
         "segment four says put down the spam", "ignore segment nine"]
SNR_DB = 15.0


@dataclass
class Voice:
    """A benchmark voice: its name and its speaker."""

    name: str
    speaker: object


def voices() -> list[Voice]:
    """The voices the replies are said in."""
    from ites_agent.speech.speakers.espeak import EspeakSpeaker
    from ites_agent.speech.speakers.piper import PiperSpeaker

    return [
        Voice("piper", PiperSpeaker(deterministic=True, length_scale=SPEECH_LENGTH_SCALE)),
        Voice("piper slow", PiperSpeaker(deterministic=True,
                                         length_scale=1.15 * SPEECH_LENGTH_SCALE)),
        Voice("espeak en-us 140", EspeakSpeaker("en-us", words_per_minute=140)),
        Voice("espeak en-us 165", EspeakSpeaker("en-us", words_per_minute=165)),
        Voice("espeak en-gb 140", EspeakSpeaker("en-gb", words_per_minute=140)),
    ]
#: The words-per-minute range the reply voices must speak in.
WPM_RANGE = (130.0, 180.0)


def speech(voice: Voice, text: str) -> tuple[np.ndarray, float]:
    """16 kHz speech and its duration (where it is louder than the room)."""
    samples, rate = voice.speaker.synthesize(text)
    x = resample(samples, rate)
    loud = np.nonzero(np.abs(x) > 0.02)[0]
    return x, (loud[-1] - loud[0]) / RATE if len(loud) else 0.0


def recording(x: np.ndarray, noisy: bool, seed: int) -> tuple[np.ndarray, float]:
    """0.6 s of room, the speech, 1.2 s of room; with `noisy` white noise at 15 dB SNR.
    Returns the samples and where the speech falls quiet."""
    rng = np.random.default_rng(seed)
    pad_a, pad_b = np.zeros(int(0.6 * RATE)), np.zeros(int(1.2 * RATE))
    signal = np.concatenate([pad_a, x, pad_b]).astype(np.float32)
    loud = np.nonzero(np.abs(signal) > 0.02)[0]
    end = loud[-1] / RATE if len(loud) else 0.6
    power = float(np.mean(x ** 2)) if len(x) else 1e-6
    level = np.sqrt(power / 10 ** (SNR_DB / 10)) if noisy else 0.002
    signal += rng.normal(0.0, level, len(signal)).astype(np.float32)
    return signal, end


def signature(session) -> list[tuple]:
    """What the session's segments are now (equal signatures: the same outcome)."""
    return [(s.index, s.state, s.transcript, s.task, s.merged_into, s.proposal)
            for s in session.state.segments]


def first_listen(actions) -> Listen:
    """The question the actions end on."""
    return next(a for a in reversed(actions) if isinstance(a, Listen))


def typed_outcome(root: Path, text: str) -> tuple[list[tuple], object]:
    """What the reply does when typed (the reference), and how the parser reads it."""
    session = make_session(root)
    manager = DialogueManager(session, confirm_below=0.7)
    manager.handle(Started())
    manager.handle(UtteranceHeard(text, confidence=1.0))
    return signature(session), manager._parse_reply(text)


class Timed(Recording):
    """A recording of one reply as the microphone, `realtime`: its blocks come as a
    microphone's would (so that hearing ahead, during the end-of-turn wait, shows in wall
    time), and `quiet_at` is the wall time at which its speech fell quiet."""

    def __init__(self, samples: np.ndarray, end_s: float, realtime: bool) -> None:
        super().__init__(samples, room=False, realtime=realtime)
        self.end_s = end_s

    @property
    def quiet_at(self) -> float | None:
        """When the speech fell quiet, on the wall clock (None: not read in real time)."""
        return None if self.clock is None else self.clock + self.end_s


class Trial:
    """One spoken reply through the loop and the manager, with the user's read-back answer."""

    def __init__(self, hearing: Hearing, settings, answer_voice: Voice, noisy: bool,
                 answer_speaker, realtime: bool = True, hear_ahead: bool = True) -> None:
        self.hearing, self.settings = hearing, settings
        self.voice, self.noisy = answer_voice, noisy
        self.answer_speaker = answer_speaker
        self.realtime = realtime
        self.hear_ahead = hear_ahead

    def loop(self, text: str, seed: int, events: list,
             realtime: bool = False) -> tuple[VoiceLoop, Timed]:
        """The loop over a recording of `text` said in this trial's voice (its source notes
        when the speech fell quiet)."""
        x, _ = speech(self.voice, text)
        samples, end = recording(x, self.noisy, seed)
        source = Timed(samples, end, realtime)
        loop = VoiceLoop(source, self.hearing, settings=self.settings,
                         speaker=self.answer_speaker, hear_ahead=self.hear_ahead,
                         on_event=lambda e: events.append((time.perf_counter(), e)))
        return loop, source

    def run(self, root: Path, text: str, seed: int) -> dict:
        """Say `text` to a fresh session's first question; the outcome and the timings."""
        session = make_session(root)
        manager = DialogueManager(session, confirm_below=0.7)
        listen = first_listen(manager.handle(Started()))
        events: list = []
        loop, source = self.loop(text, seed, events, realtime=self.realtime)
        heard = loop.hear(listen) or UtteranceHeard("", via="speech")
        actions = manager.handle(heard)
        says = [a.text for a in actions if isinstance(a, Say)]
        loop.say(says[0] if says else "")
        got = next((e for _, e in events if isinstance(e, HeardSpeech)), None)
        answered = next(((t, e) for t, e in events if isinstance(e, Answered)), None)
        parts = None
        if got is not None and answered is not None:
            at, a = answered
            after = a.recognize_s + a.decide_s + a.synthesize_s
            if self.realtime and source.quiet_at is not None:  # wall time from the speech end
                wait = max(0.0, at - source.quiet_at - after)
            else:  # stream time from the speech end to the turn's end
                wait = max(0.0, got.t_s - source.end_s)
            parts = {"end of turn": wait, "recognize": a.recognize_s, "decide": a.decide_s,
                     "synthesize": a.synthesize_s}
        readbacks = 0
        while manager._pending is not None and readbacks < 3:
            readbacks += 1
            meant = manager._parse_reply(text)
            yes = action_key(manager._pending.cmd) == action_key(meant)
            listen = first_listen(actions)
            answer_loop, _ = self.loop("yes" if yes else "no", seed + 1000 + readbacks, [])
            answer = answer_loop.hear(listen)
            actions = manager.handle(answer or UtteranceHeard("", via="speech"))
        return {"signature": signature(session), "readbacks": readbacks, "parts": parts,
                "heard": heard.text, "confidence": heard.confidence}


def first_answer(warm: bool) -> dict:
    """The first answer of this (fresh) process: build the loop (and warm it in the
    background), the user's reply "ignore segment three" ending 4 s later in a real-time
    recording; the latency and its parts, and how long building took."""
    from ites_agent.speech.speakers.piper import PiperSpeaker

    started = time.perf_counter()
    settings = load_settings()
    settings.asr.command_engine = "pocketsphinx"
    speaker = PiperSpeaker(deterministic=True, length_scale=SPEECH_LENGTH_SCALE)
    root = Path(tempfile.mkdtemp(prefix="voice-first-"))
    x, _ = speech(Voice("espeak", _espeak()), "ignore segment three")
    lead = np.zeros(int(4.0 * RATE) - len(x), np.float32)
    samples, end = recording(np.concatenate([lead, x]), False, 0)
    events: list = []
    source = Timed(samples, end, realtime=True)
    loop = VoiceLoop(source, Hearing(settings), settings=settings, speaker=speaker,
                     on_event=lambda e: events.append((time.perf_counter(), e)))
    built = time.perf_counter() - started
    if warm:
        loop.warm()
    session = make_session(root / "s")
    manager = DialogueManager(session, confirm_below=0.7)
    listen = first_listen(manager.handle(Started()))
    heard = loop.hear(listen) or UtteranceHeard("", via="speech")
    says = [a.text for a in manager.handle(heard) if isinstance(a, Say)]
    loop.say(says[0] if says else "")
    at, answered = next((t, e) for t, e in events if isinstance(e, Answered))
    return {"latency": at - (source.quiet_at or at), "recognize": answered.recognize_s,
            "built": built, "heard": heard.text, "load": os.getloadavg()[0]}


def _espeak():
    from ites_agent.speech.speakers.espeak import EspeakSpeaker

    return EspeakSpeaker("en-us", words_per_minute=150)


def measure_first(warm: bool) -> dict | None:
    """`first_answer` in a fresh process (so that nothing is loaded yet)."""
    done = subprocess.run([sys.executable, __file__, "--first", "warm" if warm else "cold"],
                          capture_output=True, text=True, check=False)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
    if done.returncode != 0 or not lines:
        print(f"first answer ({'warm' if warm else 'cold'}): failed: "
              f"{(done.stderr.strip().splitlines() or ['?'])[-1]}")
        return None
    return json.loads(lines[-1])


def median_ms(values: list[float]) -> float:
    """The median in milliseconds (nan for none)."""
    return statistics.median(values) * 1000 if values else float("nan")


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="5 replies instead of 14")
    parser.add_argument("--voice", default="", help="only the voices whose name holds this")
    parser.add_argument("--no-first", action="store_true",
                        help="skip measuring the first answer of a fresh process")
    parser.add_argument("--not-realtime", action="store_true",
                        help="read the recordings at once (faster; no hearing ahead shows)")
    parser.add_argument("--no-hear-ahead", action="store_true",
                        help="hear each turn only once its end is decided (VoiceLoop)")
    parser.add_argument("--first", choices=("warm", "cold"), help=argparse.SUPPRESS)
    parser.add_argument("-v", "--verbose", action="store_true", help="print every miss")
    args = parser.parse_args()
    if args.first:
        print(json.dumps(first_answer(args.first == "warm")))
        return
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the start")
    settings = load_settings()
    settings.asr.command_engine = "pocketsphinx"
    hearing = Hearing(settings)
    replies = QUICK if args.quick else REPLIES
    from ites_agent.speech.speakers.piper import PiperSpeaker

    answer_speaker = PiperSpeaker(deterministic=True, length_scale=SPEECH_LENGTH_SCALE)
    root = Path(tempfile.mkdtemp(prefix="voice-bench-"))
    reference = {text: typed_outcome(root / f"typed-{i}", text)
                 for i, text in enumerate(replies)}
    initial = signature(make_session(root / "initial"))
    VoiceLoop(Recording(np.zeros(RATE, np.float32)), hearing, settings=settings,
              speaker=answer_speaker).warm(background=False)

    totals = {"right": 0, "wrong": 0, "not done": 0, "n": 0, "readbacks": 0}
    parts: list[dict] = []
    wrong: list[str] = []
    rates: dict[str, float] = {}
    print(f"{'voice':18s} {'wpm':>4s} {'noise':>6s} {'right':>6s} {'wrong':>6s} {'not done':>8s}"
          f" {'read back':>9s} {'median ms':>9s} {'load':>5s}")
    for voice in [v for v in voices() if args.voice in v.name]:
        words = sum(len(t.split()) for t in replies)
        seconds = sum(speech(voice, t)[1] for t in replies)
        wpm = 60.0 * words / seconds if seconds else 0.0
        rates[voice.name] = wpm
        for noisy in (False, True):
            row = {"right": 0, "wrong": 0, "not done": 0, "readbacks": 0}
            row_parts: list[dict] = []
            trial = Trial(hearing, settings, voice, noisy, answer_speaker,
                          realtime=not args.not_realtime, hear_ahead=not args.no_hear_ahead)
            for i, text in enumerate(replies):
                expected, _ = reference[text]
                got = trial.run(root / f"{voice.name}-{noisy}-{i}".replace(" ", "_"), text,
                                seed=i)
                if got["parts"] is not None:
                    row_parts.append(got["parts"])
                row["readbacks"] += got["readbacks"]
                if got["signature"] == expected and got["readbacks"] <= 1:
                    row["right"] += 1
                elif got["signature"] not in (expected, initial):
                    row["wrong"] += 1
                    wrong.append(f"{voice.name}{' +noise' if noisy else ''}: said {text!r}, "
                                 f"heard {got['heard']!r} ({got['confidence']})")
                else:
                    row["not done"] += 1
                    if args.verbose:
                        print(f"  not done: said {text!r}, heard {got['heard']!r} "
                              f"({got['confidence']}), {got['readbacks']} read-backs")
            n = len(replies)
            parts += row_parts
            print(f"{voice.name:18s} {wpm:4.0f} {'15 dB' if noisy else 'clean':>6s} "
                  f"{row['right']:3d}/{n:<2d} {row['wrong']:6d} {row['not done']:8d} "
                  f"{row['readbacks']:9d} "
                  f"{median_ms([sum(p.values()) for p in row_parts]):9.0f} "
                  f"{os.getloadavg()[0]:5.1f}", flush=True)
            for k in ("right", "wrong", "not done", "readbacks"):
                totals[k] += row[k]
            totals["n"] += n
    n = totals["n"]
    lo, hi = WPM_RANGE
    inside = [name for name, wpm in rates.items() if lo <= wpm <= hi]
    print()
    print("words per minute: " + ", ".join(f"{k} {v:.0f}" for k, v in rates.items())
          + f"; {len(inside)}/{len(rates)} voices at {lo:.0f}-{hi:.0f} (aim >= 3)")
    print(f"right action after at most one confirmation: {totals['right']}/{n} = "
          f"{100.0 * totals['right'] / n:.1f} %  (aim >= 95 %)")
    print(f"wrong actions carried out: {totals['wrong']}  (aim 0)")
    print(f"not done (safe; the user says it again): {totals['not done']}")
    print(f"read-backs asked: {totals['readbacks']} over {n} replies")
    total = sorted(sum(p.values()) for p in parts)
    if total:
        print(f"end of speech -> first sample of the agent's answer: median "
              f"{median_ms(total):.0f} ms, p90 {1000 * total[int(0.9 * (len(total) - 1))]:.0f}"
              f" ms, max {1000 * total[-1]:.0f} ms  (aim median < 1000 ms on 2 cores)")
        print("  medians of its parts: " + ", ".join(
            f"{k} {median_ms([p[k] for p in parts]):.0f} ms" for k in parts[0]))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared machine)")
    for line in wrong:
        print("  wrong:", line)
    if not args.no_first:
        for warm in (True, False):
            first = measure_first(warm)
            if first is not None:
                how = "warmed at start" if warm else "cold"
                print(f"first answer of a fresh process, engines {how}: "
                      f"{1000 * first['latency']:.0f} ms (recognize {1000 * first['recognize']:.0f}"
                      f" ms; heard {first['heard']!r}; load {first['load']:.1f})")


if __name__ == "__main__":
    main()
