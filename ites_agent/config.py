"""Settings: which engines run, their thresholds, the camera, and where files live.

Precedence, lowest first: the defaults written here < a TOML file (`~/.config/ites/config.toml`,
or `--config FILE`, or `ITES_CONFIG`) < environment variables `ITES_<SECTION>__<FIELD>`
(e.g. `ITES_ASR__ENGINE=azure`). The defaults are the documentation: every field says what it
is for. The Azure key is a `SecretStr` read from `AZURE_SPEECH_KEY` (or the file), so it prints
as `**********` and `redact()` scrubs it from any text that goes to a log or a file.
"""

from __future__ import annotations

import logging
import os
import tomllib
from contextvars import ContextVar
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field, SecretStr, ValidationError, model_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

from ites_agent.errors import ConfigError

#: The repository (or installed source tree) root: prompts/ and models/ live beside the package.
PROJECT_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG_FILE = Path("~/.config/ites/config.toml").expanduser()

_config_file: ContextVar[Path | None] = ContextVar("ites_config_file", default=None)


class AsrSettings(BaseModel):
    """Speech to text."""

    engine: Literal["whisper", "azure", "pocketsphinx"] = "whisper"
    """Recognizer for instructions and replies (`speech.recognizers.registry.RECOGNIZERS`);
    `azure` falls back to `whisper` when it fails. An Azure key alone switches nothing."""
    language: str = "en"
    """Spoken language (ISO 639-1)."""
    whisper_model_dir: Path | None = None
    """Folder of the faster-whisper-base weights; None assembles them from the bundled packages."""
    whisper_beam_size: int = 5
    """Beam width of whisper's decoder."""
    domain_biasing: bool = True
    """Tell the recognizer the teaching vocabulary (whisper prompt, Azure phrase list)."""
    command_engine: Literal["same", "pocketsphinx"] = "pocketsphinx"
    """Recognizer for short command replies (yes/no/merge...). pocketsphinx's grammar measured
    faster and more accurate on them than whisper (benchmarks/speech.py), but it can only answer
    with a phrase of its grammar: transcribe free corrections with purpose="instruction"."""
    whisper_compute_type: str = "int8"
    """CTranslate2 compute type of whisper on the CPU (int8 is fastest at the same accuracy)."""
    whisper_threads: int = 2
    """CPU threads whisper decodes with."""
    leak_guard: bool = True
    """Drop prompted words with no audio behind them, filling in the unprompted pass's words."""
    utterance_pad_s: float = 0.3
    """The speech voice activity found is widened by this much before it is decoded."""
    microphone: str | None = None
    """Input device: an index or part of its name; None prefers an Azure Kinect array, else the
    system default."""
    end_of_turn_s: float = 0.25
    """Silence after speech that ends a live turn (the turn ends within 0.6 s of the speech)."""
    listen_timeout_s: float = 10.0
    """A live turn with no speech at all gives up after this long."""
    max_turn_s: float = 20.0
    """A live turn is cut after this much speech even if the speaker goes on."""
    echo_tail_s: float = 0.3
    """The microphone stays gated this long after the agent stops speaking (room echo)."""


class TtsSettings(BaseModel):
    """Text to speech."""

    engine: Literal["piper", "espeak", "azure", "none"] = "piper"
    """Voice the agent speaks with; `none` prints only."""
    voice: str | None = None
    """Engine-specific voice name; None takes the bundled one."""
    output_device: str | None = None
    """Output device: an index or part of its name; None is the system default."""


class AzureSettings(BaseModel):
    """Azure Speech, the paper's engine; used only when a key and a region are set."""

    key: SecretStr | None = None
    """Subscription key; read from AZURE_SPEECH_KEY. Never printed or logged."""
    region: str | None = None
    """Region such as `westus2`; read from AZURE_SPEECH_REGION."""
    timeout_s: float = 5.0
    """Give up on a request after this long and fall back to the offline engine."""

    @property
    def configured(self) -> bool:
        """Whether a key and a region are both set."""
        return bool(self.key and self.key.get_secret_value() and self.region)


