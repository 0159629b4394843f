"""The bundled sample demonstration that `ites demo` encodes: rendered here, spoken by piper.

Why generated and not shipped: the real demonstrations belong to their authors, and a rendered
clip has known truth. The scene is a table with a red cup and a tray; a hand (a drawn arm and
palm) performs a stop-and-go demonstration of placing the cup on the tray: it pauses after every
step while the offline voice says the next instruction, as a demonstrator would. Written as
webm (VP8 video at 30 fps, Opus audio at 48 kHz), like the Azure Kinect recordings' layout.

The drawn hand is no real hand, so MediaPipe finds none in it: the demo's hand parameters stay
null with a reason, which is what a robot-side decoder must be able to read.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ites_agent.config import Settings
from ites_agent.speech.audio import resample
from ites_agent.speech.speakers import make_speaker

WIDTH, HEIGHT, FPS = 640, 360, 30
SAMPLE_VERSION = 2
"""Bump when the script or the rendering changes, so a cached older sample is not reused."""
AUDIO_RATE = 48000

#: (instruction spoken in the pause, hand target after the movement, cup follows the hand?)
SCRIPT: tuple[tuple[str, tuple[int, int], bool], ...] = (
    ("Move your hand here.", (330, 185), False),
    ("Grasp the red cup.", (222, 222), False),
    ("Pick up the cup.", (222, 140), True),
    ("Bring the cup over the tray.", (470, 140), True),
    ("Place the cup on the tray.", (470, 222), True),
    ("Release the cup.", (545, 165), False),
    ("Move your hand back.", (590, 300), False),
)
LABELS = ("PTG12", "GRASP", "PTG11", "PTG12", "PTG13", "RELEASE", "PTG12")
REST = (590, 300)
CUP_START = (200, 222)


@dataclass(frozen=True)
class SampleTruth:
    """Where the sample's pauses are and what is said in them."""

    pauses: list[tuple[int, int]]
    texts: list[str]
    labels: list[str]


def _ease(t: float) -> float:
    return 0.5 - 0.5 * math.cos(math.pi * min(max(t, 0.0), 1.0))


def _background() -> np.ndarray:
    img = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    wall = np.linspace(200, 170, 180).astype(np.uint8)
    img[:180] = np.stack([wall, wall + 10, wall + 20], axis=1)[:, None, :]  # BGR, warm wall
    img[180:] = (60, 100, 150)  # table
    import cv2  # deferred: OpenCV (~0.3 s), only when the sample is rendered (once per cache)

    cv2.rectangle(img, (420, 232), (540, 246), (150, 150, 150), -1)  # tray
    cv2.rectangle(img, (420, 232), (540, 246), (90, 90, 90), 2)
    return img


def _draw(bg: np.ndarray, hand: tuple[float, float], cup: tuple[float, float],
          rng: np.random.Generator) -> np.ndarray:
    import cv2  # deferred: as in _background

    img = bg.copy()
    cx, cy = int(cup[0]), int(cup[1])
    cv2.rectangle(img, (cx - 16, cy - 34), (cx + 16, cy + 10), (40, 40, 200), -1)  # red cup
    cv2.ellipse(img, (cx, cy - 34), (16, 5), 0, 0, 360, (30, 30, 160), -1)
    hx, hy = int(hand[0]), int(hand[1])
    cv2.line(img, (WIDTH + 40, HEIGHT + 40), (hx + 20, hy + 12), (150, 170, 210), 26)  # arm
    cv2.ellipse(img, (hx, hy), (22, 16), -20, 0, 360, (140, 170, 225), -1)  # palm
    for k in range(4):  # fingers
        fx = hx - 18 + 7 * k
        cv2.line(img, (fx, hy - 6), (fx - 8, hy - 22), (130, 160, 215), 5)
    noise = rng.normal(0, 2.0, img.shape)
    return np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8)


def piper_voice(settings: Settings) -> Callable[[str], tuple[np.ndarray, int]]:
    """The sample's narrator: piper with the settings' voice options, whatever engine the
    settings name for the agent (the sample must sound the same on every machine)."""
    settings = settings.model_copy(deep=True)
    settings.tts.engine = "piper"
    return make_speaker(settings).synthesize


