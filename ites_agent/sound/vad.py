"""Voice activity: where in a recording someone speaks, and when a live speaker starts or stops.

Engine: silero-vad's ONNX model (shipped inside the `silero-vad` package), run through
onnxruntime directly. Why not the package's own helpers: importing `silero_vad` imports torch
(about 2 s and a few hundred MB) only to wrap numpy arrays; the model itself needs onnxruntime
alone. `speech_intervals` applies the same hysteresis as `silero_vad.get_speech_timestamps`
(threshold, a lower release threshold, minimum speech and silence durations, padding), and a
test checks that both give the same intervals.

`StreamingVad` is the live form: fed microphone chunks of any length, it reports
`SpeechStarted` / `SpeechStopped` events through a four-state machine (quiet, starting,
speaking, stopping) with separate start and stop durations, the shape end-of-turn detection
needs (a long stop duration means "the user finished talking").
"""

from __future__ import annotations

import importlib.util
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from ites_agent.errors import EngineUnavailable, ModelFileError
from ites_agent.sound.audio import RATE, resample

#: The model's native rate (the audio room's speech rate) and frame: 512 samples (32 ms) at
#: 16 kHz, with 64 samples of context.
VAD_RATE = RATE
FRAME = 512
CONTEXT = 64
FRAME_S = FRAME / VAD_RATE


def model_path(name: str = "silero_vad.onnx") -> Path:
    """The ONNX file inside the installed silero-vad package (found without importing it)."""
    spec = importlib.util.find_spec("silero_vad")
    if spec is None or not spec.submodule_search_locations:
        raise EngineUnavailable("silero-vad is not installed (pip install silero-vad==6.2.3)")
    path = Path(list(spec.submodule_search_locations)[0]) / "data" / name
    if not path.is_file():
        raise ModelFileError(f"{path}: silero-vad model file missing; reinstall silero-vad")
    return path


