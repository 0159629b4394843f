"""Voice activity lives in `ites_agent.sound.vad` (below perception, which needs it too);
this name is kept for the speech modules that import it."""

from ites_agent.sound.vad import (
    CONTEXT,
    FRAME,
    FRAME_S,
    VAD_RATE,
    SileroVad,
    SpeechStarted,
    SpeechStopped,
    StreamingVad,
    VadState,
    borrowed_vad,
    intervals_from_probabilities,
    model_path,
    speech_intervals,
    to_vad_rate,
)

__all__ = [
    "CONTEXT", "FRAME", "FRAME_S", "VAD_RATE", "SileroVad", "SpeechStarted", "SpeechStopped",
    "StreamingVad", "VadState", "borrowed_vad", "intervals_from_probabilities", "model_path",
    "speech_intervals", "to_vad_rate",
]
