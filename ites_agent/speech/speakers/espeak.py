"""espeak-ng (Debian `espeak-ng`): a light fallback voice, robotic but tiny and instant.

It runs as a subprocess writing WAV to stdout, so nothing is linked and a missing binary is a
one-line `EngineUnavailable` that says how to install it.
"""

from __future__ import annotations

import io
import shutil
import subprocess
import wave

import numpy as np

from ites_agent.errors import EngineUnavailable
from ites_agent.speech.speakers.base import SpeakerBase

#: espeak-ng's own default pace (its `-s`), words per minute.
NATURAL_WPM = 175


class EspeakSpeaker(SpeakerBase):
    """espeak-ng with an English voice (`-v en-us` by default)."""

    name = "espeak"

    def __init__(
        self,
        voice: str = "en-us",
        *,
        output_device: str | int | None = None,
        words_per_minute: int = 160,
    ) -> None:
        self.binary = shutil.which("espeak-ng") or shutil.which("espeak")
        if self.binary is None:
            raise EngineUnavailable("espeak-ng is not installed (apt-get install espeak-ng)")
        self.voice = voice
        self.wpm = int(words_per_minute)
        self.output_device = output_device

    def synthesize(self, text: str) -> tuple[np.ndarray, int]:
        """Run espeak-ng and read the WAV it writes to stdout."""
        try:
            done = subprocess.run(
                [self.binary, "--stdout", "-v", self.voice, "-s", str(self.wpm), "--", text],
                capture_output=True,
                timeout=30,
                check=False,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise EngineUnavailable(f"espeak-ng did not run ({exc})") from None
        if done.returncode != 0 or not done.stdout:
            reason = done.stderr.decode(errors="replace").strip().splitlines()
            raise EngineUnavailable(f"espeak-ng failed: {reason[0] if reason else done.returncode}")
        with wave.open(io.BytesIO(done.stdout)) as w:
            rate, width, channels = w.getframerate(), w.getsampwidth(), w.getnchannels()
            raw = w.readframes(w.getnframes())
        if width != 2:
            raise EngineUnavailable(f"espeak-ng wrote {8 * width}-bit audio; expected 16-bit")
        x = np.frombuffer(raw, dtype="<i2").astype(np.float32) / 32768.0
        if channels > 1:
            x = x.reshape(-1, channels).mean(axis=1)
        return x, rate
