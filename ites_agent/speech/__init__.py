"""Speech: voice activity, cutting the instruction audio of each segment, recognizers, speakers.

`vad` finds speech (silero-vad, offline and streaming); `cutting` gives each segment the audio of
its instruction at 16 kHz. Importing the package loads no model.
"""
