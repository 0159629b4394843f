"""The audio room: the one speech rate, the one offline resampler and the one streaming one.

Why one place: voice activity (silero), the recognizers (whisper, pocketsphinx, Azure), the
microphone, the live driver and the recorder all need 16 kHz mono float32, and each used to
carry its own rate constant and its own resampling (three `resample_poly` copies, a FIR +
`np.interp` resampler in the microphone, a decimator in the live driver). Two copies of a
resampler drift apart (a different filter, a different delay), and then the same recording
is heard differently live and offline.

- `RATE`: the speech rate of everything downstream of a microphone.
- `to_mono`: int PCM scaled to [-1, 1], channels averaged, float32.
- `resample`: a whole recording, polyphase (`scipy.signal.resample_poly`).
- `StreamResampler`: block by block with its filter state carried over, so the blocks of a
  live stream give the same samples as one pass: an exact polyphase decimator for integer
  ratios (48 kHz -> 16 kHz, the Kinect array and most USB microphones), a low-pass FIR plus
  linear interpolation at a tracked read position otherwise (44.1 kHz).
"""

from __future__ import annotations

from math import gcd

import numpy as np

#: The rate of all speech processing (VAD, recognizers, replies, the microphone's output).
RATE = 16000


def to_mono(samples: np.ndarray, channel_axis: int | None = None) -> np.ndarray:
    """Mono float32: int PCM scaled to [-1, 1]; channels averaged over `channel_axis` (a device
    block is (frames, channels): 1), or, when None (a whole recording), the shorter axis."""
    x = np.asarray(samples)
    if x.dtype.kind in "iu":
        x = x.astype(np.float32) / float(np.iinfo(x.dtype).max)
    x = x.astype(np.float32, copy=False)
    if x.ndim == 2:
        if channel_axis is None:
            channel_axis = 0 if x.shape[0] < x.shape[1] else 1
        x = x.mean(axis=channel_axis)
    return np.ascontiguousarray(x.reshape(-1), dtype=np.float32)


def resample(samples: np.ndarray, rate: float, to: int = RATE) -> np.ndarray:
    """A whole recording as mono float32 at `to` Hz (polyphase; no-op at the same rate)."""
    x = to_mono(samples)
    rate_i, to_i = int(round(rate)), int(to)
    if rate_i <= 0 or to_i <= 0:
        raise ValueError(f"sample rate {rate} is not positive")
    if rate_i == to_i:
        return x
    from scipy.signal import resample_poly  # deferred: scipy.signal takes ~0.2 s to import

    g = gcd(rate_i, to_i)
    return resample_poly(x, to_i // g, rate_i // g).astype(np.float32)


class StreamResampler:
    """Block-by-block resampling to `out_rate` that gives the same signal as one whole pass.

    Integer ratio (48 kHz -> 16 kHz): a windowed-sinc low-pass at 0.9 of the output Nyquist
    with its state carried across blocks, keeping every `factor`-th sample; the filter's delay
    (a whole number of output samples) is taken off the start, so output sample i is input
    time i / out_rate, as with `resample`. Other ratios: a 63-tap FIR low-pass below the output
    Nyquist followed by linear interpolation at a continuously tracked read position. Speech
    recognition does not need better, and nothing here allocates more than a block.
    """

    def __init__(self, in_rate: float, out_rate: int = RATE, taps: int = 63,
                 half_taps_out: int = 16) -> None:
        from scipy.signal import firwin  # deferred: see `resample`

        self.in_rate = float(in_rate)
        self.out_rate = int(out_rate)
        self.step = self.in_rate / self.out_rate
        self._passthrough = abs(self.step - 1.0) < 1e-9
        ratio = self.in_rate / self.out_rate
        self.factor = int(round(ratio)) if abs(ratio - round(ratio)) < 1e-9 and ratio >= 2 else 0
        if self.factor:
            n = 2 * half_taps_out * self.factor + 1
            self._fir = firwin(n, 0.9 / self.factor).astype(np.float64)
            self._phase = 0
            self._skip = half_taps_out
        else:
            cutoff = min(0.45 * self.out_rate, 0.45 * self.in_rate)
            self._fir = firwin(taps, cutoff, fs=self.in_rate).astype(np.float64)
        self._zi = np.zeros(len(self._fir) - 1)
        self._pos = 0.0  # read position, in input samples, relative to the current block start
        self._last = 0.0  # the last filtered sample of the previous block (for interpolation)

    def process(self, block: np.ndarray) -> np.ndarray:
        """The resampled samples for the next input block ((frames,) or (frames, channels):
        channels are averaged)."""
        x = to_mono(block, channel_axis=1).astype(np.float64)
        if self._passthrough or len(x) == 0:
            return x.astype(np.float32)
        from scipy.signal import lfilter  # deferred: see `resample`

        y, self._zi = lfilter(self._fir, 1.0, x, zi=self._zi)
        if self.factor:
            out = y[self._phase :: self.factor]
            self._phase = (self._phase - len(x)) % self.factor
            if self._skip:
                cut = min(self._skip, len(out))
                out, self._skip = out[cut:], self._skip - cut
            return out.astype(np.float32)
        ext = np.concatenate([[self._last], y])  # ext[k + 1] is y[k]
        n = len(y)
        positions = np.arange(self._pos, n - 1 + 1e-9, self.step)
        out = np.interp(positions + 1.0, np.arange(n + 1), ext) if len(positions) else np.zeros(0)
        self._pos = (positions[-1] + self.step - n) if len(positions) else self._pos - n
        self._last = y[-1]
        return out.astype(np.float32)


__all__ = ["RATE", "StreamResampler", "resample", "to_mono"]
