"""Perception: what the camera shows about the demonstration.

`motion` turns frames into the luminance motion signal, `stops` finds the hand's stops in it
(offline), `streaming` makes the same decisions frame by frame for live teaching, and
`segmentation` cuts a recorded demonstration into segments in one call; `plot` draws the
signal. Importing the package imports no engine: OpenCV and the models load inside functions.
"""
