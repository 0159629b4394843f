"""Write what a source shows into a session folder as it arrives, so a crash loses at most a second.

Layout (inside `<session>/recording/`)::

    color.mkv         colour video (H.264, constant frame rate; frame i is at i / fps)
    audio.wav         mono 16-bit PCM at the microphone's rate (48 kHz), sample 0 at frame 0
    depth.npy         (n, height, width) uint16 millimetres aligned to colour (when there is depth)
    intrinsics.json   the colour camera (`Intrinsics.to_json`)
    frames.csv        per written frame: index, source_index, t_s, host_s, repeated
    recording.json    fps, size, counts, drops, codec; rewritten at the end

Why these formats: Matroska is written packet by packet and stays readable when the writer
dies (no index is needed at the end, unlike MP4), and OpenCV and PyAV read it; `wave` patches
the RIFF sizes on every write, so the WAV is valid at any moment; `depth.npy` is a plain .npy
whose header (of fixed length) is rewritten with the frame count at every flush, so it loads
with `np.load` after a crash (bytes after the last flush are ignored). Every file is flushed at
least every `capture.flush_interval_s`.

Why a writer thread and a bounded queue: encoding 1280x720 costs about 15 ms a frame, which the
capture loop cannot afford on a 2-core machine; the encoder releases the GIL, so it runs beside
the live loop. When the writer falls more than `capture.recorder_queue_s` behind, the oldest
queued frame is dropped and counted (`dropped`) instead of stalling the camera. A gap in the
frame slots (a camera or the queue lost frames) is filled by repeating the previous frame
(`repeated`), which keeps the video on a constant rate and aligned with the audio; audio is
placed by its time stamp, with silence padded into gaps and overlaps trimmed.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import threading
import time
import wave
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from ites_agent.capture.base import AudioChunk, FramePacket, Intrinsics, Packet, PacketBuffer
from ites_agent.config import CaptureSettings, Settings
from ites_agent.errors import MediaError
from ites_agent.media import probe_video
from ites_agent.private_files import FILE_MODE, ensure_dir
from ites_agent.session import Inputs, atomic_write_text

log = logging.getLogger(__name__)


def _private_open(path: Path, mode: str, **kwargs):
    """`open(path, mode)` of a new file readable by its owner only (600), whatever the umask."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, FILE_MODE)
    return os.fdopen(fd, mode, **kwargs)

RECORDING_DIR = "recording"
VIDEO_FILE = "color.mkv"
AUDIO_FILE = "audio.wav"
DEPTH_FILE = "depth.npy"
INTRINSICS_FILE = "intrinsics.json"
FRAMES_FILE = "frames.csv"
META_FILE = "recording.json"
WAV_RATE = 48000
"""The WAV's rate when the source names none (a microphone's usual rate)."""


# --------------------------------------------------------------------------- depth .npy


class NpyAppender:
    """A growing .npy file of frames: raw frames appended, the header rewritten on `flush()`.

    The header has a fixed length (`HEADER_BYTES`), so rewriting it never moves the data.
    """

    HEADER_BYTES = 128

    def __init__(self, path: Path, frame_shape: tuple[int, ...], dtype=np.uint16) -> None:
        self.path = Path(path)
        self.frame_shape = tuple(int(x) for x in frame_shape)
        self.dtype = np.dtype(dtype)
        self.count = 0
        self._file = _private_open(self.path, "wb")
        self._write_header()

    def _header(self) -> bytes:
        shape = (self.count, *self.frame_shape)
        text = "{'descr': %r, 'fortran_order': False, 'shape': %r, }" % (self.dtype.str, shape)
        body_len = self.HEADER_BYTES - 10
        text = text.ljust(body_len - 1) + "\n"
        if len(text) != body_len:
            raise ValueError(f"depth shape {shape} does not fit the fixed .npy header")
        return b"\x93NUMPY\x01\x00" + body_len.to_bytes(2, "little") + text.encode("latin1")

    def _write_header(self) -> None:
        self._file.seek(0)
        self._file.write(self._header())
        self._file.seek(0, io.SEEK_END)

    def append(self, frame: np.ndarray) -> None:
        frame = np.ascontiguousarray(frame, dtype=self.dtype)
        if frame.shape != self.frame_shape:
            raise ValueError(f"depth frame {frame.shape}, expected {self.frame_shape}")
        self._file.write(frame.tobytes())
        self.count += 1

    def flush(self) -> None:
        self._write_header()
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()


# ----------------------------------------------------------------------------- results


