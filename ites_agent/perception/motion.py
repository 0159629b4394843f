"""The luminance motion signal: how much the picture changes from one frame to the next.

The paper's signal is the Y channel of YUV, smoothed by a 50x50 moving average at 1280x720,
the absolute difference of adjacent smoothed frames, averaged over the frame. A hand that stops
makes the signal dip; the stop detector (`stops.py`) looks for those dips.

Why it is computed on a small picture: a 50x50 box average followed by a mean over the frame
only keeps detail coarser than the box, so the frame is first area-averaged down to
`PAPER_WORK_HEIGHT` rows (10x at 720p) and then box-filtered with the window scaled the same way
(5x5). That is the same quantity sampled on a coarser grid, it costs about 1 ms per 1280x720
frame instead of about 6 ms, and it makes the signal identical in scale for every frame size
(the window is specified at 720p and scales with the frame height). The robust signal
(`compensate=True`) samples it twice as coarsely again (`WORK_HEIGHT` rows, a 3x3 box: one cell
every 20 px at 720p, still finer than the 50 px box), a quarter of the cells for every step
below. It is noisier: on the benchmark's copies its stops alone were right, but 8 darkened,
slowed and sped-up copies got an empty first segment (restlessness in the opening read as a
first movement) until `stops.py` treated the opening pause apart; with that, 0 stop and 0
segment errors on the 27 rows, the 15 stress rows and the long recording.

Why files are read as luma (`luma_frames`): the signal needs only Y, which the decoder already
has as a plane; converting every frame to BGR and back to grey cost more than all the rest of
the signal. Limited-range Y (16-235, what video uses) is stretched to 0-255, the scale the grey
of a BGR frame has, so a file and a camera's BGR frames give the same signal.

Why `compensate=True` (the default; the paper's baseline uses `False`), four robustness steps:
- Exposure: auto-exposure, flicker and light changes alter every pixel at once. Brightness in
  gamma-encoded video changes by a common factor (a gain) plus a small offset, so the previous
  frame is scaled by the median per-cell brightness ratio and the median signed difference is
  subtracted before taking the absolute difference; a hand covers a small part of the frame, so
  the medians are not moved by it.
- Overlays: a burned-in subtitle or an on-screen clock changes in one step and then stays, while
  a moving hand changes a cell over several frames. Each cell keeps the smallest of its last
  `TRANSIENT_FRAMES` absolute differences, which removes one- and two-frame changes (subtitles,
  codec key-frame pulses) but keeps movement.
- Repeated frames: a camera or encoder that holds a frame when light or bandwidth is short, or a
  video slowed without blending, shows a moving hand as change, no change, change. The minimum
  over consecutive frames would erase that movement, so a frame whose whole-picture change drops
  below `REPEAT_DROP` of the previous frame's is taken for a repeat: it adds nothing to the
  transient filter and keeps the previous value (at most `REPEAT_HOLD_FRAMES` in a row). A
  hand that really stops only gets its stillness a frame or two later.
- Noise: sensor and codec noise is spread over the whole frame, a hand is not. The per-frame
  noise level is the median cell change (the hand moves a minority of cells); only the part of
  each cell's change above `NOISE_FACTOR` times that level counts. (The medians are taken on
  every 4th cell: as robust, a quarter of the cost.)
- Scale: the mean is expressed in percent of the frame's mean brightness, so a darkened copy of
  a video gives the same signal.
The difference is taken in float32, never on unsigned integers (the reference wrapped a small
darkening to a huge change).

Why the robust steps run on batches of frames (`MotionMeter.push_batch`): on 64x36 cells each
step is a few microseconds of arithmetic behind a Python call, and the steps were about 25 calls
a frame (52 us a frame at 360p, as much as the paper's whole difference and more than half of the
smoothing). `motion_signal` smooths frames as they are decoded and compares `BATCH_FRAMES` of
them at once, each frame's cells in one row of a (frames x cells) array: the medians are one
partition along the rows, the differences and the transient minimum are whole-array operations,
and only the repeated-frame hold, which decides which differences enter the transient filter,
stays a loop over scalars. 20 us a frame instead of 52 (measured ABAB on place.webm's
smoothed frames). `segment_video`, ites CPU over the paper's, ABAB best of 8: place 1.01 ->
0.96, shelf 0.6x 1.01 -> 0.95, throw 720p 1.14 -> 1.13; `benchmarks/segmentation.py` side by
side: 2.5-4.4 % cheaper over three runs at load 1.2-2 (21.9 / 22.9 s, 20.2 / 20.7 s, 19.2 /
19.7 s; before: 21.7 / 22.0 s, 23.7 / 22.9 s). Not all of the saving shows: PyAV's threaded
decoder spends more CPU the less the consumer does between frames (its decode CPU fell from
362 to 333 us a frame at 360p as a dummy consumer went from 0 to 150 us; at 720p H.264 about
840 against 790 us for 200 and 400 us), so a cheaper signal pays part of its saving back there
(on throw 720p the two methods take the same wall time, decoding bound). The smoothing could
not be made cheaper: its float 5x area average is OpenCV's fastest way there (the integral
image, numpy sums, `cv2.reduce` and uint16 sums were slower in the decode loop).
The live detector pushes one frame at a time through the same function (a batch of one), so
the two give the same values to the last bit (each row is reduced on its own, whatever the
batch); a frame costs it more that way (139 us against 52), which a camera's 30 frames a
second do not notice (0.4 % of a core).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ites_agent.errors import MediaError

#: Rows of the paper's working picture (720 / 10)...
PAPER_WORK_HEIGHT = 72
#: ...and of the robust signal's (720 / 20; see the module docstring).
WORK_HEIGHT = 36
#: Frame height at which `window_px_at_720p` is specified.
REFERENCE_HEIGHT = 720
#: Cells darker than this (0-255) do not vote for the exposure gain: their ratio is mostly noise.
_MIN_GAIN_LUMA = 16.0
#: A cell must change for this many consecutive frames to count (removes overlay steps).
TRANSIENT_FRAMES = 3
#: A frame that changes less than this fraction of the frame before it is taken for a repeat...
REPEAT_DROP = 0.3
#: ...at most this many frames in a row (longer, the picture has really stopped changing).
REPEAT_HOLD_FRAMES = 2
#: Only the part of a cell's change above this many times the frame's median change counts.
NOISE_FACTOR = 4.0
#: `motion_signal` compares this many smoothed frames at a time (see the module docstring; 64
#: cost 1-1.5 us a frame more, 32 another 2-3 us).
BATCH_FRAMES = 128
#: The medians (exposure gain and offset, noise level) are taken on every this-many-th row and
#: column: the hand covers a minority of the cells however many are sampled.
MEDIAN_STEP = 2
#: Limited-range luma (video's usual Y, 16-235) to the 0-255 scale of a BGR frame's grey.
_LIMITED_BLACK = np.float32(16.0)
_LIMITED_SCALE = np.float32(255.0 / 219.0)


def row_medians(values: np.ndarray) -> np.ndarray:
    """The median of each row of a 2-D array, `values` reordered in place (pass a temporary).
    `np.median` did the same with more checks and a copy, which cost more than the partition."""
    k = values.shape[1] // 2
    if values.shape[1] % 2:
        values.partition(k, axis=1)
        return values[:, k]
    values.partition((k - 1, k), axis=1)
    return (values[:, k - 1] + values[:, k]) / values.dtype.type(2)


def exposure_gains(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """For each row (a frame's sampled cells), the median ratio of `current` to `previous`
    over the cells brighter than `_MIN_GAIN_LUMA` in `previous` (1.0 when none is): darker
    cells' ratios are mostly noise. Dark cells are put last and each row's median is taken
    among its own bright cells, one partition for the batch."""
    bright = previous > _MIN_GAIN_LUMA
    if bright.all():
        return row_medians(current / previous)
    ratio = np.divide(current, previous, out=np.full_like(current, np.inf), where=bright)
    voters = bright.sum(axis=1)
    low, high = np.maximum(voters - 1, 0) // 2, voters // 2
    ratio.partition(sorted({*low.tolist(), *high.tolist()}), axis=1)  # union1d: 5 us more
    rows = np.arange(len(ratio))
    gain = (ratio[rows, low] + ratio[rows, high]) / ratio.dtype.type(2)
    gain[voters == 0] = 1.0
    return gain


def work_size(width: int, height: int, rows: int = WORK_HEIGHT) -> tuple[int, int]:
    """(width, height) of a working picture of `rows` rows for a frame of `width` x `height`."""
    if height <= rows:
        return width, height
    return max(1, round(width * rows / height)), rows


def work_window(height: int, window_px_at_720p: int, rows: int = WORK_HEIGHT) -> int:
    """Box side in working pixels: the 720p window scaled to the frame, then to the work grid
    (halves round up: 2.5 cells is a 3x3 box)."""
    native = window_px_at_720p * height / REFERENCE_HEIGHT
    scale = work_size(1, height, rows)[1] / height
    return max(1, int(native * scale + 0.5))


def integer_halvings(height: int) -> int:
    """How often a frame `height` rows high is halved before the float average to
    `WORK_HEIGHT` rows: while the halves keep at least 4x its rows (cells of 4x4 and more
    half-frame pixels, whose rounding is finer than video noise). Once at 360p, twice at
    720p and 1080p. (A second halving at 360p was no cheaper: the float average from 90 rows
    to 36 is not a whole ratio, off OpenCV's fast path.)"""
    halvings = 0
    while height // 2 >= 4 * WORK_HEIGHT:
        height //= 2
        halvings += 1
    return halvings


class MotionMeter:
    """Turns frames, one at a time, into motion values; the same code serves files and cameras.

    `push(frame)` returns the change from the previous frame (0.0 for the first frame).
    """

    def __init__(
        self,
        frame_shape: tuple[int, ...],
        *,
        window_px_at_720p: int = 50,
        compensate: bool = True,
    ) -> None:
        height, width = int(frame_shape[0]), int(frame_shape[1])
        if height <= 0 or width <= 0:
            raise ValueError(f"frame shape {frame_shape} has no pixels")
        rows = WORK_HEIGHT if compensate else PAPER_WORK_HEIGHT
        self.frame_size = (width, height)
        self.work = work_size(width, height, rows)
        self.halvings = integer_halvings(height) if compensate else 0
        """Times the robust signal's frame is halved in whole grey levels (see `smooth`)."""
        self.window = work_window(height, window_px_at_720p, rows)
        self.compensate = compensate
        self._previous: np.ndarray | None = None
        self._recent: list[np.ndarray] = []
        self._last_raw: float | None = None
        self._last_value = 0.0
        self._held = 0
        self._entries = 0
        """Differences that entered the transient filter so far (see `_hold_repeats`)."""
        self._halves: list[np.ndarray] | None = None

    @property
    def delay(self) -> int:
        """Frames by which a value lags the change it measures (the transient filter's centre)."""
        return (TRANSIENT_FRAMES - 1) // 2 if self.compensate else 0

    def reset(self) -> None:
        """Forget the previous frames (after a gap in the stream)."""
        self._previous = None
        self._recent = []
        self._last_raw, self._last_value, self._held, self._entries = None, 0.0, 0, 0

    def _buffers(self, shape: tuple[int, int]) -> tuple[list[np.ndarray], np.ndarray]:
        """The halved frames (whole grey levels) and their float copy, allocated once: a new
        230 kB float frame at every frame cost more than filling it (fresh pages each time)."""
        if self._halves is None:
            h, w = shape
            self._halves = []
            for _ in range(self.halvings):
                h, w = h // 2, w // 2
                self._halves.append(np.empty((h, w), np.uint8))
            self._grey = np.empty((h, w), np.float32)
        return self._halves, self._grey

    def smooth(self, frame: np.ndarray, limited_range: bool = False) -> np.ndarray:
        """Luminance of `frame` (BGR, BGRA or one channel) on the working grid, box-averaged,
        as float32 on the 0-255 scale; `limited_range`: a luma plane in video's 16-235."""
        import cv2  # deferred: OpenCV is slow to import and only frame work needs it

        if frame.ndim == 3:
            if frame.shape[2] == 4:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
            else:
                # BGR2GRAY uses Y = 0.299 R + 0.587 G + 0.114 B, the Y of YUV (BT.601).
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        if (frame.shape[1], frame.shape[0]) != self.frame_size:
            raise ValueError(
                f"frame of {frame.shape[1]}x{frame.shape[0]} in a stream of "
                f"{self.frame_size[0]}x{self.frame_size[1]}"
            )
        if not self.compensate:
            if self.work != self.frame_size:
                frame = cv2.resize(frame, self.work, interpolation=cv2.INTER_AREA)
            small = frame.astype(np.float32)
        else:
            # halved in whole grey levels while that is finer than the noise (OpenCV's 2x area
            # average is its fastest), the rest in float: averaged to 36 rows at once, cells
            # would round to whole grey levels, coarser than their noise, and the noise level
            # (a median) would read 0
            halves, grey = self._buffers(frame.shape[:2])
            for half in halves:
                frame = cv2.resize(
                    frame, (half.shape[1], half.shape[0]), dst=half, interpolation=cv2.INTER_AREA
                )
            grey[...] = frame
            small = grey.copy() if grey.shape == self.work[::-1] else cv2.resize(
                grey, self.work, interpolation=cv2.INTER_AREA
            )
        if limited_range:
            small -= _LIMITED_BLACK
            small *= _LIMITED_SCALE
        if self.window > 1:
            small = cv2.boxFilter(
                small, -1, (self.window, self.window), borderType=cv2.BORDER_REFLECT
            )
        return small

    def push(self, frame: np.ndarray, limited_range: bool = False) -> float:
        """Motion between the previous frame and this one (`limited_range`: see `smooth`)."""
        return self.push_smoothed(self.smooth(frame, limited_range))

    def push_smoothed(self, current: np.ndarray) -> float:
        """Motion between the previous frame and this one, given as `smooth` returned it."""
        return self.push_batch([current])[0]

    def push_batch(self, frames: Sequence[np.ndarray]) -> list[float]:
        """Motion values of consecutive frames as `smooth` returned them: the values
        `push_smoothed` gives one frame at a time, which is this with a batch of one (one
        implementation for the live detector and `motion_signal`)."""
        if len(frames) == 0:
            return []
        if not self.compensate:
            return self._paper_changes(frames)
        previous = self._previous
        chain = np.stack(frames if previous is None else [previous, *frames])
        self._previous = chain[-1]
        values = [0.0] if previous is None else []
        if len(chain) > 1:
            values += self._changes(chain)
        return values

    def _paper_changes(self, frames: Sequence[np.ndarray]) -> list[float]:
        """The paper's mean absolute difference, frame by frame: one OpenCV call a frame,
        which a batch would not make cheaper (stacking the batch made segment_video 2 % dearer)."""
        import cv2  # deferred: OpenCV is slow to import and only frame work needs it

        values = []
        for current in frames:
            previous, self._previous = self._previous, current
            if previous is None:
                values.append(0.0)
            else:
                values.append(float(cv2.norm(current, previous, cv2.NORM_L1)) / current.size)
        return values

    def _changes(self, chain: np.ndarray) -> list[float]:
        """Motion between each frame of `chain` (frames x rows x columns) and the one before
        it in the compensated, overlay- and noise-robust form (see the module docstring).
        The arithmetic runs on the whole batch at once, each frame's cells in a row of their
        own, so a value does not depend on the batch it came in; only the repeated-frame hold
        (`_hold_repeats`) is a scalar pass."""
        n = chain[0].size
        count = len(chain) - 1
        step = MEDIAN_STEP
        sampled = chain[:, ::step, ::step].reshape(len(chain), -1)
        prev_s, cur_s = sampled[:-1], sampled[1:]
        gain = exposure_gains(prev_s, cur_s)
        offset = row_medians(cur_s - prev_s * gain[:, np.newaxis])
        flat = chain.reshape(len(chain), -1)
        diff = np.multiply(flat[:-1], gain[:, np.newaxis])
        np.subtract(flat[1:], diff, out=diff)
        diff -= offset[:, np.newaxis]
        np.abs(diff, out=diff)
        entered = self._hold_repeats((diff.sum(axis=1) / n).tolist())
        if not entered.any():
            return [self._last_value] * count
        lasting = self._lasting(diff if entered.all() else diff[entered])
        cells = lasting.reshape(-1, *chain.shape[1:])[:, ::step, ::step]
        noise = NOISE_FACTOR * row_medians(cells.reshape(len(lasting), -1))
        # the mean of max(lasting - noise, 0), what lies above the noise less noise per cell,
        # as the sum of max(lasting, noise) less n times the noise: one pass fewer
        np.maximum(lasting, noise[:, np.newaxis], out=lasting)
        excess = np.maximum(lasting.sum(axis=1) - noise * n, 0.0)
        level = np.maximum(flat[1:].sum(axis=1)[entered] / n, 1.0)
        fresh = iter((excess / n * 100.0 / level).tolist())
        values = []
        for is_new in entered:
            if is_new:
                self._last_value = next(fresh)
            values.append(self._last_value)
        return values

    def _lasting(self, entries: np.ndarray) -> np.ndarray:
        """Each cell's smallest change over the last `TRANSIENT_FRAMES` differences that
        entered the filter, for each of `entries` (the new ones, in order), fewer at the start
        of a stream; the last ones are kept for the next batch."""
        before = self._recent
        lasting = entries.copy()
        for back in range(1, TRANSIENT_FRAMES):
            np.minimum(lasting[back:], entries[:-back], out=lasting[back:])
            for i in range(min(back, len(entries))):  # those whose earlier entries came before
                if back - i <= len(before):
                    np.minimum(lasting[i], before[i - back], out=lasting[i])
        kept = len(before) + len(entries) + 1 - TRANSIENT_FRAMES
        self._recent = (before + list(entries))[max(0, kept) :]
        return lasting

    def _hold_repeats(self, raws: list[float]) -> np.ndarray:
        """Which of consecutive differences (their whole-picture means `raws`) enter the
        transient filter: not a repeated frame's (see the module docstring), which keeps the
        previous value, at most `REPEAT_HOLD_FRAMES` in a row."""
        entered = np.ones(len(raws), bool)
        for i, raw in enumerate(raws):
            last = self._last_raw
            if (
                last is not None
                and raw < REPEAT_DROP * last
                and self._held < REPEAT_HOLD_FRAMES
                and self._entries >= TRANSIENT_FRAMES  # a value to keep, not a transient
            ):
                self._held += 1  # a repeated frame: nothing new in it
                entered[i] = False
                continue
            self._held, self._last_raw = 0, raw
            self._entries += 1
        return entered


@dataclass(frozen=True)
class MotionTrack:
    """The motion signal of a whole video, with what is needed to turn indices into seconds."""

    fps: float
    n_frames: int
    width: int
    height: int
    signal: np.ndarray
    """One value per frame; `signal[i]` is the change around frame i (see `align`)."""


def align(values: np.ndarray, delay: int) -> np.ndarray:
    """Values as pushed, moved back by the meter's delay so that `signal[i]` is about frame i;
    the first value (no previous frame) copies the second, the last ones repeat the final one."""
    signal = np.array(values, dtype=np.float64)
    if len(signal) > 1:
        signal[0] = signal[1]
    if delay and len(signal) > delay:
        signal = np.concatenate([signal[delay:], np.repeat(signal[-1], delay)])
    return signal


def video_fps(path: Path) -> float:
    """Frame rate from the container header (30 when the header has none)."""
    import cv2  # deferred: OpenCV is slow to import and only frame work needs it

    cap = cv2.VideoCapture(str(path))
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS)) if cap.isOpened() else 0.0
    finally:
        cap.release()
    return fps if np.isfinite(fps) and 0.0 < fps < 1000.0 else 30.0


