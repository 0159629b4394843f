"""The voice loop on spoken replies: right actions, wrong actions, and how fast it answers.

    .venv/bin/python benchmarks/voice.py [--quick]

A reply set (commands, corrections, yes/no, a segment that does not exist, help, say again)
is synthesized in five voices (piper at two speeds, espeak-ng en-us at two speeds and en-gb;
the words per minute of each are measured and printed), clean and with white noise at 15 dB
SNR, and each reply is heard through the real loop: `VoiceLoop.hear` over the recording as
the microphone (voice activity, end of turn, the per-question pocketsphinx grammar and
whisper's n-best rescored in context), then the real `DialogueManager` over a 7-segment
session, asked its first question ("Segment 1: ... Shall I leave it out?"). When the manager
reads a command back ("Did you mean: ...?"), the simulated user answers by voice, in the same
voice and noise: "yes" when the read-back is what they meant, "no" otherwise.

Printed:
- right action after at most one confirmation: the session ends as the same reply typed
  leaves it (typed replies are trusted), with at most one read-back (aim >= 95 %);
- wrong actions carried out: the session changed, and not as the typed reply changes it
  (aim 0);
- not done: nothing changed where something should have (not understood, or the user said
  no to a wrong read-back): safe, but a second try for the user;
- end of speech -> start of the agent's answer: stream time from where the synthesized speech
  falls quiet to the end of the turn being decided, plus the wall time of recognizing,
  deciding (the manager) and synthesizing the answer's first sentence with piper (when
  playback can start). Aim: median < 1.0 s on 2 cores.

The machine is shared: the load average is printed beside the timings.
"""

from __future__ import annotations

import argparse
import os
import statistics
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
from ites_agent.voice.events import HeardSpeech  # noqa: E402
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
    name: str
    speaker: object


def voices() -> list[Voice]:
    from ites_agent.speech.speakers.espeak import EspeakSpeaker
    from ites_agent.speech.speakers.piper import PiperSpeaker

    return [
        Voice("piper", PiperSpeaker(deterministic=True, length_scale=1.12)),
        Voice("piper slow", PiperSpeaker(deterministic=True, length_scale=1.35)),
        Voice("espeak en-us 150", EspeakSpeaker("en-us", words_per_minute=150)),
        Voice("espeak en-us 175", EspeakSpeaker("en-us", words_per_minute=175)),
        Voice("espeak en-gb 135", EspeakSpeaker("en-gb", words_per_minute=135)),
    ]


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
    return [(s.index, s.state, s.transcript, s.task, s.merged_into, s.proposal)
            for s in session.state.segments]


def first_listen(actions) -> Listen:
    return next(a for a in reversed(actions) if isinstance(a, Listen))


def typed_outcome(root: Path, text: str) -> tuple[list[tuple], object]:
    """What the reply does when typed (the reference), and how the parser reads it."""
    session = make_session(root)
    manager = DialogueManager(session, confirm_below=0.7)
    manager.handle(Started())
    manager.handle(UtteranceHeard(text, confidence=1.0))
    return signature(session), manager._parse_reply(text)