@dataclass
class RecorderStats:
    """What happened while recording (the benchmark's figures come from here)."""

    frames_received: int = 0
    frames_written: int = 0
    dropped: int = 0
    """Frames the writer's queue dropped because it fell behind."""
    repeated: int = 0
    """Frames written again to fill gaps in the slots (lost by the source or the queue)."""
    out_of_order: int = 0
    audio_samples: int = 0
    audio_padded_s: float = 0.0
    """Silence inserted where the audio had a gap."""
    audio_trimmed_s: float = 0.0
    """Audio dropped where chunks overlapped."""
    audio_offset_max_s: float = 0.0
    """Largest difference between a chunk's time stamp and its position in the WAV."""
    max_queue: int = 0
    write_ms_mean: float = 0.0
    write_ms_max: float = 0.0
    flushes: int = 0


@dataclass
class Recording:
    """A finished (or crashed and reopened) recording in `folder`."""

    folder: Path
    fps: float
    frame_size: tuple[int, int]
    n_frames: int
    video: Path
    audio: Path | None
    depth: Path | None
    intrinsics: Path
    frames_csv: Path
    sample_rate: int = WAV_RATE
    first_source_index: int = 0
    first_t: float = 0.0
    stats: RecorderStats = field(default_factory=RecorderStats)

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps if self.fps else 0.0

    def inputs(self):
        """The session's `Inputs` pointing at these files (absolute paths)."""
        return Inputs(
            video=str(self.video.resolve()),
            audio=str(self.audio.resolve()) if self.audio else None,
            depth=str(self.depth.resolve()) if self.depth else None,
            intrinsics=str(self.intrinsics.resolve()),
        )


# ---------------------------------------------------------------------------- recorder