#: Pixel formats whose first plane is 8-bit luma; "yuvj" ones (JPEG) are full range.
_LUMA_FORMATS = ("yuv420p", "yuv422p", "yuv444p", "yuv440p", "yuv411p", "yuv410p", "nv12", "nv21")
_FULL_RANGE_FORMATS = ("yuvj420p", "yuvj422p", "yuvj444p", "yuvj440p", "yuvj411p", "gray")
#: What `media` says of a file with no decodable video (the same words, wherever it is read).
NOT_A_VIDEO = "not a video OpenCV can decode"
#: PyAV's code for JPEG (full) colour range.
_JPEG_RANGE = 2


def luma_frames(path: Path) -> Iterator[tuple[int, np.ndarray, bool]]:
    """Yield `(index, luma, limited_range)` for every frame of the video at `path`, decoded
    once in order (PyAV, the frames `media.iter_frames` gives): the Y plane as it was decoded
    when the pixel format has one (see the module docstring), else the grey of the BGR frame.
    `MediaError` when the file is missing, not a video, or has no frames; a frame that fails
    to decode ends the stream, as it does for OpenCV."""
    import av  # deferred: PyAV loads only when media is read

    if not path.exists():
        raise MediaError(path, "file not found")
    if path.is_dir():
        raise MediaError(path, "is a folder, not a video")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError, UnicodeDecodeError):
        raise MediaError(path, NOT_A_VIDEO) from None
    index = -1
    with container:
        if not container.streams.video:
            raise MediaError(path, NOT_A_VIDEO)
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        frames = container.decode(stream)
        while True:
            try:
                frame = next(frames)
            except StopIteration:
                break
            except av.error.FFmpegError:
                break
            index += 1
            name = frame.format.name
            if name in _LUMA_FORMATS or name in _FULL_RANGE_FORMATS:
                plane = frame.planes[0]
                rows = np.frombuffer(plane, np.uint8).reshape(-1, plane.line_size)
                limited = name in _LUMA_FORMATS and frame.color_range != _JPEG_RANGE
                yield index, rows[: frame.height, : frame.width], limited
            else:
                yield index, frame.to_ndarray(format="bgr24"), False
    if index < 0:
        raise MediaError(path, "has no video frames")