class SegmentationSettings(BaseModel):
    """Finding the hand's stops in the luminance motion signal.

    The `ites` durations that tell a pause from a dip or a twitch (`still_confirm_s`,
    `move_confirm_s`, `min_move_s`, `split_gap_s`, `min_pause_s`, `long_silent_pause_s`,
    `min_silent_pause_s`) are given at the reference tempo (`reference_move_s`) and scaled by
    the demonstration's own (`perception.stops.Tempo`)."""

    method: Literal["ites", "paper"] = "ites"
    """`paper`: the published method as a baseline; `ites`: the robust default."""
    window_px_at_720p: int = 50
    """Moving-average window at 1280x720; scaled with the frame height."""
    lowpass_hz: float = 0.5
    """Cut-off of the low-pass filter applied to the motion signal."""
    use_speech: bool = True
    """Use voice activity as a second signal when the video has audio."""
    outlier_s: float = 0.1
    """ites: median filter over this long on the log signal (what overlays leave of flashes)."""
    smooth_s: float = 0.1
    """ites: moving average over this long after the median."""
    still_confirm_s: float = 0.167
    """ites: the signal must stay low this long before the hand counts as stopped."""
    move_confirm_s: float = 0.067
    """ites: the signal must stay high this long before the hand counts as moving again."""
    move_confirm_speaking_s: float = 0.3
    """ites: ...and this long while someone speaks (gestures during an instruction are no move)."""
    clear_move_margin: float = 0.3
    """ites: movement this far (log10) above the moving threshold needs no longer confirmation
    while speaking (a user may finish the sentence while already moving)."""
    warmup_s: float = 1.0
    """ites: the first second is decided at its end, once a level of stillness can be learnt."""
    history_s: float = 60.0
    """ites: the level of stillness is learnt from this much of the recent past."""
    min_spread: float = 0.05
    """ites: lower bound of the stillness spread (log10 units), for very clean video."""
    max_spread: float = 0.2
    """ites: upper bound of the stillness spread, so a restless start cannot blind the detector."""
    max_still_level: float = 0.03
    """ites: cap on the learnt stillness level (percent of brightness), for videos that start moving."""
    still_margin_sigmas: float = 2.0
    """ites: "still" below the stillness level plus this many spreads..."""
    min_still_margin: float = 0.3
    """ites: ...and at least this much (log10; 0.3 is 2x the level)."""
    move_margin_sigmas: float = 3.0
    """ites: "moving" above the stillness level plus this many spreads..."""
    min_move_margin: float = 0.3
    """ites: ...and at least this much (log10; 0.3 is 2x the level)."""
    still_fraction: float = 0.5
    """ites: the still margin is also at least this fraction of the rise from the stillness
    level to the movement level (90th percentile), so residual motion counts as still."""
    move_fraction: float = 0.2
    """ites: the moving margin is also at least this fraction of that rise."""
    min_move_s: float = 0.3
    """ites: a movement shorter than this between two still stretches does not split the pause."""
    split_gap_s: float = 1.0
    """ites: two utterances this far apart in one still stretch split it at the motion between."""
    min_pause_s: float = 0.3
    """ites: shortest still stretch that can be an instruction pause."""
    min_speech_in_pause_s: float = 0.15
    """ites: a pause with at least this much speech inside is an instruction pause."""
    long_silent_pause_s: float = 3.0
    """ites, with audio: a pause without speech is still a stop when it lasts this long."""
    min_silent_pause_s: float = 0.8
    """ites, without audio: shortest still stretch that counts as a stop."""
    reference_move_s: float = 1.0
    """ites: how long a movement between two pauses takes at the tempo the durations above are
    given for; a demonstration whose movements take twice as long has them all doubled."""
    tempo_min_moves: int = 2
    """ites: movements seen before the tempo is estimated (until then it is the reference)."""
    tempo_min: float = 0.5
    """ites: the fastest tempo assumed (durations halved at most)..."""
    tempo_max: float = 2.5
    """ites: ...and the slowest (durations at most 2.5 times the configured ones)."""


