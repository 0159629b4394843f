"""Speakers (text to speech): piper with the bundled voice, espeak-ng, Azure, or none.

Import the interface from here; each engine loads its voice only when it is built.
"""

from ites_agent.speech.speakers.base import Speaker, has_output_device, make_speaker, play

__all__ = ["Speaker", "has_output_device", "make_speaker", "play"]
