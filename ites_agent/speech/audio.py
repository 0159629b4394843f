"""The audio room lives in `ites_agent.sound.audio` (below perception, which needs it too);
this name is kept for the speech modules that import it."""

from ites_agent.sound.audio import RATE, StreamResampler, resample, to_mono

__all__ = ["RATE", "StreamResampler", "resample", "to_mono"]
