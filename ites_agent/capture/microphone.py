"""A microphone through sounddevice, delivering `AudioChunk`s on the camera's clock.

Why the timing is worked out here: audio and video come from two devices with two clocks. Each
chunk's first sample is dated on the host's monotonic clock (PortAudio's ADC time when the
host API gives it, else the callback time minus the chunk and the input latency), relative to
the `origin` the video source sets at its first frame. After the first chunk, times follow the
sample count, so the audio stays contiguous; when the sample clock and the host clock part by
more than `resync_s` (an input overflow lost samples) the sample clock is reset to the host
clock and the gap is counted, so the recorder pads silence there and later words stay aligned.
`drift_s` is the latest difference between the two clocks (the audio/video drift figure).
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from ites_agent.capture.base import AudioChunk, PacketBuffer, mono_float32
from ites_agent.capture.devices import (
    MicrophoneInfo,
    find_microphone,
    list_microphones,
    portaudio_error,
    quiet_stderr,
)
from ites_agent.errors import DeviceNotFound

log = logging.getLogger(__name__)


class AudioClock:
    """Dates chunks: host time of their first sample -> stream time on the sample clock."""

    def __init__(self, sample_rate: int, resync_s: float = 0.1) -> None:
        self.rate = int(sample_rate)
        self.resync_s = resync_s
        self.origin: float | None = None
        self._next_t: float | None = None
        self.drift_s = 0.0
        self.max_drift_s = 0.0
        self.resyncs = 0
        self.lost_s = 0.0

    def date(self, host_start: float, n: int) -> tuple[float, int] | None:
        """(t, samples to skip at the head) for a chunk of `n` samples, or None to discard it
        (before the origin, or no origin yet)."""
        if self.origin is None:
            return None
        host_t = host_start - self.origin
        skip = 0
        if self._next_t is None:
            if host_t + n / self.rate <= 0:
                return None
            if host_t < 0:
                skip = min(n, int(round(-host_t * self.rate)))
                host_t = 0.0
            self._next_t = host_t
        t = self._next_t
        self.drift_s = t - host_t
        self.max_drift_s = max(self.max_drift_s, abs(self.drift_s))
        if abs(self.drift_s) > self.resync_s:
            if host_t > t:
                self.lost_s += host_t - t
            self.resyncs += 1
            t = host_t
        self._next_t = t + (n - skip) / self.rate
        return t, skip


class Microphone:
    """An input stream that puts `AudioChunk`s into `buffer` from PortAudio's callback thread."""

    def __init__(
        self,
        device: MicrophoneInfo,
        buffer: PacketBuffer,
        *,
        sample_rate: int = 48000,
        chunk_s: float = 0.032,
    ) -> None:
        self.device = device
        self.buffer = buffer
        self.requested_rate = int(sample_rate)
        self.chunk_s = chunk_s
        self.rate = int(sample_rate)
        self.clock = AudioClock(self.rate)
        self.overflows = 0
        self._stream = None
        self._lock = threading.Lock()

    def start(self) -> None:
        """Open and start the stream at 48 kHz, or at the device's own rate if it refuses."""
        import sounddevice as sd  # deferred: loads PortAudio, only when a microphone starts

        channels = max(1, min(self.device.channels, 8))
        last_error: Exception | None = None
        for rate in dict.fromkeys([self.requested_rate, int(self.device.default_sample_rate)]):
            if rate <= 0:
                continue
            try:
                with quiet_stderr():
                    stream = sd.InputStream(
                        device=self.device.index, channels=channels, samplerate=rate,
                        blocksize=max(1, int(round(self.chunk_s * rate))), dtype="float32",
                        callback=self._callback,
                    )
                    stream.start()
            except Exception as exc:  # sounddevice.PortAudioError and friends
                last_error = exc
                continue
            self.rate = rate
            self.clock = AudioClock(rate)
            self._stream = stream
            if rate != self.requested_rate:
                log.info("microphone %s runs at %d Hz (asked %d)", self.device.name, rate,
                         self.requested_rate)
            return
        raise DeviceNotFound(
            f"microphone {self.device.index} ({self.device.name}): cannot be opened ({last_error})"
        )

    def set_origin(self, origin: float) -> None:
        """Stream time 0 is `origin` on `time.monotonic()` (the first video frame)."""
        with self._lock:
            if self.clock.origin is None:
                self.clock.origin = origin

    def _callback(self, indata, frames, time_info, status) -> None:
        now = time.monotonic()
        if status and getattr(status, "input_overflow", False):
            self.overflows += 1
        latency = 0.0
        try:
            if time_info.inputBufferAdcTime > 0 and time_info.currentTime > 0:
                latency = time_info.currentTime - time_info.inputBufferAdcTime
        except AttributeError:
            latency = 0.0
        if not 0.0 < latency < 1.0:
            stream_latency = self._stream.latency if self._stream is not None else 0.0
            latency = frames / self.rate + float(stream_latency or 0.0)
        with self._lock:
            dated = self.clock.date(now - latency, frames)
        if dated is None:
            return
        t, skip = dated
        samples = mono_float32(np.array(indata[skip:], copy=True))
        if len(samples):
            self.buffer.put(AudioChunk(t=t, samples=samples, sample_rate=self.rate, host_t=now))

    def stop(self) -> None:
        if self._stream is not None:
            try:
                self._stream.stop()
                self._stream.close()
            except Exception:  # closing a stream whose device vanished
                pass
            self._stream = None


def open_microphone(
    spec: str | int | None,
    buffer: PacketBuffer,
    *,
    prefer: str | None = None,
    required: bool = True,
    sample_rate: int = 48000,
    chunk_s: float = 0.032,
) -> Microphone | None:
    """Find and start the microphone `spec` names (see `find_microphone`); None when `spec` is
    `none`, or when none is found and it is not `required`."""
    if spec is not None and str(spec).strip().lower() == "none":
        return None
    info = find_microphone(spec, prefer=prefer)
    if info is None:
        if not required:
            return None
        why = portaudio_error()
        if why:
            raise DeviceNotFound(f"no microphone: {why}")
        if spec is not None and str(spec).strip():
            names = ", ".join(f"{m.index}: {m.name}" for m in list_microphones()) or "none"
            raise DeviceNotFound(
                f"microphone {spec!r} not found (sounddevice inputs: {names}); "
                "set capture.microphone, or `none` to teach without voice"
            )
        raise DeviceNotFound(
            "no microphone found: sounddevice lists no audio input device "
            "(set capture.microphone=none to teach without voice)"
        )
    mic = Microphone(info, buffer, sample_rate=sample_rate, chunk_s=chunk_s)
    mic.start()
    return mic