def motion_signal(
    video: str | Path,
    *,
    window_px_at_720p: int = 50,
    compensate: bool = True,
    progress: Callable[[int], None] | None = None,
) -> MotionTrack:
    """Decode `video` once and compute its motion signal; `MediaError` if it has no frames.

    Each frame is smoothed as it is decoded, and the smoothed frames are compared
    `BATCH_FRAMES` at a time (`MotionMeter.push_batch`; why: the module docstring): the same
    values as `push` frame by frame."""
    path = Path(video)
    meter: MotionMeter | None = None
    values: list[float] = []
    smoothed: list[np.ndarray] = []
    shape = (0, 0)
    for index, frame, limited in luma_frames(path):
        if meter is None:
            shape = frame.shape[:2]
            meter = MotionMeter(shape, window_px_at_720p=window_px_at_720p, compensate=compensate)
        smoothed.append(meter.smooth(frame, limited))
        if len(smoothed) == BATCH_FRAMES:
            values += meter.push_batch(smoothed)
            smoothed = []
        if progress is not None and index % 100 == 0:
            progress(index)
    if meter is None:
        raise MediaError(path, "has no video frames")
    if smoothed:
        values += meter.push_batch(smoothed)
    signal = align(np.asarray(values, dtype=np.float64), meter.delay)
    return MotionTrack(
        fps=video_fps(path),
        n_frames=len(signal),
        width=int(shape[1]),
        height=int(shape[0]),
        signal=signal,
    )