def to_vad_rate(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """Mono float32 at 16 kHz (the audio room's `resample`; channels, if any, are averaged)."""
    return resample(samples, sample_rate, VAD_RATE)


class SileroVad:
    """Speech probability per 32 ms frame of 16 kHz audio; keeps the recurrent state between calls.

    One instance per stream (it is stateful); loading takes about 50 ms, so share it across
    files with `reset()` in between.
    """

    def __init__(self) -> None:
        try:
            import onnxruntime as ort  # deferred: the runtime loads only to detect speech
        except ImportError:  # pragma: no cover - pinned dependency
            raise EngineUnavailable("onnxruntime is not installed; silero-vad needs it") from None
        options = ort.SessionOptions()
        options.inter_op_num_threads = 1
        options.intra_op_num_threads = 1
        path = model_path()
        try:
            self._session = ort.InferenceSession(
                str(path), sess_options=options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own untyped errors
            raise ModelFileError(f"{path}: cannot be loaded by onnxruntime ({exc})") from None
        self._sr = np.array(VAD_RATE, dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        """Start a new stream."""
        self._state = np.zeros((2, 1, 128), dtype=np.float32)
        self._context = np.zeros(CONTEXT, dtype=np.float32)

    def frame_probability(self, frame: np.ndarray) -> float:
        """Probability that this 512-sample frame (16 kHz) is speech."""
        x = np.concatenate([self._context, np.asarray(frame, dtype=np.float32)])[None, :]
        out, self._state = self._session.run(
            None, {"input": x, "state": self._state, "sr": self._sr}
        )
        self._context = x[0, -CONTEXT:]
        return float(out[0, 0])

    def probabilities(self, samples_16k: np.ndarray) -> np.ndarray:
        """One probability per 512-sample frame of a whole recording (the last one zero-padded)."""
        self.reset()
        x = np.asarray(samples_16k, dtype=np.float32).reshape(-1)
        n = (len(x) + FRAME - 1) // FRAME
        padded = np.zeros(n * FRAME, dtype=np.float32)
        padded[: len(x)] = x
        probs = np.empty(n, dtype=np.float32)
        for i in range(n):
            probs[i] = self.frame_probability(padded[i * FRAME : (i + 1) * FRAME])
        self.reset()
        return probs


_idle: list[SileroVad] = []
_idle_lock = threading.Lock()


@contextmanager
def borrowed_vad() -> Iterator[SileroVad]:
    """A model for offline use that no other thread steps while the block runs: an idle one
    of the process's, or a new one (about 50 ms), kept for the next caller afterwards.

    Why not one model for the process: silero carries its state from frame to frame, and the
    pipeline hears a recording on a thread of its own while the main thread checks the inputs
    and segments with the voice detector; both stepping one state gave whisper other speech
    stretches from run to run, so other words (place.webm's first pass: "Grasp the spoon." in
    some encodings, "Grasp the spam." in others; found by the encode work of session 7)."""
    with _idle_lock:
        model = _idle.pop() if _idle else None
    if model is None:
        model = SileroVad()
    try:
        yield model
    finally:
        with _idle_lock:
            _idle.append(model)


def intervals_from_probabilities(
    probs: np.ndarray,
    n_samples: int,
    *,
    threshold: float = 0.5,
    min_speech_s: float = 0.25,
    min_silence_s: float = 0.1,
    pad_s: float = 0.03,
) -> list[tuple[float, float]]:
    """Speech intervals in seconds from per-frame probabilities (silero's hysteresis).

    Speech starts at a frame at or above `threshold` and ends after `min_silence_s` below
    `threshold - 0.15`; chunks shorter than `min_speech_s` are dropped; each is padded by `pad_s`
    (halving the gap between neighbours that would overlap), as `get_speech_timestamps` does.
    """
    neg = max(threshold - 0.15, 0.01)
    min_speech = VAD_RATE * min_speech_s
    min_silence = VAD_RATE * min_silence_s
    pad = int(VAD_RATE * pad_s)
    speeches: list[list[int]] = []
    triggered = False
    start = 0
    temp_end = 0
    for i, p in enumerate(probs):
        cur = FRAME * i
        if p >= threshold and temp_end:
            temp_end = 0
        if p >= threshold and not triggered:
            triggered, start = True, cur
            continue
        if p < neg and triggered:
            if not temp_end:
                temp_end = cur
            if cur - temp_end < min_silence:
                continue
            if temp_end - start > min_speech:
                speeches.append([start, temp_end])
            triggered, temp_end = False, 0
    if triggered and n_samples - start > min_speech:
        speeches.append([start, n_samples])
    for i, sp in enumerate(speeches):
        if i == 0:
            sp[0] = int(max(0, sp[0] - pad))
        if i != len(speeches) - 1:
            gap = speeches[i + 1][0] - sp[1]
            if gap < 2 * pad:
                sp[1] += int(gap // 2)
                speeches[i + 1][0] = int(max(0, speeches[i + 1][0] - gap // 2))
            else:
                sp[1] = int(min(n_samples, sp[1] + pad))
                speeches[i + 1][0] = int(max(0, speeches[i + 1][0] - pad))
        else:
            sp[1] = int(min(n_samples, sp[1] + pad))
    return [(s / VAD_RATE, e / VAD_RATE) for s, e in speeches]


def speech_intervals(samples: np.ndarray, sample_rate: int,
                     **rule: float) -> list[tuple[float, float]]:
    """Where speech is in a recording, as (start, end) seconds; silero-vad's defaults, or
    the `rule` keywords of `intervals_from_probabilities` (threshold, min_speech_s,
    min_silence_s, pad_s; one list of them, not a second copy here)."""
    x = to_vad_rate(samples, sample_rate)
    if len(x) == 0:
        return []
    with borrowed_vad() as model:
        probabilities = model.probabilities(x)
    return intervals_from_probabilities(probabilities, len(x), **rule)


# ----------------------------------------------------------------------------- streaming


class VadState(Enum):
    """Where the live speaker is."""

    QUIET = "quiet"
    STARTING = "starting"
    SPEAKING = "speaking"
    STOPPING = "stopping"


@dataclass(frozen=True)
class SpeechStarted:
    """Speech began at `t` seconds of the stream (reported `start_s` later)."""

    t: float


@dataclass(frozen=True)
class SpeechStopped:
    """Speech ended at `t` seconds of the stream (reported `stop_s` later)."""

    t: float


VadEvent = SpeechStarted | SpeechStopped


class StreamingVad:
    """Live voice activity with separate start and stop durations.

    Feed chunks of any length with `push(samples)`; the stream clock is the number of samples
    fed. `start_s`: how long speech must last before `SpeechStarted` (filters clicks);
    `stop_s`: how long silence must last before `SpeechStopped` (for end-of-turn use 0.6-1.0 s;
    for "is someone talking now" 0.1-0.3 s). Both events carry the time the change actually
    happened, not when it was confirmed.
    """

    def __init__(
        self,
        sample_rate: int = VAD_RATE,
        *,
        threshold: float = 0.5,
        start_s: float = 0.2,
        stop_s: float = 0.8,
        model: SileroVad | None = None,
    ) -> None:
        self.sample_rate = int(sample_rate)
        self.threshold = threshold
        self.release = max(threshold - 0.15, 0.01)
        self.start_s = start_s
        self.stop_s = stop_s
        self._model = model or SileroVad()
        self.state = VadState.QUIET
        self._buffer = np.zeros(0, dtype=np.float32)
        self._frames = 0
        self._since = 0.0
        self.last_probability = 0.0

    @property
    def speaking(self) -> bool:
        """Whether speech is going on now (including the unconfirmed end of it)."""
        return self.state in (VadState.SPEAKING, VadState.STOPPING)

    @property
    def time_s(self) -> float:
        """Seconds of audio processed so far."""
        return self._frames * FRAME_S

    def reset(self) -> None:
        """Forget the stream (a new turn, a new microphone)."""
        self._model.reset()
        self.state = VadState.QUIET
        self._buffer = np.zeros(0, dtype=np.float32)
        self._frames = 0

    def push(self, samples: np.ndarray) -> list[VadEvent]:
        """Process a chunk of audio at `sample_rate`; return the events it completed."""
        x = to_vad_rate(samples, self.sample_rate)
        self._buffer = np.concatenate([self._buffer, x])
        events: list[VadEvent] = []
        while len(self._buffer) >= FRAME:
            frame, self._buffer = self._buffer[:FRAME], self._buffer[FRAME:]
            p = self._model.frame_probability(frame)
            self.last_probability = p
            t = self._frames * FRAME_S
            self._frames += 1
            event = self._step(p, t)
            if event is not None:
                events.append(event)
        return events

    def _step(self, p: float, t: float) -> VadEvent | None:
        now = t + FRAME_S
        if self.state is VadState.QUIET:
            if p >= self.threshold:
                self.state, self._since = VadState.STARTING, t
        elif self.state is VadState.STARTING:
            if p < self.release:
                self.state = VadState.QUIET
            elif now - self._since >= self.start_s:
                self.state = VadState.SPEAKING
                return SpeechStarted(self._since)
        elif self.state is VadState.SPEAKING:
            if p < self.release:
                self.state, self._since = VadState.STOPPING, t
        elif self.state is VadState.STOPPING:
            if p >= self.threshold:
                self.state = VadState.SPEAKING
            elif now - self._since >= self.stop_s:
                self.state = VadState.QUIET
                return SpeechStopped(self._since)
        return None
