"""Azure Speech's neural voices, when a key and a region are configured.

Audio comes back as 16 kHz PCM (no audio device is touched by the SDK; `speak` plays it like
every other speaker, so the microphone gate works the same). Offline or with a bad key the SDK
answers Canceled; that is a one-line `EngineUnavailable` and `FallbackSpeaker` switches to piper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ites_agent.config import redact
from ites_agent.errors import EngineUnavailable
from ites_agent.speech.recognizers.azure import (
    cancellation_reason,
    import_sdk,
    run_with_timeout,
    speech_config,
)
from ites_agent.speech.speakers.base import SpeakerBase

if TYPE_CHECKING:
    from ites_agent.config import Settings

DEFAULT_VOICE = "en-US-JennyNeural"


class AzureSpeaker(SpeakerBase):
    """Azure text to speech at 16 kHz."""

    name = "azure"
    sample_rate = 16000

    def __init__(self, settings: Settings) -> None:
        self._sdk = import_sdk()
        self.settings = settings
        self._config = speech_config(settings)
        self._config.speech_synthesis_voice_name = settings.tts.voice or DEFAULT_VOICE
        self._config.set_speech_synthesis_output_format(
            self._sdk.SpeechSynthesisOutputFormat.Raw16Khz16BitMonoPcm
        )
        self.output_device = settings.tts.output_device
        self.timeout_s = float(settings.azure.timeout_s)

    def synthesize(self, text: str) -> tuple[np.ndarray, int]:
        """16 kHz samples from Azure; `EngineUnavailable` when canceled or late."""
        sdk = self._sdk
        synth = sdk.SpeechSynthesizer(speech_config=self._config, audio_config=None)
        result = run_with_timeout(
            lambda: synth.speak_text_async(text).get(), self.timeout_s, "synthesis"
        )
        if result.reason == sdk.ResultReason.Canceled:
            details = sdk.SpeechSynthesisCancellationDetails(result)
            raise EngineUnavailable(
                redact(f"Azure Speech: synthesis canceled ({cancellation_reason(details)})")
            )
        pcm = np.frombuffer(result.audio_data, dtype="<i2").astype(np.float32) / 32768.0
        return pcm, self.sample_rate