class Trial:
    """One spoken reply through the loop and the manager, with the user's read-back answer."""

    def __init__(self, hearing: Hearing, settings, answer_voice: Voice, noisy: bool) -> None:
        self.hearing, self.settings = hearing, settings
        self.voice, self.noisy = answer_voice, noisy
        self.piper = None

    def hear(self, text: str, listen: Listen, seed: int) -> tuple[UtteranceHeard | None, float,
                                                                  float]:
        x, _ = speech(self.voice, text)
        samples, end = recording(x, self.noisy, seed)
        events: list = []
        loop = VoiceLoop(Recording(samples, room=False), self.hearing, settings=self.settings,
                         on_event=events.append)
        heard = loop.hear(listen)
        got = [e for e in events if isinstance(e, HeardSpeech)]
        if not got:
            return heard, 0.0, 0.0
        return heard, max(0.0, got[0].t_s - end), got[0].recognize_s

    def run(self, root: Path, text: str, seed: int, answer_speaker) -> dict:
        session = make_session(root)
        manager = DialogueManager(session, confirm_below=0.7)
        listen = first_listen(manager.handle(Started()))
        heard, wait, recognize = self.hear(text, listen, seed)
        if heard is None:
            heard = UtteranceHeard("", via="speech")
        started = time.perf_counter()
        actions = manager.handle(heard)
        says = [a.text for a in actions if isinstance(a, Say)]
        if says:
            answer_speaker.synthesize(says[0].split(". ")[0])
        latency = wait + recognize + (time.perf_counter() - started)
        readbacks, outcome = 0, "heard"
        while manager._pending is not None and readbacks < 3:
            readbacks += 1
            meant = manager._parse_reply(text)
            yes = action_key(manager._pending.cmd) == action_key(meant)
            listen = first_listen(actions)
            answer, _, _ = self.hear("yes" if yes else "no", listen, seed + 1000 + readbacks)
            actions = manager.handle(answer or UtteranceHeard("", via="speech"))
        return {"signature": signature(session), "readbacks": readbacks, "latency": latency,
                "heard": heard.text, "confidence": heard.confidence, "outcome": outcome}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="5 replies instead of 14")
    parser.add_argument("--voice", default="", help="only the voices whose name holds this")
    parser.add_argument("-v", "--verbose", action="store_true", help="print every miss")
    args = parser.parse_args()
    settings = load_settings()
    settings.asr.command_engine = "pocketsphinx"
    hearing = Hearing(settings)
    replies = QUICK if args.quick else REPLIES
    from ites_agent.speech.speakers.piper import PiperSpeaker

    answer_speaker = PiperSpeaker(deterministic=True)
    root = Path(tempfile.mkdtemp(prefix="voice-bench-"))
    reference = {text: typed_outcome(root / f"typed-{i}", text)
                 for i, text in enumerate(replies)}
    initial = signature(make_session(root / "initial"))
    # warm the models (the first whisper pass loads it)
    warm_listen = first_listen(DialogueManager(make_session(root / "warm")).handle(Started()))
    Trial(hearing, settings, voices()[0], False).hear("yes", warm_listen, 0)

    totals = {"right": 0, "wrong": 0, "not done": 0, "n": 0, "readbacks": 0}
    latencies: list[float] = []
    wrong: list[str] = []
    print(f"{'voice':18s} {'wpm':>4s} {'noise':>6s} {'right':>6s} {'wrong':>6s} {'not done':>8s}"
          f" {'read back':>9s}")
    for voice in [v for v in voices() if args.voice in v.name]:
        words = sum(len(t.split()) for t in replies)
        seconds = sum(speech(voice, t)[1] for t in replies)
        wpm = 60.0 * words / seconds if seconds else 0.0
        for noisy in (False, True):
            row = {"right": 0, "wrong": 0, "not done": 0, "readbacks": 0}
            trial = Trial(hearing, settings, voice, noisy)
            for i, text in enumerate(replies):
                expected, _ = reference[text]
                got = trial.run(root / f"{voice.name}-{noisy}-{i}".replace(" ", "_"), text,
                                seed=i, answer_speaker=answer_speaker)
                latencies.append(got["latency"])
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
            print(f"{voice.name:18s} {wpm:4.0f} {'15 dB' if noisy else 'clean':>6s} "
                  f"{row['right']:3d}/{n:<2d} {row['wrong']:6d} {row['not done']:8d} "
                  f"{row['readbacks']:9d}", flush=True)
            for k in ("right", "wrong", "not done", "readbacks"):
                totals[k] += row[k]
            totals["n"] += n
    n = totals["n"]
    print()
    print(f"right action after at most one confirmation: {totals['right']}/{n} = "
          f"{100.0 * totals['right'] / n:.1f} %  (aim >= 95 %)")
    print(f"wrong actions carried out: {totals['wrong']}  (aim 0)")
    print(f"not done (safe; the user says it again): {totals['not done']}")
    print(f"read-backs asked: {totals['readbacks']} over {n} replies")
    ms = sorted(v * 1000 for v in latencies)
    print(f"end of speech -> start of the agent's answer: median "
          f"{statistics.median(ms):.0f} ms, p90 {ms[int(0.9 * (len(ms) - 1))]:.0f} ms, "
          f"max {ms[-1]:.0f} ms  (aim median < 1000 ms on 2 cores)")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared machine)")
    for line in wrong:
        print("  wrong:", line)


if __name__ == "__main__":
    main()
