"""Microphone capture with sounddevice: list inputs, open one at its native rate, give 16 kHz mono.

Why the native rate: many devices (the Azure Kinect's 7-microphone array among them, at 48 kHz)
refuse 16 kHz or resample badly in the driver; we open them as they are and resample here,
block by block, with a stateful low-pass + interpolation so block edges leave no clicks. The
Kinect array is preferred when present (its channels are averaged: a cheap beam toward the
front). Audio that arrives while the `gate` is closed (the agent is speaking) is dropped in the
callback, so the agent's own voice never reaches voice activity detection.

Needs PortAudio (Debian `libportaudio2`); without it, or with no input device, opening fails
with a one-line `EngineUnavailable` / `DeviceNotFound`.
"""

from __future__ import annotations

import logging
import queue
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ites_agent.errors import DeviceNotFound, EngineUnavailable

if TYPE_CHECKING:
    from ites_agent.config import Settings

log = logging.getLogger(__name__)

TARGET_RATE = 16000
KINECT_NAMES = ("azure kinect", "k4a")


class GateLike(Protocol):
    """What the microphone asks of a gate (see `listening.Gate`)."""

    def is_open(self) -> bool:
        """Whether audio captured now may be heard."""


@dataclass(frozen=True)
class MicrophoneInfo:
    """One input device as sounddevice lists it."""

    index: int
    name: str
    channels: int
    default_rate: float
    host_api: str
    is_default: bool = False

    @property
    def is_kinect(self) -> bool:
        """Whether this is the Azure Kinect's microphone array."""
        return any(k in self.name.lower() for k in KINECT_NAMES)

    def as_json(self) -> dict:
        """For `ites devices --json`."""
        return {
            "index": self.index,
            "name": self.name,
            "channels": self.channels,
            "sample_rate": self.default_rate,
            "host_api": self.host_api,
            "default": self.is_default,
            "kinect": self.is_kinect,
        }


def _sd():
    try:
        import sounddevice
    except OSError:
        raise EngineUnavailable(
            "PortAudio library not found; install it (apt-get install libportaudio2)"
        ) from None
    except ImportError:
        raise EngineUnavailable(
            "sounddevice is not installed (pip install sounddevice==0.5.6)"
        ) from None
    return sounddevice


def list_microphones() -> list[MicrophoneInfo]:
    """Every input device (empty when there is none, or no PortAudio)."""
    try:
        sd = _sd()
    except EngineUnavailable:
        return []
    try:
        devices = sd.query_devices()
        apis = sd.query_hostapis()
        default_in = sd.default.device[0] if sd.default.device else -1
    except sd.PortAudioError:
        return []
    out = []
    for i, d in enumerate(devices):
        if d["max_input_channels"] > 0:
            api = apis[d["hostapi"]]["name"] if d["hostapi"] < len(apis) else ""
            out.append(
                MicrophoneInfo(
                    index=i,
                    name=d["name"],
                    channels=int(d["max_input_channels"]),
                    default_rate=float(d["default_samplerate"]),
                    host_api=api,
                    is_default=i == default_in,
                )
            )
    return out


def find_microphone(
    device: str | int | None = None, devices: list[MicrophoneInfo] | None = None
) -> MicrophoneInfo:
    """The input named (in part) or numbered `device`; None: a Kinect array, else the default.

    Raises one-line `DeviceNotFound` naming what was looked for and what there is.
    """
    mics = list_microphones() if devices is None else devices
    if not mics:
        raise DeviceNotFound("no microphone found (sounddevice lists no input device)")
    if device is None or device == "":
        for m in mics:
            if m.is_kinect:
                return m
        for m in mics:
            if m.is_default:
                return m
        return mics[0]
    for m in mics:
        if str(device) == str(m.index) or str(device).lower() in m.name.lower():
            return m
    names = ", ".join(f"{m.index}: {m.name}" for m in mics)
    raise DeviceNotFound(f"no microphone matches {device!r} (inputs: {names})")


