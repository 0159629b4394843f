"""What is plugged in: cameras (V4L2 / OpenCV indices, Azure Kinects) and microphones.

Used by `ites devices --json` and by the live sources to fail early with a `DeviceNotFound`
that says what was looked for. Every probe is quick and quiet: OpenCV and libk4a print their
complaints about absent devices to stderr from C, so those calls run with stderr silenced.
sounddevice needs the PortAudio library (Debian `libportaudio2`); without it, or without any
input device, the microphone list is empty and `portaudio_error` says why.
"""

from __future__ import annotations

import contextlib
import os
import platform
import re
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

KINECT_MIC_NAME = "Azure Kinect Microphone Array"


@dataclass(frozen=True)
class CameraInfo:
    """A camera found: `spec` is what `--source` takes to open it."""

    kind: str
    """`webcam` or `kinect`."""
    spec: str
    name: str
    index: int
    path: str | None = None
    width: int | None = None
    height: int | None = None
    fps: float | None = None


@dataclass(frozen=True)
class MicrophoneInfo:
    """An audio input device as sounddevice numbers it."""

    index: int
    name: str
    channels: int
    default_sample_rate: float
    hostapi: str
    is_default: bool = False


@contextlib.contextmanager
def quiet_stderr():
    """Silence C libraries' output for the duration: file descriptor 2, and 1 as well (libk4a
    logs its errors to stdout, which would spoil `--json` output)."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = (os.dup(1), os.dup(2))
    except (OSError, ValueError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])
        os.close(devnull)


def quiet_k4a_log() -> None:
    """Ask libk4a not to log to stdout (read when the library loads; a user's setting wins)."""
    os.environ.setdefault("K4A_ENABLE_LOG_TO_STDOUT", "0")
    os.environ.setdefault("K4A_LOG_LEVEL", "c")


# ------------------------------------------------------------------------------- cameras


def video_device_paths() -> list[Path]:
    """`/dev/video*` nodes in numeric order (Linux); empty elsewhere."""
    dev = Path("/dev")
    if platform.system() != "Linux" or not dev.is_dir():
        return []
    found = [p for p in dev.glob("video*") if re.fullmatch(r"video\d+", p.name)]
    return sorted(found, key=lambda p: int(p.name[5:]))


def opencv_backend() -> int:
    """The capture backend of this platform (V4L2, AVFoundation, DirectShow; else any)."""
    import cv2  # deferred: OpenCV costs ~0.3 s to import, only when a camera is opened

    system = platform.system()
    if system == "Linux":
        return cv2.CAP_V4L2
    if system == "Darwin":
        return cv2.CAP_AVFOUNDATION
    if system == "Windows":
        return cv2.CAP_DSHOW
    return cv2.CAP_ANY


def probe_webcam(index: int, read_frame: bool = True) -> CameraInfo | None:
    """Open camera `index` with OpenCV; its size and rate if it opens (and gives a frame)."""
    import cv2  # deferred: OpenCV costs ~0.3 s to import, only when a camera is probed

    path = f"/dev/video{index}" if platform.system() == "Linux" else None
    if path is not None and not Path(path).exists():
        return None
    with quiet_stderr():
        cap = cv2.VideoCapture(index, opencv_backend())
        try:
            if not cap.isOpened():
                return None
            if read_frame:
                ok, frame = cap.read()
                if not ok or frame is None:
                    return None
            width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) or None
            height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) or None
            fps = float(cap.get(cv2.CAP_PROP_FPS)) or None
            backend = cap.getBackendName() if hasattr(cap, "getBackendName") else "opencv"
        finally:
            cap.release()
    name = _v4l2_name(index) or f"camera {index} ({backend})"
    return CameraInfo(
        kind="webcam", spec=f"webcam:{index}", name=name, index=index, path=path,
        width=width, height=height, fps=fps,
    )


def _v4l2_name(index: int) -> str | None:
    try:
        return Path(f"/sys/class/video4linux/video{index}/name").read_text().strip() or None
    except OSError:
        return None