class PerceptionSettings(BaseModel):
    """Hands, pose and objects."""

    hand_model_complexity: Literal[0, 1] = 1
    """MediaPipe Hands complexity (0 lite, 1 full); both ship offline."""
    trajectory_step: int = 5
    """Analyse every n-th frame for trajectories."""
    workers: int = 2
    """Parallel daemons (bounded by the machine's cores)."""
    prefetch: bool = True
    """Look for hands and poses at the segments' frames while the speech is transcribed."""
    fit_step: int = 1
    """Analyse every n-th frame for paths that are fitted (hinge circle, slide line, wiped
    plane): the fits' errors shrink with the number of points (benchmarks/skills.py)."""
    min_hand_confidence: float = 0.5
    """MediaPipe Hands' palm-detection confidence below which a hand is not reported."""
    pose_model_complexity: Literal[1] = 1
    """MediaPipe Pose complexity; only 1 ships offline (0 and 2 try to download)."""
    positions_without_depth: Literal["body", "hand_model"] = "hand_model"
    """Hand positions without depth: `hand_model` = camera frame from MediaPipe's metric hand
    model and the intrinsics (an average-sized hand, so the distance from the camera is only
    roughly right; turned into the marker's world frame when there is one); `body` = MediaPipe
    Pose's metric world landmarks (hip centred), which need a pose and are mostly null when the
    head is out of view (benchmarks/skills.py)."""
    boundary_search_frames: int = 6
    """How far inside the segment to look for the hand when it is not found in the very first
    or last frame (the ends are stops, so nearby frames show the same pose)."""
    direction_span_m: float = 0.08
    """Approach/depart/detach/attach directions: the line fitted to this much of the hand's
    path nearest the segment's end (or start)."""
    prepre_grasp_distance_m: float = 0.10
    """The pre-pre-grasp position is where the demonstrated hand was this far from the grasp."""
    min_motion_m: float = 0.01
    """A hand that moved less than this gives no direction (it did not move)."""
    smoothing_window: int = 5
    """Savitzky-Golay window (samples) applied to trajectories after outlier rejection."""
    outlier_threshold: float = 3.5
    """Trajectory samples farther than this many robust deviations from their neighbours'
    median are rejected as outliers."""


class CameraSettings(BaseModel):
    """Colour camera intrinsics, at `width` x `height`; scaled to other frame sizes."""

    width: int = 1280
    height: int = 720
    fx: float = 599.849
    fy: float = 599.844
    cx: float = 636.460
    cy: float = 367.574
    marker_dictionary: str = "DICT_4X4_50"
    """ArUco dictionary of the world-frame marker."""
    marker_id: int = 0
    """Id of the world-frame marker."""
    marker_side_m: float = 0.10
    """Side of the marker's black square in metres."""
    mirrored: bool = False
    """The video is mirrored (a selfie view). MediaPipe's handedness assumes mirrored images, so
    for an ordinary camera facing the demonstrator its label is flipped; set True to keep it."""


