"""Checks a recording must pass before a session is made of it: damaged or mismatched inputs.

Why before stage 1: a video cut short, a silent microphone or depth in the wrong units all
decode "successfully", and the pipeline would go on to write a task model with no task in it
and exit 0, with no word of what was wrong. Each check here names the file and the problem in
one line; a problem that makes the task model meaningless is a `MediaError` (the command
stops before anything is written), a doubtful one is a warning the session keeps and the
command prints.

The checks only read: the video's decoded frame count (`media.probe_video`, cached per file),
its container header, the audio track once, a few depth frames through a memory map.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ites_agent import media
from ites_agent.errors import MediaError
from ites_agent.intrinsics import Intrinsics
from ites_agent.speech.vad import speech_intervals

log = logging.getLogger(__name__)

AUDIO_RATE = 16000
"""Rate the audio is checked at (the recognizers' rate; loudness does not depend on it)."""

ENDS_EARLY_FRACTION = 0.9
"""A video that decodes to less than this share of the duration its container declares (and
at least `ENDS_EARLY_MIN_S` less) was cut short: an error."""
ENDS_EARLY_MIN_S = 1.0
FRAMES_DISAGREE = 0.02
"""Decoded and declared frame counts further apart than this share (and 2 frames): a warning."""
AUDIO_SHORT_FRACTION = 0.98
"""Audio shorter than this share of the video: steps past its end have no instruction."""
SILENCE_DBFS = -50.0
"""Loudest 25 ms of the whole audio below this (dB full scale): nothing was said. Speech in
the real demonstrations peaks near -17 dBFS in its loudest windows, their room near -75."""
WINDOW_S = 0.025
DEPTH_SAMPLE_FRAMES = 8
"""Depth frames read (spread over the file) to judge its units."""
DEPTH_MM_RANGE = (100.0, 15000.0)
"""Plausible median depth of a tabletop scene in millimetres; metres or 0.1 mm fall outside."""
ASPECT_TOLERANCE = 0.01


@dataclass
class InputReport:
    """What the checks found that does not stop the encoding (one line each)."""

    warnings: list[str] = field(default_factory=list)

    def warn(self, path: Path, problem: str) -> None:
        """Keep (and log) one warning line naming `path`."""
        line = f"{path}: {problem}"
        log.warning(line)
        self.warnings.append(line)


def check_inputs(
    video: Path,
    audio: Path | None = None,
    depth: Path | None = None,
    intrinsics: Path | None = None,
) -> InputReport:
    """Check a recording's files against each other; MediaError on the first fatal problem.

    `audio` is the separate instruction track, when the video's own is not used.
    """
    report = InputReport()
    info = media.probe_video(video)
    check_video(video, info, report)
    check_audio(audio or video, info, report)
    if depth is not None:
        check_depth(depth, info, report)
    if intrinsics is not None:
        check_intrinsics(intrinsics, info, report)
    return report


def check_video(path: Path, info: media.VideoInfo, report: InputReport) -> None:
    """A video must decode to about as many frames as its container declares."""
    header = media.read_header(path)
    decoded_s = info.duration_s
    declared_s = header.duration_s
    if header.frames and header.fps:
        declared_s = header.frames / header.fps
    if declared_s and decoded_s < ENDS_EARLY_FRACTION * declared_s \
            and declared_s - decoded_s >= ENDS_EARLY_MIN_S:
        raise MediaError(path, (
            f"ends early: {info.n_frames} frames ({decoded_s:.1f} s) decode of the "
            f"{declared_s:.1f} s its container declares; the file is cut short (an unfinished "
            "copy or recording?)"))
    if header.frames:
        gap = abs(info.n_frames - header.frames)
        if gap > max(2, FRAMES_DISAGREE * header.frames):
            report.warn(path, (
                f"{info.n_frames} frames decode but the container declares {header.frames} "
                f"at {header.fps:g} fps; times follow the decoded frames"))


def check_audio(path: Path, info: media.VideoInfo, report: InputReport) -> None:
    """The instruction audio must hold speech, and should last as long as the video.

    Two tests for "nothing was said": the level (a muted or unplugged microphone gives digital
    silence) and, when there is sound, the voice-activity model (a hissing input, a fan, a room
    with nobody speaking); either way no step would have an instruction, and the task model
    would come out empty.
    """
    samples = media.read_audio(path, AUDIO_RATE)
    if samples.size == 0:
        raise MediaError(path, "audio track holds no sound (0 samples decode)")
    seconds = len(samples) / AUDIO_RATE
    loudest = loudest_window_dbfs(samples, AUDIO_RATE)
    if loudest < SILENCE_DBFS:
        raise MediaError(path, (
            f"audio is silent all through (loudest {loudest:.0f} dBFS over {seconds:.1f} s): "
            "no instruction can be heard; check the microphone or give --audio WAV"))
    if not has_speech(samples, AUDIO_RATE):
        raise MediaError(path, (
            f"no speech in the audio ({seconds:.1f} s of sound up to {loudest:.0f} dBFS, but no "
            "voice): no instruction can be heard; check the microphone or give --audio WAV"))
    if seconds < AUDIO_SHORT_FRACTION * info.duration_s:
        report.warn(path, (
            f"audio is {seconds:.1f} s, shorter than the video ({info.duration_s:.1f} s); "
            "segments past its end have no instruction"))


SPEECH_LOOK_S = 10.0
"""`has_speech` looks this far into the audio first; most instructions start well before."""


def has_speech(samples: np.ndarray, rate: int) -> bool:
    """Whether the voice-activity model finds any speech in `samples`.

    Why not `speech_intervals` of the whole recording: the check only needs one interval, and
    the segmentation runs the model over the whole recording anyway (a second full pass cost
    about 1 s of CPU per 30 s before the video was even segmented). The model and its rule
    decide causally (a stateful model run frame by frame from the start; an interval closes
    after enough silence), so an interval closed within the first `SPEECH_LOOK_S` seconds is
    one in the whole recording; without such an interval the whole recording is heard.
    """
    head = samples[:int(SPEECH_LOOK_S * rate)]
    if len(head) < len(samples):
        head_s = len(head) / rate
        if any(end < head_s for _, end in speech_intervals(head, rate)):
            return True
    return bool(speech_intervals(samples, rate))


def loudest_window_dbfs(samples: np.ndarray, rate: int) -> float:
    """The RMS level of the loudest 25 ms window, in dB full scale (-inf dB as -200)."""
    n = max(1, int(WINDOW_S * rate))
    usable = len(samples) // n * n
    windows = samples[:usable].reshape(-1, n) if usable else samples.reshape(1, -1)
    rms = float(np.sqrt((windows.astype(np.float64) ** 2).mean(axis=1)).max())
    return 20.0 * np.log10(rms) if rms > 1e-10 else -200.0


def open_depth(path: Path, n_frames: int | None = None) -> np.ndarray:
    """A depth file memory-mapped (frames x height x width); MediaError when it is not one,
    or when it does not hold `n_frames` frames (one per video frame), when given."""
    try:
        depth = np.load(path, mmap_mode="r", allow_pickle=False)
    except FileNotFoundError:
        raise MediaError(path, "depth file not found") from None
    except (ValueError, OSError) as exc:
        raise MediaError(path, f"not a numpy depth array ({exc})") from None
    if not isinstance(depth, np.ndarray) or depth.ndim != 3:
        shape = getattr(depth, "shape", None)
        raise MediaError(path, f"depth must be frames x height x width, got shape {shape}")
    if n_frames is not None and depth.shape[0] != n_frames:
        raise MediaError(path, f"{depth.shape[0]} depth frames, but the video has {n_frames}")
    return depth


def check_depth(path: Path, info: media.VideoInfo, report: InputReport) -> None:
    """One depth frame per video frame, in millimetres, at the video's aspect ratio."""
    depth = open_depth(path, info.n_frames)
    if not np.issubdtype(depth.dtype, np.number):
        raise MediaError(path, f"depth must be numbers, got {depth.dtype}")
    picks = np.unique(np.linspace(0, depth.shape[0] - 1, DEPTH_SAMPLE_FRAMES).astype(int))
    sample = np.asarray(depth[picks], dtype=np.float64)
    if (sample < 0).any():
        raise MediaError(path, f"negative depths (down to {sample.min():g}); depth must be "
                               "millimetres from the camera")
    valid = sample[sample > 0]
    if valid.size == 0:
        report.warn(path, "depth is all zeros in the frames looked at: no depth was measured")
    else:
        median = float(np.median(valid))
        if not DEPTH_MM_RANGE[0] <= median <= DEPTH_MM_RANGE[1]:
            unit = (" (metres?)" if median < 20 else "")
            raise MediaError(path, (
                f"depth values around {median:g} are not millimetres{unit}; expected a "
                f"tabletop scene at {DEPTH_MM_RANGE[0]:g}-{DEPTH_MM_RANGE[1]:g} mm"))
    h, w = depth.shape[1:]
    if not _same_aspect((w, h), (info.width, info.height)):
        report.warn(path, (
            f"depth frames are {w}x{h}, the video {info.width}x{info.height}: not the same "
            "aspect, so depth is not aligned with the colour video"))


def check_intrinsics(path: Path, info: media.VideoInfo, report: InputReport) -> None:
    """The intrinsics must describe a camera of the video's shape, with the centre inside."""
    intr = Intrinsics.from_file(path)
    if intr.width <= 0 or intr.height <= 0 or intr.fx <= 0 or intr.fy <= 0:
        raise MediaError(path, f"intrinsics need positive width, height, fx, fy (got "
                               f"{intr.width}x{intr.height}, fx={intr.fx:g}, fy={intr.fy:g})")
    if not _same_aspect((intr.width, intr.height), (info.width, info.height)):
        raise MediaError(path, (
            f"intrinsics are for {intr.width}x{intr.height} but the video is "
            f"{info.width}x{info.height} (another shape): they belong to another camera or mode"))
    if not (0 <= intr.cx <= intr.width and 0 <= intr.cy <= intr.height):
        raise MediaError(path, (
            f"principal point ({intr.cx:g}, {intr.cy:g}) lies outside the "
            f"{intr.width}x{intr.height} frame"))
    if (intr.width, intr.height) != (info.width, info.height):
        report.warn(path, (
            f"intrinsics are for {intr.width}x{intr.height}, the video is "
            f"{info.width}x{info.height}; they are scaled to it"))


def _same_aspect(a: tuple[int, int], b: tuple[int, int]) -> bool:
    return abs(a[0] / a[1] - b[0] / b[1]) <= ASPECT_TOLERANCE * (b[0] / b[1])
