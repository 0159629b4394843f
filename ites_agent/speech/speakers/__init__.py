"""Speakers (text to speech): piper with the bundled voice, espeak-ng, Azure, or none.

Import the interface from here; engines are found by name in `registry.SPEAKERS`, and each
loads its voice only when it is built.
"""

from ites_agent.speech.speakers.base import Speaker, has_output_device, play
from ites_agent.speech.speakers.registry import SPEAKERS, make_speaker

__all__ = ["SPEAKERS", "Speaker", "has_output_device", "make_speaker", "play"]