class CaptureSettings(BaseModel):
    """Live sources (Kinect, webcam, files played as a camera) and the recorder."""

    webcam_index: int = 0
    """OpenCV camera index that `--source webcam` opens (`webcam:N` picks another)."""
    webcam_width: int = 1280
    """Frame width asked of the webcam (it may give another; the frames say what it gave)."""
    webcam_height: int = 720
    """Frame height asked of the webcam."""
    webcam_fps: float = 30.0
    """Frame rate asked of the webcam; frames are put on this clock (late ones fill gaps)."""
    kinect_device: int = 0
    """Azure Kinect device index (pyk4a) for `--source kinect`."""
    kinect_depth: bool = True
    """Capture depth with the Kinect (NFOV unbinned), transformed to the colour camera."""
    microphone: str | None = None
    """Input device for sounddevice: an index or part of its name; None takes the Kinect's array
    for `kinect`, else the system default. `none` captures no audio."""
    require_microphone: bool = True
    """Refuse a live source when no microphone is found (teaching is by voice)."""
    sample_rate: int = 48000
    """Rate at which audio is captured, recorded (WAV) and delivered in chunks."""
    audio_chunk_s: float = 0.032
    """Length of the audio chunks a source delivers (32 ms: one VAD frame)."""
    realtime: bool = True
    """Play FILE sources at recorded speed, as a camera would; False reads as fast as possible."""
    buffer_frames: int = 30
    """Frames a live source holds for a slow reader before it drops the oldest (one second:
    a busy machine may stall the reader that long without losing frames)."""
    open_timeout_s: float = 5.0
    """Give up on a camera that delivers no first frame within this time."""
    recorder_codec: str = "libx264"
    """Video encoder of the recorder (PyAV name: libx264, mpeg4, mjpeg, ffv1)."""
    recorder_preset: str = "ultrafast"
    """x264 preset; ultrafast keeps 1280x720 at 30 Hz within one core."""
    recorder_crf: int = 20
    """x264 quality (lower is better; 20 is close to transparent for motion analysis)."""
    recorder_queue_s: float = 2.0
    """Seconds of frames the recorder queues for its writer thread before it drops frames."""
    flush_interval_s: float = 1.0
    """The recorder flushes video, audio, depth and timestamps at least this often."""


class LanguageSettings(BaseModel):
    """Task recognition from text."""

    model_file: Path = PROJECT_ROOT / "models" / "task_recognizer.npz"
    """Trained classifier (numpy arrays and JSON, no pickle); rebuilt by `ites train`."""
    abstain_below: float = 0.5
    """Below this confidence the recognizer answers UNKNOWN and the dialogue asks."""
    corpus_dir: Path = PROJECT_ROOT / "models" / "corpus"
    """Training corpus of the task recognizer (`*.jsonl`, one `{"text", "task"}` per line)."""
    intents_file: Path = PROJECT_ROOT / "prompts" / "intents.toml"
    """The phrases listened for in the user's replies (confirm, merge, ignore...), as data."""


class DialogueSettings(BaseModel):
    """The conversation."""

    confirm_below: float = 0.7
    """Ask the user to confirm a recognized task whose confidence is below this."""


class PathSettings(BaseModel):
    """Where files live."""

    sessions_dir: Path = Path("~/.local/share/ites/sessions").expanduser()
    """Default parent folder of new sessions."""
    prompts_dir: Path = PROJECT_ROOT / "prompts"
    """What the agent says and the phrases it listens for (TOML)."""
    models_dir: Path = PROJECT_ROOT / "models"
    """Training corpus and trained models."""
    cache_dir: Path = Path("~/.cache/ites").expanduser()
    """Assembled model weights and other derived files."""


class Settings(BaseSettings):
    """Everything configurable, grouped by the engine or stage it concerns."""

    model_config = SettingsConfigDict(
        env_prefix="ITES_",
        env_nested_delimiter="__",
        extra="ignore",
        validate_default=True,
    )

    asr: AsrSettings = Field(default_factory=AsrSettings)
    tts: TtsSettings = Field(default_factory=TtsSettings)
    azure: AzureSettings = Field(default_factory=AzureSettings)
    segmentation: SegmentationSettings = Field(default_factory=SegmentationSettings)
    perception: PerceptionSettings = Field(default_factory=PerceptionSettings)
    camera: CameraSettings = Field(default_factory=CameraSettings)
    capture: CaptureSettings = Field(default_factory=CaptureSettings)
    language: LanguageSettings = Field(default_factory=LanguageSettings)
    dialogue: DialogueSettings = Field(default_factory=DialogueSettings)
    paths: PathSettings = Field(default_factory=PathSettings)
    log_level: str = "WARNING"
    """Level of the log on stderr."""

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        """Environment beats the TOML file, which beats the defaults."""
        toml_file = _config_file.get()
        sources: list[PydanticBaseSettingsSource] = [init_settings, env_settings]
        if toml_file is not None:
            sources.append(TomlConfigSettingsSource(settings_cls, toml_file=toml_file))
        return tuple(sources)

    @model_validator(mode="after")
    def _azure_from_environment(self) -> "Settings":
        """AZURE_SPEECH_KEY / AZURE_SPEECH_REGION, the SDK's usual names, beat the file."""
        key = os.environ.get("AZURE_SPEECH_KEY")
        region = os.environ.get("AZURE_SPEECH_REGION")
        if key:
            self.azure.key = SecretStr(key)
        if region:
            self.azure.region = region
        return self


