"""The microphone as the voice loop's audio source: open an input at its native rate, give 16 kHz.

Why the native rate: many devices (the Azure Kinect's 7-microphone array among them, at 48 kHz)
refuse 16 kHz or resample badly in the driver; we open them as they are and resample here,
block by block, with the audio room's `StreamResampler`, so block edges leave no clicks. The
inputs are listed in one place, `capture.devices` (the hardware layer); the Kinect array is
preferred when present (its channels are averaged: a cheap beam toward the front). Every
block is delivered, also while the agent speaks: the voice loop gates its own voice on the
stream clock (and listens for a barge-in meanwhile).

Needs PortAudio (Debian `libportaudio2`); without it, or with no input device, opening fails
with a one-line `EngineUnavailable` / `DeviceNotFound`.
"""

from __future__ import annotations

import logging
import queue
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from ites_agent.capture import devices
from ites_agent.capture.devices import KINECT_MIC_NAME, MicrophoneInfo
from ites_agent.errors import DeviceNotFound, EngineUnavailable
from ites_agent.speech.audio import RATE, StreamResampler, to_mono

if TYPE_CHECKING:
    from ites_agent.config import Settings

log = logging.getLogger(__name__)

def _sd():
    """sounddevice, imported on first use: deferred because it needs the PortAudio system
    library, which a machine without audio lacks (the error then says what to install)."""
    try:
        import sounddevice  # deferred: needs PortAudio (see the docstring)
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
    """Every input device, as `capture.devices` lists them (empty without PortAudio)."""
    return devices.list_microphones()


def find_microphone(device: str | int | None = None) -> MicrophoneInfo:
    """The input named (in part) or numbered `device`; None: the Kinect array, else the default
    (`capture.devices.find_microphone` chooses). Raises a one-line `DeviceNotFound` naming what
    was looked for and what there is."""
    info = devices.find_microphone(device, prefer=KINECT_MIC_NAME)
    if info is not None:
        return info
    mics = devices.list_microphones()
    if not mics:
        raise DeviceNotFound("no microphone found (sounddevice lists no input device)")
    names = ", ".join(f"{m.index}: {m.name}" for m in mics)
    raise DeviceNotFound(f"no microphone matches {device!r} (inputs: {names})")


class Microphone:
    """An open input device giving 16 kHz mono float32 chunks.

    Use as a context manager; iterate `chunks()` (blocks of about `block_s`). It is an
    `AudioSource` of the voice loop (`room`: its audio goes on while the agent speaks).
    """

    def __init__(
        self,
        device: str | int | None = None,
        *,
        block_s: float = 0.032,
        max_queue_s: float = 30.0,
    ) -> None:
        self.info = find_microphone(device)
        self.rate = self.info.default_sample_rate
        self.block = max(1, int(round(self.rate * block_s)))
        self._queue: queue.Queue[np.ndarray] = queue.Queue(maxsize=int(max_queue_s / block_s) + 1)
        self._resampler = StreamResampler(self.rate, RATE)
        self._stream = None
        self.overflows = 0

    @classmethod
    def from_settings(cls, settings: Settings, **kwargs) -> Microphone:
        """The microphone `asr.microphone` names."""
        return cls(settings.asr.microphone, **kwargs)

    def _callback(self, indata, frames, time_info, status) -> None:  # PortAudio's thread
        if status:
            self.overflows += 1
        try:
            self._queue.put_nowait(to_mono(indata, channel_axis=1))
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
        """Forget audio already captured (queued while nobody listened)."""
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
                raise DeviceNotFound(
                    f"microphone {self.info.name!r} stopped sending audio"
                ) from None
            yield self._resampler.process(block)