class Recorder:
    """Writes packets into `folder` from a writer thread; `write()` never blocks the caller.

    Use `Recorder.for_source(folder, source)` after the source is open, `write(packet)` for
    every packet, and `close()` (or a `with` block) to finish.
    """

    def __init__(
        self,
        folder: str | Path,
        *,
        fps: float,
        frame_size: tuple[int, int],
        intrinsics: Intrinsics,
        has_audio: bool = True,
        has_depth: bool = False,
        source_name: str = "",
        lossless: bool = False,
        sample_rate: int = WAV_RATE,
        settings: Settings | None = None,
    ) -> None:
        """`settings`: the command's (None: the built-in capture settings)."""
        self._capture = settings.capture if settings is not None else CaptureSettings()
        cap = self._capture
        self.folder = Path(folder)
        self.fps = float(fps)
        self.frame_size = (int(frame_size[0]), int(frame_size[1]))
        self.intrinsics = intrinsics
        self.has_audio = has_audio
        self.has_depth = has_depth
        self.source_name = source_name
        self.lossless = lossless
        """Wait for the writer instead of dropping (sources that are not live: files)."""
        self.sample_rate = int(sample_rate)
        """The WAV's rate: the microphone's own, so a recording is never resampled here (the
        one resampler is the speech layer's, `speech.audio`, used when it is heard)."""
        self.codec = cap.recorder_codec
        self.flush_interval_s = float(cap.flush_interval_s)
        self.stats = RecorderStats()
        self._queue = PacketBuffer(max(2, int(round(cap.recorder_queue_s * self.fps))))
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._started = False
        self._closed = False
        self._recording: Recording | None = None
        # writer state (writer thread only)
        self._first_index: int | None = None
        self._first_t = 0.0
        self._next_index = 0
        self._last_frame: np.ndarray | None = None
        self._last_depth: np.ndarray | None = None
        self._early_audio: list[AudioChunk] = []
        self._write_ms_total = 0.0

    @classmethod
    def for_source(cls, folder: str | Path, source, settings=None) -> Recorder:
        """A recorder shaped like an open `source` (size, rate, audio, depth, intrinsics)."""
        return cls(
            folder, fps=source.fps, frame_size=source.frame_size, intrinsics=source.intrinsics,
            has_audio=source.has_audio, has_depth=source.has_depth, source_name=source.name,
            lossless=not source.live or getattr(source, "lossless", False),
            sample_rate=source.sample_rate if source.has_audio else WAV_RATE, settings=settings,
        )

    @property
    def video_path(self) -> Path:
        return self.folder / VIDEO_FILE

    # -- caller side ----------------------------------------------------------------------

    def start(self) -> Recorder:
        """Create the files and start the writer thread."""
        if self._started:
            return self
        ensure_dir(self.folder)  # private (700) from the start: a recording shows a person
        if (self.folder / VIDEO_FILE).exists():
            raise MediaError(self.folder, "already holds a recording (color.mkv); use another folder")
        self._open_files()
        self._write_meta(final=False)
        self._started = True
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()
        return self

    def write(self, packet: Packet) -> None:
        """Queue a packet: returns at once (the oldest frame is dropped if the writer is behind),
        or, when `lossless`, waits for room."""
        if not self._started:
            self.start()
        if self._error is not None:
            raise self._error
        self._queue.put(packet, block=self.lossless)
        self.stats.max_queue = max(self.stats.max_queue, len(self._queue))

    def close(self) -> Recording:
        """Write what is queued, close every file, and describe the recording."""
        if self._recording is not None:
            return self._recording
        if not self._started:
            self.start()
        self._queue.close()
        if self._thread is not None:
            self._thread.join()
        self.stats.dropped = self._queue.dropped
        if self._error is None:
            self._pad_audio_to_video()
        self._close_files()
        self._write_meta(final=True)
        self._closed = True
        if self._error is not None:
            raise self._error
        self._recording = self._describe()
        return self._recording

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- files ----------------------------------------------------------------------------

    def _open_files(self) -> None:
        import av  # deferred: PyAV costs ~0.15 s to import, only when a recording is written

        cap = self._capture
        width, height = self.frame_size
        rate = Fraction(self.fps).limit_denominator(1001)
        _private_open(self.video_path, "wb").close()  # PyAV writes into it, keeping its 600
        try:
            # Matroska keeps a cluster in memory until it is full: close one every half second
            # (and write each packet through at once) so a crash loses at most that much.
            self._container = av.open(
                str(self.video_path), "w", format="matroska",
                options={"flush_packets": "1", "cluster_time_limit": "500",
                         "cluster_size_limit": str(4 << 20)},
            )
            stream = self._container.add_stream(self.codec, rate=rate)
        except Exception as exc:  # av raises its own error types (codec not found, I/O)
            raise MediaError(self.video_path, f"cannot be written with {self.codec} ({exc})") from None
        stream.width, stream.height = width + width % 2, height + height % 2
        stream.pix_fmt = "yuvj420p" if self.codec == "mjpeg" else "yuv420p"
        if self.codec == "libx264":
            stream.options = {
                "preset": cap.recorder_preset, "crf": str(cap.recorder_crf), "tune": "zerolatency",
            }
        elif self.codec in ("mpeg4", "mjpeg"):
            stream.codec_context.qscale = 2
            stream.codec_context.flags |= "QSCALE"
        stream.time_base = Fraction(1, 1) / rate
        self._stream = stream

        self._wav_file = None
        self._wav = None
        if self.has_audio:
            self._wav_file = _private_open(self.folder / AUDIO_FILE, "wb")
            self._wav = wave.open(self._wav_file, "wb")
            self._wav.setnchannels(1)
            self._wav.setsampwidth(2)
            self._wav.setframerate(self.sample_rate)
        self._depth = (
            NpyAppender(self.folder / DEPTH_FILE, (height, width)) if self.has_depth else None
        )
        atomic_write_text(
            self.folder / INTRINSICS_FILE, json.dumps(self.intrinsics.to_json(), indent=2) + "\n"
        )
        self._csv_file = _private_open(self.folder / FRAMES_FILE, "w", newline="",
                                       encoding="utf-8")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(["index", "source_index", "t_s", "host_s", "repeated"])
        self._last_flush = time.monotonic()

    def _close_files(self) -> None:
        try:
            for packet in self._stream.encode():
                self._container.mux(packet)
        except Exception as exc:  # flushing the encoder failed; keep what was written
            log.warning("recorder: %s: encoder flush failed (%s)", self.video_path, exc)
        self._container.close()
        if self._wav is not None:
            self._wav.close()
            self._wav_file.close()
        if self._depth is not None:
            self._depth.close()
        self._csv_file.flush()
        self._csv_file.close()

    def _flush(self) -> None:
        if self._wav_file is not None:
            self._wav_file.flush()
        if self._depth is not None:
            self._depth.flush()
        self._csv_file.flush()
        self.stats.flushes += 1
        self._last_flush = time.monotonic()

    def _write_meta(self, final: bool) -> None:
        meta = {
            "fps": self.fps,
            "frame_size": list(self.frame_size),
            "n_frames": self._next_index,
            "sample_rate": self.sample_rate if self.has_audio else None,
            "has_audio": self.has_audio,
            "has_depth": self.has_depth,
            "codec": self.codec,
            "source": self.source_name,
            "first_source_index": self._first_index,
            "first_t": self._first_t,
            "complete": final,
            "stats": asdict(self.stats),
        }
        atomic_write_text(self.folder / META_FILE, json.dumps(meta, indent=2) + "\n")

    def _describe(self) -> Recording:
        return Recording(
            folder=self.folder, fps=self.fps, frame_size=self.frame_size,
            n_frames=self._next_index, video=self.video_path,
            audio=self.folder / AUDIO_FILE if self.has_audio else None,
            depth=self.folder / DEPTH_FILE if self.has_depth else None,
            intrinsics=self.folder / INTRINSICS_FILE, frames_csv=self.folder / FRAMES_FILE,
            first_source_index=self._first_index or 0, first_t=self._first_t, stats=self.stats,
            sample_rate=self.sample_rate,
        )

    # -- writer thread --------------------------------------------------------------------

    def _run(self) -> None:
        try:
            while True:
                packet = self._queue.get(timeout=self.flush_interval_s)
                if packet is None:
                    if self._queue.closed and len(self._queue) == 0:
                        break
                elif isinstance(packet, FramePacket):
                    self._write_frame(packet)
                else:
                    self._write_audio(packet)
                if time.monotonic() - self._last_flush >= self.flush_interval_s:
                    self._flush()
        except BaseException as exc:  # reported by write()/close() in the caller's thread
            self._error = exc
            log.error("recorder: %s: %s", self.folder, exc)
            while self._queue.get(timeout=0) is not None:
                pass

    def _write_frame(self, packet: FramePacket) -> None:
        started = time.perf_counter()
        self.stats.frames_received += 1
        if self._first_index is None:
            self._first_index = packet.index
            self._first_t = packet.t
            early, self._early_audio = self._early_audio, []
            for chunk in early:
                self._write_audio(chunk)
        slot = packet.index - self._first_index
        if slot < self._next_index:
            self.stats.out_of_order += 1
            return
        while self._next_index < slot and self._last_frame is not None:
            self._encode(self._last_frame, self._last_depth, packet.index, packet.t,
                         packet.host_t, repeated=True)
        frame = packet.color_bgr
        if (frame.shape[1], frame.shape[0]) != self.frame_size:
            import cv2  # deferred: OpenCV costs ~0.3 s to import, only for a frame to resize

            frame = cv2.resize(frame, self.frame_size, interpolation=cv2.INTER_AREA)
        depth = packet.depth_mm
        if self.has_depth and depth is None:
            depth = np.zeros((self.frame_size[1], self.frame_size[0]), np.uint16)
        self._next_index = slot
        self._encode(frame, depth, packet.index, packet.t, packet.host_t, repeated=False)
        elapsed = (time.perf_counter() - started) * 1000.0
        self._write_ms_total += elapsed
        self.stats.write_ms_max = max(self.stats.write_ms_max, elapsed)
        self.stats.write_ms_mean = self._write_ms_total / self.stats.frames_received

    def _encode(self, frame, depth, source_index, t, host_t, repeated: bool) -> None:
        import av  # deferred: PyAV, as in _open_files (already loaded there)

        width, height = self._stream.width, self._stream.height
        if frame.shape[1] != width or frame.shape[0] != height:
            frame = np.pad(frame, ((0, height - frame.shape[0]), (0, width - frame.shape[1]), (0, 0)),
                           mode="edge")
        video_frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="bgr24")
        video_frame.pts = self._next_index
        for out in self._stream.encode(video_frame):
            self._container.mux(out)
        if self._depth is not None and depth is not None:
            self._depth.append(depth)
        self._csv.writerow([
            self._next_index, source_index, f"{t:.6f}", f"{host_t:.6f}", int(repeated),
        ])
        self._last_frame, self._last_depth = frame, depth
        self._next_index += 1
        self.stats.frames_written += 1
        if repeated:
            self.stats.repeated += 1

    def _write_audio(self, chunk: AudioChunk) -> None:
        if self._wav is None:
            return
        if self._first_index is None:
            self._early_audio.append(chunk)
            return
        samples = np.asarray(chunk.samples, dtype=np.float32)
        rate = self.sample_rate
        if int(chunk.sample_rate) != rate:
            raise MediaError(self.folder / AUDIO_FILE, f"an audio chunk at {chunk.sample_rate} Hz "
                             f"in a recording at {rate} Hz (one microphone has one rate)")
        position = int(round((chunk.t - self._first_t) * rate))
        written = self.stats.audio_samples
        offset = position - written
        self.stats.audio_offset_max_s = max(self.stats.audio_offset_max_s, abs(offset) / rate)
        tolerance = int(0.002 * rate)
        if offset > tolerance:
            self._append_pcm(np.zeros(offset, np.float32))
            self.stats.audio_padded_s += offset / rate
        elif offset < -tolerance:
            cut = min(-offset, len(samples))
            samples = samples[cut:]
            self.stats.audio_trimmed_s += cut / rate
        if len(samples):
            self._append_pcm(samples)

    def _pad_audio_to_video(self) -> None:
        """End the WAV with the video: silence after a microphone (or a file's track) that
        stopped before the last frame, so both files last as long."""
        if self._wav is None or self._first_index is None:
            return
        rate = self.sample_rate
        missing = int(round(self._next_index / self.fps * rate)) - self.stats.audio_samples
        if missing > 0:
            self._append_pcm(np.zeros(missing, np.float32))
            self.stats.audio_padded_s += missing / rate

    def _append_pcm(self, samples: np.ndarray) -> None:
        pcm = (np.clip(samples, -1.0, 1.0) * 32767.0).astype("<i2")
        self._wav.writeframes(pcm.tobytes())
        self.stats.audio_samples += len(pcm)


