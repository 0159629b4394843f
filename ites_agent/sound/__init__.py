"""Sound as a signal, below perception and speech: the one speech rate and resamplers
(`sound.audio`) and voice activity (`sound.vad`, silero-vad).

Why a room of its own, low in the layers: stop finding (`perception.segmentation`) uses the
speech activity of a recording as its second signal, and the recognizers, the voice loop and
the live driver use the same detector and resampler. Perception may not import speech (the
layers go capture -> perception -> speech), so what both need lives here, and neither imports
the other for it. Nothing here knows words, recognizers or the dialogue.
"""