class StreamResampler:
    """Block-by-block resampling to `out_rate` that gives the same signal as one whole pass.

    A 63-tap FIR low-pass below the output Nyquist (with its state carried across blocks)
    followed by linear interpolation at a continuously tracked read position. Speech
    recognition does not need better, and nothing here allocates more than a block.
    """

    def __init__(self, in_rate: float, out_rate: int = TARGET_RATE, taps: int = 63) -> None:
        from scipy.signal import firwin

        self.in_rate = float(in_rate)
        self.out_rate = int(out_rate)
        self.step = self.in_rate / self.out_rate
        self._passthrough = abs(self.step - 1.0) < 1e-9
        cutoff = min(0.45 * self.out_rate, 0.45 * self.in_rate)
        self._fir = firwin(taps, cutoff, fs=self.in_rate).astype(np.float64)
        self._zi = np.zeros(taps - 1)
        self._pos = 0.0  # read position, in input samples, relative to the current block start
        self._last = 0.0  # the last filtered sample of the previous block (for interpolation)

    def process(self, block: np.ndarray) -> np.ndarray:
        """The resampled samples for the next input block."""
        x = np.asarray(block, dtype=np.float64).reshape(-1)
        if self._passthrough or len(x) == 0:
            return x.astype(np.float32)
        from scipy.signal import lfilter

        y, self._zi = lfilter(self._fir, 1.0, x, zi=self._zi)
        ext = np.concatenate([[self._last], y])  # ext[k + 1] is y[k]
        n = len(y)
        positions = np.arange(self._pos, n - 1 + 1e-9, self.step)
        out = np.interp(positions + 1.0, np.arange(n + 1), ext) if len(positions) else np.zeros(0)
        self._pos = (positions[-1] + self.step - n) if len(positions) else self._pos - n
        self._last = y[-1]
        return out.astype(np.float32)


def to_mono(block: np.ndarray) -> np.ndarray:
    """(frames, channels) -> (frames,) by averaging the channels."""
    b = np.asarray(block, dtype=np.float32)
    return b.mean(axis=1) if b.ndim == 2 else b


class Microphone:
    """An open input device giving 16 kHz mono float32 chunks.

    Use as a context manager; iterate `chunks()` (blocks of about `block_s`). `gate`, when
    given, drops audio while it is closed.
    """

    def __init__(
        self,
        device: str | int | None = None,
        *,
        block_s: float = 0.032,
        gate: GateLike | None = None,
        max_queue_s: float = 30.0,
    ) -> None:
        self.info = find_microphone(device)
        self.rate = self.info.default_rate
        self.block = max(1, int(round(self.rate * block_s)))
        self.gate = gate
        self._queue: queue.Queue[np.ndarray] = queue.Queue(maxsize=int(max_queue_s / block_s) + 1)
        self._resampler = StreamResampler(self.rate, TARGET_RATE)
        self._stream = None
        self.overflows = 0

    @classmethod
    def from_settings(cls, settings: Settings | None = None, **kwargs) -> Microphone:
        """The microphone `asr.microphone` names."""
        from ites_agent.config import get_settings

        settings = settings or get_settings()
        return cls(settings.asr.microphone, **kwargs)

    def _callback(self, indata, frames, time_info, status) -> None:  # PortAudio's thread
        if status:
            self.overflows += 1
        if self.gate is not None and not self.gate.is_open():
            return
        try:
            self._queue.put_nowait(to_mono(indata).copy())
        except queue.Full:
            self.overflows += 1

    def __enter__(self) -> Microphone:
        sd = _sd()
        try:
            self._stream = sd.InputStream(
                device=self.info.index,
                samplerate=self.rate,
                channels=self.info.channels,
                dtype="float32",
                blocksize=self.block,
                callback=self._callback,
            )
            self._stream.start()
        except sd.PortAudioError as exc:
            raise DeviceNotFound(
                f"microphone {self.info.name!r} cannot be opened ({exc})"
            ) from None
        log.info(
            "listening on %s at %g Hz, %d channels", self.info.name, self.rate, self.info.channels
        )
        return self

    def __exit__(self, *exc) -> None:
        if self._stream is not None:
            self._stream.stop()
            self._stream.close()
            self._stream = None

    def drain(self) -> None:
        """Forget audio already captured (e.g. what was queued before the gate closed)."""
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return

    def chunks(self, timeout_s: float = 1.0) -> Iterator[np.ndarray]:
        """16 kHz mono chunks as they arrive; stops when the device stops sending."""
        while self._stream is not None:
            try:
                block = self._queue.get(timeout=timeout_s)
            except queue.Empty:
                if self.gate is not None and not self.gate.is_open():
                    continue  # silence because we are speaking, not a dead device
                raise DeviceNotFound(
                    f"microphone {self.info.name!r} stopped sending audio"
                ) from None
            yield self._resampler.process(block)
