"""The pipeline's inputs: checking a demonstration's files and opening its session.

Inputs are checked before anything is written, so a bad file costs nothing and its error
names the file and what is wrong.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ites_agent import media
from ites_agent.config import Settings
from ites_agent.errors import ItesError, MediaError
from ites_agent.intrinsics import Intrinsics
from ites_agent.language.tasks import TaskRecognizer, recognizer_for
from ites_agent.media_checks import check_inputs, open_depth
from ites_agent.perception.hands import PooledHands, default_hand_detector
from ites_agent.session import Inputs, Session

#: progress(stage, done, total): called as long steps advance.
Progress = Callable[[str, int, int], None]

#: The rate of the instruction clips the pipeline writes and its recognizers hear.
AUDIO_RATE = 16000


def no_progress(stage: str, done: int, total: int) -> None:
    """A `Progress` that reports nothing."""
    return None


def load_intrinsics(path: Path | None, settings: Settings) -> Intrinsics:
    """Intrinsics from a JSON file (`fx, fy, cx, cy, width, height`, as `ites record` writes
    it), else the settings'."""
    return Intrinsics.from_camera(settings.camera) if path is None else Intrinsics.from_file(path)


def session_intrinsics(session: Session, settings: Settings) -> Intrinsics:
    """The intrinsics of the session's camera: its intrinsics file, else the settings'."""
    path = session.state.inputs.intrinsics
    return load_intrinsics(Path(path) if path else None, settings)


def load_depth(path: Path, n_frames: int) -> np.ndarray:
    """Depth frames (frames x H x W, millimetres), memory-mapped; the count must match the video."""
    return open_depth(path, n_frames)


def default_session_dir(video: Path, settings: Settings) -> Path:
    """A new folder under the sessions directory, named after the video and the time."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return settings.paths.sessions_dir / f"{video.stem}-{stamp}"


def open_or_create_session(
    video: Path | None = None,
    audio: Path | None = None,
    depth: Path | None = None,
    intrinsics: Path | None = None,
    session_dir: Path | None = None,
    resume: Path | None = None,
    *,
    settings: Settings,
) -> Session:
    """Check the inputs and create a session for them, or reopen `resume`.

    Inputs are checked before anything is written, so a bad file costs nothing: the video must
    decode, its audio (or `audio`) must exist, depth must have one frame per video frame, and
    `media_checks` finds what decodes but is damaged or mismatched (a video cut short, silent
    audio, depth in metres...). The session is locked: a second process is refused.
    """
    if resume is not None:
        return Session.open(resume, lock=True)
    if video is None:
        raise ItesError("no video given (ites encode VIDEO, or --resume SESSION_DIR)")
    video = Path(video).resolve()
    media.read_audio_ahead(Path(audio) if audio is not None else video, AUDIO_RATE)
    info = media.probe_video(video)
    if audio is not None:
        audio = Path(audio).resolve()
        if not audio.exists():
            raise MediaError(audio, "file not found")
        if not media.has_audio(audio):
            raise MediaError(audio, "has no audio")
    elif not media.has_audio(video):
        raise MediaError(video, "has no audio track; give the instructions' audio with --audio WAV")
    depth = Path(depth).resolve() if depth is not None else None
    intrinsics = Path(intrinsics).resolve() if intrinsics is not None else None
    report = check_inputs(video, audio, depth, intrinsics)
    root = Path(session_dir) if session_dir else default_session_dir(video, settings)
    inputs = Inputs(
        video=str(video),
        audio=str(audio) if audio else None,
        depth=str(depth) if depth else None,
        intrinsics=str(intrinsics) if intrinsics else None,
    )
    session = Session.create(root, inputs, lock=True)
    session.state.warnings.extend(report.warnings)
    session.state.fps = info.fps
    session.state.n_frames = info.n_frames
    session.state.frame_size = (info.width, info.height)
    session.save()
    return session


def audio_source(session: Session) -> Path:
    """The file the session's instructions are heard from: its audio file, else the video."""
    inputs = session.state.inputs
    return Path(inputs.audio or inputs.video)


def session_motion(session: Session) -> np.ndarray | None:
    """The recording's motion signal kept at segmentation, one value per frame, when it is the
    compensated one (`method="ites"`, percent of brightness) and covers every frame; else None.

    Stage 2 and the prefetch give it to the daemons, which skip the hand detector on path
    frames where the picture is still (`daemons.still_path_frames`)."""
    signal = session.state.extra.get("segmentation", {}).get("signal")
    if session.state.segmentation_method != "ites" or not signal:
        return None
    if session.state.n_frames and len(signal) != session.state.n_frames:
        return None
    return np.asarray(signal, dtype=float)


def hand_detector(settings: Settings) -> PooledHands:
    """The hand detector the command's settings configure (perception's model and confidence,
    the camera's mirroring); every stage asks here, so all use the same graphs."""
    return default_hand_detector(settings.perception, settings.camera.mirrored)


def task_recognizer(settings: Settings) -> TaskRecognizer:
    """The task recognizer the settings ask for (model file, abstention threshold, encoder
    cache), its model loaded once per process."""
    return recognizer_for(settings)