# --------------------------------------------------------------------------- reopening


@dataclass(frozen=True)
class RecordingFiles:
    """The files of a recording folder (those present)."""

    folder: Path
    video: Path
    audio: Path | None
    depth: Path | None
    intrinsics: Path | None


def open_recording_files(folder: str | Path) -> RecordingFiles:
    """The files of a recording folder or of a session folder holding `recording/`."""
    folder = Path(folder)
    if (folder / RECORDING_DIR / VIDEO_FILE).exists():
        folder = folder / RECORDING_DIR
    video = folder / VIDEO_FILE
    if not video.is_file():
        raise MediaError(folder, f"holds no recording ({VIDEO_FILE} missing)")

    def present(name: str) -> Path | None:
        path = folder / name
        return path if path.is_file() else None

    return RecordingFiles(
        folder=folder, video=video, audio=present(AUDIO_FILE), depth=present(DEPTH_FILE),
        intrinsics=present(INTRINSICS_FILE),
    )


def open_recording(folder: str | Path) -> Recording:
    """Describe a recording folder, also one whose writer crashed (counts from the files).

    Raises `MediaError` when the folder holds no readable colour video.
    """
    files = open_recording_files(folder)
    folder, video = files.folder, files.video
    meta: dict = {}
    try:
        meta = json.loads((folder / META_FILE).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        meta = {}
    info = probe_video(video)
    fps = float(meta.get("fps") or info.fps)
    return Recording(
        folder=folder, fps=fps, frame_size=(info.width, info.height), n_frames=info.n_frames,
        video=video, audio=files.audio, depth=files.depth, intrinsics=folder / INTRINSICS_FILE,
        frames_csv=folder / FRAMES_FILE,
        first_source_index=int(meta.get("first_source_index") or 0),
        first_t=float(meta.get("first_t") or 0.0),
        sample_rate=int(meta.get("sample_rate") or WAV_RATE),
    )


def recorder_for_session(session, source, settings=None) -> Recorder:
    """A recorder writing into `<session>/recording/`, with the session's inputs pointed at it.

    The inputs are saved before the first frame, so a session whose recording crashed still
    names its files and `ites review` can open it.
    """
    folder = Path(session.root) / RECORDING_DIR
    recorder = Recorder.for_source(folder, source, settings=settings)
    session.state.inputs = Inputs(
        video=str((folder / VIDEO_FILE).resolve()),
        audio=str((folder / AUDIO_FILE).resolve()) if source.has_audio else None,
        depth=str((folder / DEPTH_FILE).resolve()) if source.has_depth else None,
        intrinsics=str((folder / INTRINSICS_FILE).resolve()),
    )
    session.state.fps = source.fps
    session.state.frame_size = tuple(source.frame_size)
    session.save()
    session.log("recording_started", source=source.name, folder=str(folder))
    return recorder


def record_source(source, folder: str | Path, seconds: float | None = None,
                  settings=None, stop: threading.Event | None = None) -> Recording:
    """Record an open `source` into `folder` until it ends, `seconds` of it have passed, `stop`
    is set, or the user interrupts (ctrl+c ends the recording cleanly: it is kept).

    For `ites record`: a demonstration recorded now and replayed later with `--source
    replay:FOLDER`, as often as wanted, instead of demonstrating again.
    """
    recorder = Recorder.for_source(folder, source, settings=settings).start()
    try:
        while stop is None or not stop.is_set():
            packet = source.read(timeout=0.1)
            if packet is None:
                if source.ended or not source.live:
                    break
                continue
            recorder.write(packet)
            if seconds is not None and isinstance(packet, FramePacket) and packet.t >= seconds:
                break
    except KeyboardInterrupt:  # the user's way to stop a recording: keep what was recorded
        pass
    return recorder.close()