def _resolve_config_file(config_file: Path | None) -> Path | None:
    """The file named on the command line, else ITES_CONFIG, else the user's if it exists."""
    if config_file is not None:
        if not Path(config_file).is_file():
            raise ConfigError(f"{config_file}: config file not found")
        return Path(config_file)
    env = os.environ.get("ITES_CONFIG")
    if env:
        if not Path(env).is_file():
            raise ConfigError(f"{env}: config file (from ITES_CONFIG) not found")
        return Path(env)
    return DEFAULT_CONFIG_FILE if DEFAULT_CONFIG_FILE.is_file() else None


def load_settings(config_file: Path | None = None) -> Settings:
    """Read the settings; a malformed file or variable raises a one-line `ConfigError`."""
    path = _resolve_config_file(config_file)
    if path is not None:
        try:
            tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    token = _config_file.set(path)
    try:
        settings = Settings()
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        origin = f"{path}" if path else "environment"
        raise ConfigError(f"{origin}: setting {where}: {first['msg']}") from None
    finally:
        _config_file.reset(token)
    install_redaction(settings)
    return settings


def secrets_of(settings: Settings | None) -> list[str]:
    """The secret strings in the settings (and the Azure key variable), for redaction."""
    found = {os.environ.get("AZURE_SPEECH_KEY", "")}
    if settings is not None and settings.azure.key:
        found.add(settings.azure.key.get_secret_value())
    return sorted((s for s in found if s), key=len, reverse=True)


#: The secrets of the settings this process loaded (`install_redaction`, which `load_settings`
#: calls), so that `redact` scrubs a key read from a config file also where no settings are at
#: hand (a session's log line, an error message). Only the secrets: the settings themselves are
#: passed down from the command, never kept here.
_secrets: tuple[str, ...] = ()


def redact(text: str, settings: Settings | None = None) -> str:
    """`text` with every secret replaced by `***`: those of `settings`, of the settings this
    process loaded, and the Azure key variable.

    Never loads settings itself, so it is safe to call while reporting a settings error.
    """
    for secret in sorted(set(secrets_of(settings)) | set(_secrets), key=len, reverse=True):
        text = text.replace(secret, "***")
    return text


class RedactingFilter(logging.Filter):
    """Scrubs secrets from every log record, whatever formatted it."""

    def __init__(self, secrets: list[str]) -> None:
        super().__init__()
        self.secrets = secrets

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        for secret in self.secrets:
            if secret in message:
                message = message.replace(secret, "***")
                record.msg, record.args = message, None
        return True


def install_redaction(settings: Settings) -> None:
    """Attach the redacting filter to the root logger's handlers and to the `ites_agent` logger,
    and let `redact` know the secrets."""
    global _secrets
    secrets = secrets_of(settings)
    _secrets = tuple(dict.fromkeys(_secrets + tuple(secrets)))
    if not secrets:
        return
    flt = RedactingFilter(secrets)
    for logger in (logging.getLogger(), logging.getLogger("ites_agent")):
        logger.filters = [f for f in logger.filters if not isinstance(f, RedactingFilter)]
        logger.addFilter(flt)
        for handler in logger.handlers:
            handler.filters = [f for f in handler.filters if not isinstance(f, RedactingFilter)]
            handler.addFilter(flt)