def render(
    out: Path, synthesize: Callable[[str], tuple[np.ndarray, int]] | None = None
) -> SampleTruth:
    """Render the sample to `out` (webm) and return where its pauses are (`synthesize`: the
    narrator's voice, None: piper with the built-in settings)."""
    import av  # deferred: PyAV (~0.15 s), only when the sample is rendered

    synthesize = synthesize or piper_voice(Settings())
    rng = np.random.default_rng(7)
    bg = _background()
    speech = [resample(samples, rate, to=AUDIO_RATE)
              for samples, rate in (synthesize(text) for text, _, _ in SCRIPT)]

    frames_plan: list[tuple[tuple[float, float], tuple[float, float]]] = []
    audio = np.zeros(0, np.float32)
    pauses: list[tuple[int, int]] = []
    hand, cup = REST, CUP_START
    move_frames = int(1.3 * FPS)
    for (_, target, carry), clip in zip(SCRIPT, speech, strict=True):
        pause_frames = int((0.6 + len(clip) / AUDIO_RATE + 0.6) * FPS)
        start = len(frames_plan)
        frames_plan += [(hand, cup)] * pause_frames
        pauses.append((start, start + pause_frames - 1))
        speech_at = int((start / FPS + 0.6) * AUDIO_RATE)
        end = speech_at + len(clip)
        if len(audio) < end:
            audio = np.pad(audio, (0, end - len(audio)))
        audio[speech_at:end] += clip
        for k in range(1, move_frames + 1):
            a = _ease(k / move_frames)
            h = (hand[0] + (target[0] - hand[0]) * a, hand[1] + (target[1] - hand[1]) * a)
            c = (cup[0] + (target[0] - 22 - cup[0]) * a, cup[1] + (target[1] - cup[1]) * a) \
                if carry else cup
            frames_plan.append((h, c))
        hand = target
        if carry:
            cup = (target[0] - 22, target[1])
    frames_plan += [(hand, cup)] * int(1.5 * FPS)
    total = len(frames_plan) / FPS
    audio = np.pad(audio, (0, max(0, int(total * AUDIO_RATE) - len(audio))))
    audio += rng.normal(0, 0.002, len(audio)).astype(np.float32)  # room noise

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".part.webm")
    with av.open(str(tmp), "w") as container:
        vs = container.add_stream("libvpx", rate=FPS)
        vs.width, vs.height, vs.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        vs.bit_rate = 1_500_000
        vs.options = {"deadline": "realtime", "cpu-used": "8"}  # seconds, not minutes
        aus = container.add_stream("libopus", rate=AUDIO_RATE)
        aus.layout = "mono"
        for hand_xy, cup_xy in frames_plan:
            frame = av.VideoFrame.from_ndarray(_draw(bg, hand_xy, cup_xy, rng), format="bgr24")
            for packet in vs.encode(frame):
                container.mux(packet)
        for packet in vs.encode(None):
            container.mux(packet)
        pcm = (np.clip(audio, -1, 1) * 32767).astype(np.int16)
        chunk = 960
        for i in range(0, len(pcm), chunk):
            block = pcm[i:i + chunk]
            if len(block) < chunk:
                block = np.pad(block, (0, chunk - len(block)))
            af = av.AudioFrame.from_ndarray(block[None, :], format="s16", layout="mono")
            af.sample_rate = AUDIO_RATE
            af.pts = i
            for packet in aus.encode(af):
                container.mux(packet)
        for packet in aus.encode(None):
            container.mux(packet)
    tmp.replace(out)
    return SampleTruth(pauses=pauses, texts=[t for t, _, _ in SCRIPT], labels=list(LABELS))


def ensure_sample(settings: Settings) -> Path:
    """The sample video, rendered on first use into the settings' `paths.cache_dir/sample/`
    (narrated by `piper_voice(settings)`)."""
    out = Path(settings.paths.cache_dir) / "sample" / f"sample_place_cup_v{SAMPLE_VERSION}.webm"
    if not out.exists():
        render(out, piper_voice(settings))
    return out


# ------------------------------------------------------------------------ `ites demo`

#: The step `ites demo`'s scripted user corrects, and the words it says instead.
CORRECTED_STEP = ("Bring the cup over the tray.", "bring the cup to the tray")


def demo_replies(segments) -> list[dict]:
    """What the scripted user answers in `ites demo`'s review, as a user reading the steps on
    screen would: one correction of a step's words (the step whose words are
    `CORRECTED_STEP[0]`, by the number the live run gave it), then yes to every question. In
    the format of a --replies file (`drivers.script.Reply` fields). The demonstrator's own
    voice on the sample has said each step during the demonstration."""
    said, instead = CORRECTED_STEP
    step = next((s.index for s in segments
                 if s.transcript and s.transcript.strip().lower() == said.lower()), None)
    out: list[dict] = []
    if step is not None:
        out.append({"say": f"The text of {step} is {instead}."})
    out.append({"say": "yes", "repeat": True})
    return out


def demo_lines(model) -> list[str]:
    """The task table `ites demo` prints: one row per step, then ONE line for the parameters
    the sample cannot give.

    Why one line: the sample's hand is drawn, and MediaPipe finds no hand and no person in a
    drawing, so every step misses the same hand and body parameters; a list of them per step
    buries the table. Each parameter's reason stays in the task model (`reason`), for a robot-
    side decoder to read.
    """
    lines = []
    empty: dict[str, int] = {}
    for number, task in enumerate(model.tasks, start=1):
        span = (f"{task.segment.start_s:6.2f}-{task.segment.end_s:6.2f}s"
                if task.segment is not None else " " * 14)
        said = f'"{task.verbal_input}"' if task.verbal_input else "(no speech)"
        obj = next((p.value for n, p in task.parameters.items()
                    if n == "target_object_name" and p.value), None)
        lines.append(f"{number:2d} {span} {said} -> {task.task} object={obj or '-'}")
        for name, param in task.parameters.items():
            if param.value is None and name != "target_object_attribute":
                empty[name] = empty.get(name, 0) + 1
    if empty:
        n = len(model.tasks)
        names = ", ".join(name if k == n else f"{name} ({k}/{n})" for name, k in empty.items())
        lines.append(f"not in the sample (its drawn hand is invisible to MediaPipe; each reason "
                     f"is in the task model): {names}")
    return lines
