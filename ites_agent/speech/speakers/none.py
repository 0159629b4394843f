"""The silent speaker: the agent's words go to the log (and the screen shows them) only."""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)


class NoneSpeaker:
    """Synthesizes nothing; `speak` logs the text."""

    name = "none"
    sample_rate = 16000

    def synthesize(self, text: str) -> tuple[np.ndarray, int]:
        """No samples at all."""
        return np.zeros(0, dtype=np.float32), self.sample_rate

    def speak(self, text: str) -> None:
        """Log the text instead of saying it."""
        log.info("agent says: %s", text)
