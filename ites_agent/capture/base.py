"""One interface for everything that shows the agent a demonstration: frames, depth, audio.

A `Source` delivers two kinds of packets in time order: `FramePacket` (a colour frame, and the
depth aligned to it where the source has depth) and `AudioChunk` (mono float32 samples). Both
carry `t`, seconds on one clock that starts at the source's first frame, so audio and video
stay aligned whatever the devices' own clocks do.

Frame indices are slots on a constant-rate timeline (`index = round(t * fps)`), not counts of
frames delivered: a frame that a camera or a slow reader lost leaves a gap in the indices, and
consumers (the recorder, the live driver) fill that gap by repeating the previous frame, so
frame `i` of a recording is at `i / fps` seconds and lines up with the audio. `dropped` counts
the frames a source lost.

Why a background producer and a bounded buffer (`PacketBuffer`): a camera keeps delivering at
30 Hz whether or not the reader keeps up; like a driver's ring buffer, the oldest frames are
overwritten when the reader falls behind, and that loss is counted rather than hidden. Audio is
never dropped by the buffer (it is small and a gap in it would shift every later word).
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ites_agent.intrinsics import Intrinsics


@dataclass(frozen=True)
class FramePacket:
    """One colour frame (BGR uint8) at slot `index`, `t` seconds after the first frame.

    `depth_mm` is uint16 millimetres aligned to the colour frame (0 = no reading), or None.
    """

    index: int
    t: float
    color_bgr: np.ndarray = field(repr=False)
    depth_mm: np.ndarray | None = field(default=None, repr=False)
    host_t: float = 0.0
    """`time.monotonic()` when the packet was made available (for latency figures)."""


@dataclass(frozen=True)
class AudioChunk:
    """Mono float32 samples in [-1, 1]; the first one was captured at `t` seconds."""

    t: float
    samples: np.ndarray = field(repr=False)
    sample_rate: int
    host_t: float = 0.0

    @property
    def duration_s(self) -> float:
        return len(self.samples) / self.sample_rate

    @property
    def end_t(self) -> float:
        return self.t + self.duration_s


Packet = FramePacket | AudioChunk


class SlotClock:
    """Puts frames with jittery timestamps on a constant-rate timeline.

    `slot(t)` gives the frame index for a frame captured `t` seconds after the first one, or
    None when the frame falls in the slot already taken (a camera running a little fast): it
    is then skipped. A slot jumped over is a lost frame (`lost`).
    """

    def __init__(self, fps: float) -> None:
        self.fps = float(fps)
        self.last: int | None = None
        self.lost = 0

    def slot(self, t: float) -> int | None:
        index = int(round(t * self.fps))
        if self.last is not None:
            if index <= self.last:
                return None
            self.lost += index - self.last - 1
        self.last = index
        return index


class PacketBuffer:
    """Thread-safe packet queue between a producer thread and the reader.

    Holds at most `max_frames` frames: when full, the oldest frame is dropped (and counted).
    Audio chunks are kept. `close()` marks the end of the stream; `error` carries a producer's
    failure to the reader.
    """

    def __init__(self, max_frames: int = 8) -> None:
        self.max_frames = max(1, int(max_frames))
        self._items: deque[Packet] = deque()
        self._frames = 0
        self._cond = threading.Condition()
        self.dropped = 0
        self.closed = False
        self.error: BaseException | None = None

    def put(self, packet: Packet, block: bool = False) -> None:
        """Queue `packet`; when full, drop the oldest frame, or with `block` wait for room
        (a reader of files that must lose nothing)."""
        with self._cond:
            if isinstance(packet, FramePacket):
                if block:
                    while self._frames >= self.max_frames and not self.closed:
                        self._cond.wait(0.5)
                elif self._frames >= self.max_frames:
                    self._drop_oldest_frame()
                self._frames += 1
            self._items.append(packet)
            self._cond.notify_all()

    def _drop_oldest_frame(self) -> None:
        for i, item in enumerate(self._items):
            if isinstance(item, FramePacket):
                del self._items[i]
                self._frames -= 1
                self.dropped += 1
                return

    def get(self, timeout: float | None = None) -> Packet | None:
        """The next packet; None at the end of the stream or after `timeout` seconds.

        Raises the producer's error once the queue is drained.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._items:
                if self.closed:
                    if self.error is not None:
                        raise self.error
                    return None
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining)
            packet = self._items.popleft()
            if isinstance(packet, FramePacket):
                self._frames -= 1
                self._cond.notify_all()
            return packet

    def close(self, error: BaseException | None = None) -> None:
        with self._cond:
            self.closed = True
            if error is not None and self.error is None:
                self.error = error
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)


class Source(ABC):
    """Something that shows a demonstration: a camera with a microphone, or recorded files.

    Use as a context manager or call `open()` / `close()`; then `read()` packets until it
    returns None (the end), or iterate. Properties are valid after `open()`.
    """

    #: Short name for logs and errors: `kinect`, `webcam:0`, the file's path.
    name: str = "source"
    #: Whether the source paces itself like a camera (true for devices and realtime files).
    live: bool = True

    def __init__(self) -> None:
        self._opened = False
        # Every source knows these once opened; subclasses set them in __init__ / open().
        self._fps: float = 30.0
        self._size: tuple[int, int] = (0, 0)
        self._intrinsics: Intrinsics | None = None

    @abstractmethod
    def open(self) -> None:
        """Acquire the device or files; raise `DeviceNotFound` / `MediaError` (one line)."""

    @abstractmethod
    def read(self, timeout: float | None = None) -> Packet | None:
        """The next packet in time order, or None when the stream has ended.

        With a `timeout`, a live source may also return None when nothing came in that time;
        check `ended` to tell the two apart.
        """

    @abstractmethod
    def close(self) -> None:
        """Release everything; safe to call twice."""

    @property
    def fps(self) -> float:
        """Nominal frame rate."""
        return self._fps

    @property
    def frame_size(self) -> tuple[int, int]:
        """(width, height) of the colour frames."""
        return self._size

    @property
    def intrinsics(self) -> Intrinsics:
        """Colour camera intrinsics at `frame_size`."""
        if self._intrinsics is None:
            raise RuntimeError("intrinsics before open()")
        return self._intrinsics

    @property
    @abstractmethod
    def has_audio(self) -> bool:
        """Whether audio chunks will come."""

    @property
    def has_depth(self) -> bool:
        """Whether frames carry depth."""
        return False

    @property
    def sample_rate(self) -> int:
        """Rate of the audio chunks (48 kHz unless the device cannot)."""
        return 48000

    @property
    def dropped(self) -> int:
        """Frames lost so far (the reader was too slow, or the camera skipped)."""
        return 0

    @property
    def ended(self) -> bool:
        """Whether the stream is over (files: played to the end)."""
        return False

    def __enter__(self) -> Source:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self) -> Iterator[Packet]:
        while True:
            packet = self.read(timeout=None)
            if packet is None:
                return
            yield packet


def mono_float32(samples: np.ndarray) -> np.ndarray:
    """Mono float32 from (n,) or (n, channels) samples of any numeric type (channels averaged)."""
    x = np.asarray(samples)
    if x.dtype.kind in "iu":
        info = np.iinfo(x.dtype)
        x = (x.astype(np.float32) - (info.max + info.min + 1) / 2) / ((info.max - info.min + 1) / 2)
    x = x.astype(np.float32, copy=False)
    if x.ndim == 2:
        x = x.mean(axis=1) if x.shape[1] > 1 else x[:, 0]
    return np.ascontiguousarray(x, dtype=np.float32)