def list_webcams(max_index: int = 4) -> list[CameraInfo]:
    """Cameras OpenCV can read: every /dev/video* on Linux, indices 0..max_index-1 elsewhere.

    A V4L2 node that delivers no frame (a metadata node of a UVC camera) is left out.
    """
    if platform.system() == "Linux":
        indices = [int(p.name[5:]) for p in video_device_paths()]
    else:
        indices = list(range(max_index))
    cameras = []
    for index in indices:
        info = probe_webcam(index)
        if info is not None:
            cameras.append(info)
    return cameras


def kinect_count() -> int:
    """Azure Kinects connected (pyk4a's `connected_device_count`); 0 if pyk4a cannot load."""
    quiet_k4a_log()
    try:
        with quiet_stderr():
            from pyk4a import connected_device_count  # deferred: optional, loads libk4a

            return int(connected_device_count())
    except Exception:  # pyk4a missing, libk4a not loadable, numpy 2: no Kinect usable here
        return 0


def kinect_import_error() -> str | None:
    """Why pyk4a cannot be imported, or None when it can."""
    quiet_k4a_log()
    try:
        with quiet_stderr():
            import pyk4a  # noqa: F401  # deferred: optional; the import is the check
    except Exception as exc:
        return f"{exc.__class__.__name__}: {exc}"
    return None


def list_kinects() -> list[CameraInfo]:
    """One entry per connected Azure Kinect (colour 1280x720 at 30 Hz as ites opens it)."""
    return [
        CameraInfo(
            kind="kinect", spec="kinect" if i == 0 else f"kinect:{i}", name="Azure Kinect",
            index=i, width=1280, height=720, fps=30.0,
        )
        for i in range(kinect_count())
    ]


def list_cameras() -> list[CameraInfo]:
    """Every camera found (Kinects first)."""
    return list_kinects() + list_webcams()


# --------------------------------------------------------------------------- microphones


def portaudio_error() -> str | None:
    """Why sounddevice cannot work here, or None."""
    try:
        import sounddevice  # noqa: F401  # deferred: the import is the check (PortAudio)
    except OSError as exc:  # the PortAudio shared library is missing
        return f"PortAudio not found ({exc}); install Debian libportaudio2"
    except ImportError as exc:
        return f"sounddevice is not installed ({exc})"
    return None


def list_microphones() -> list[MicrophoneInfo]:
    """Audio input devices (those with input channels); empty without PortAudio or devices."""
    if portaudio_error() is not None:
        return []
    import sounddevice as sd  # deferred: loads PortAudio, only when microphones are listed

    try:
        with quiet_stderr():
            devices = sd.query_devices()
            hostapis = sd.query_hostapis()
    except Exception:  # PortAudio failed to initialise (no sound system at all)
        return []
    try:
        default_in = sd.default.device[0]
    except Exception:
        default_in = -1
    mics = []
    for index, dev in enumerate(devices):
        if int(dev.get("max_input_channels", 0)) <= 0:
            continue
        api = hostapis[dev["hostapi"]]["name"] if dev.get("hostapi", -1) < len(hostapis) else ""
        mics.append(
            MicrophoneInfo(
                index=index, name=str(dev["name"]), channels=int(dev["max_input_channels"]),
                default_sample_rate=float(dev.get("default_samplerate", 0.0)), hostapi=api,
                is_default=index == default_in,
            )
        )
    return mics


def find_microphone(spec: str | int | None, prefer: str | None = None) -> MicrophoneInfo | None:
    """The input device `spec` names (an index or part of a name), else one whose name holds
    `prefer`, else the default input, else the first. None when there is none."""
    mics = list_microphones()
    if not mics:
        return None
    if spec is not None and str(spec).strip() != "":
        text = str(spec).strip()
        if text.isdigit():
            return next((m for m in mics if m.index == int(text)), None)
        return next((m for m in mics if text.lower() in m.name.lower()), None)
    if prefer:
        match = next((m for m in mics if prefer.lower() in m.name.lower()), None)
        if match is not None:
            return match
    return next((m for m in mics if m.is_default), mics[0])


def devices_report() -> dict:
    """What `ites devices --json` prints."""
    report: dict = {
        "cameras": [asdict(c) for c in list_cameras()],
        "microphones": [asdict(m) for m in list_microphones()],
    }
    notes = []
    pa = portaudio_error()
    if pa:
        notes.append(pa)
    k4a = kinect_import_error()
    if k4a:
        notes.append(f"pyk4a cannot load: {k4a}")
    if notes:
        report["notes"] = notes
    return report
