"""Finding the hand's stops in the motion signal: the paper's method and the robust default.

`method="paper"` (the published baseline): outliers removed (a Hampel filter over one second),
a 0.5 Hz low-pass (2nd-order Butterworth, forward and backward), and every local minimum is a
stop; each stop's pause runs between the neighbouring maxima (where the reference cut audio).
On real demonstrations this over-splits: the cut-off leaves extra minima inside slow movements,
at pauses within a movement, and in the still stretch after the last movement.

`method="ites"` (the default) decides "still" and "moving" with hysteresis instead of looking for
minima, on the log of the (overlay- and exposure-robust) motion signal, against thresholds learnt
from the recent past: the level of stillness (25th percentile), its spread, and how far movement
rises above it (90th percentile). So the thresholds follow noise, lighting, speed and frame size
on their own. Every decision is causal: `StillnessTracker` sees one value at a time and
`PauseAssembler` makes the final call on each still stretch; the live detector
(`streaming.py`) drives the same two objects, so offline and live agree.

Time scales follow the demonstration's own tempo (`Tempo`): a slow demonstrator's movements,
twitches and hesitations last longer, a fast one's shorter, so every duration that tells a
pause from a dip or a twitch (confirmation times, the shortest movement that splits a pause,
the shortest pause, the silence between two instructions) is the configured one at the
reference tempo, scaled by how long this recording's movements have taken so far (the median
of the movements between still stretches, against `reference_move_s`). The estimate is causal
and lives in the tracker, so the live detector adapts exactly as the offline one does.

Speech is the second signal. The instruction of a stop-and-go demonstration is spoken while the
hand is still, so (1) while someone speaks, leaving a pause needs longer evidence of movement
(a gesture during the instruction is not the next movement), and (2) a still stretch is an
instruction pause when someone speaks in it; a dip without speech inside a movement is not
(unless it lasts `long_silent_pause_s`). Without audio, a still stretch must last
`min_silent_pause_s`. Movement shorter than `min_move_s` does not split a pause; the still
stretch after the last movement is never a stop. Each pause's stop is its frame of least motion.

The opening is special (`StillnessTracker.opening_frames`): before the first movement the tempo
is unknown and the level of stillness barely learnt, so a demonstrator who shifts, gestures or
starts to speak in the opening pause, or a signal that settles over its first frames, would read
as a first movement and cut an empty first segment (pause (0, 0)), which the user is then asked
to leave out. So until the opening pause holds `min_speech_in_pause_s` of speech, leaving it needs
movement as long as the shortest movement at the slowest tempo assumed (`min_move_s` times
`tempo_max`), and the video counts as beginning with movement only after such a movement.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from ites_agent.config import SegmentationSettings

#: The ites signal's floor (percent of brightness): smaller changes are indistinguishable.
SIGNAL_FLOOR = 0.002


@dataclass(frozen=True)
class Pause:
    """A stretch in which the hand is still: frames `start`..`end` inclusive, stop at `stop`."""

    start: int
    end: int
    stop: int
    speech: bool = False
    """Whether speech overlaps it (False also when no speech signal was given)."""
    instruction: bool = True
    """Whether it begins a segment (followed by movement, and with speech or long enough)."""

    @property
    def frames(self) -> int:
        """Length in frames."""
        return self.end - self.start + 1


@dataclass
class StopDetection:
    """What a detector found: stops (frames), their pauses, and the curve it looked at."""

    method: str
    stops: list[int]
    pauses: list[Pause]
    """One per stop, in order: the pause the stop lies in."""
    candidates: list[Pause] = field(default_factory=list)
    """Every still stretch considered, including rejected ones (for plots and debugging)."""
    curve: np.ndarray | None = None
    """The filtered signal the decisions were made on (same units as the input signal)."""


# ----------------------------------------------------------------------------- the paper


def hampel(signal: np.ndarray, window: int, n_sigmas: float = 3.0) -> np.ndarray:
    """Values more than `n_sigmas` scaled MADs from their window's median are replaced by it."""
    from scipy.ndimage import median_filter  # deferred: scipy's submodules take seconds to import

    x = np.asarray(signal, dtype=np.float64)
    window = max(3, window | 1)
    med = median_filter(x, size=window, mode="nearest")
    mad = median_filter(np.abs(x - med), size=window, mode="nearest") * 1.4826
    out = x.copy()
    bad = np.abs(x - med) > n_sigmas * np.maximum(mad, 1e-12)
    out[bad] = med[bad]
    return out


def lowpass(signal: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass."""
    from scipy.signal import butter, filtfilt  # deferred: scipy's submodules take seconds to import

    x = np.asarray(signal, dtype=np.float64)
    nyquist = fps / 2.0
    if cutoff_hz >= nyquist or len(x) < 10:
        return x.copy()
    b, a = butter(2, cutoff_hz / nyquist)
    return filtfilt(b, a, x, padlen=min(len(x) - 1, 3 * max(len(a), len(b))))


def paper_stops(signal: np.ndarray, fps: float, lowpass_hz: float = 0.5) -> StopDetection:
    """The published method: outliers out, 0.5 Hz low-pass, every local minimum a stop."""
    from scipy.signal import argrelextrema  # deferred: scipy's submodules take seconds to import

    curve = lowpass(hampel(signal, int(round(fps))), fps, lowpass_hz)
    minima = list(argrelextrema(curve, np.less)[0])
    maxima = list(argrelextrema(curve, np.greater)[0])
    pauses = []
    last = len(curve) - 1
    for m in minima:
        before = [x for x in maxima if x < m]
        after = [x for x in maxima if x > m]
        start = int(before[-1]) if before else 0
        end = int(after[0]) if after else last
        pauses.append(Pause(start=start, end=end, stop=int(m)))
    return StopDetection("paper", [int(m) for m in minima], pauses, list(pauses), curve)


# ----------------------------------------------------------------------------- ites


def _odd(n: float) -> int:
    n = max(1, int(round(n)))
    return n if n % 2 else n + 1


def _median(values: deque[float]) -> float:
    """Median of a few values (numpy's costs more than the tracker's whole frame)."""
    ranked = sorted(values)
    n = len(ranked)
    return ranked[n // 2] if n % 2 else (ranked[n // 2 - 1] + ranked[n // 2]) / 2.0


def percentile(ranked: list[float], q: float) -> float:
    """The `q`th percentile of sorted values, interpolated as numpy's default ("linear")."""
    n = len(ranked)
    pos = (n - 1) * (q / 100.0)
    lo = min(int(pos), n - 1)
    hi = min(lo + 1, n - 1)
    t = pos - lo
    a, b = ranked[lo], ranked[hi]
    return b - (b - a) * (1.0 - t) if t >= 0.5 else a + (b - a) * t


@dataclass(frozen=True)
class TrackerEvent:
    """A decision of the tracker: `kind` is "stopped" or "moving"; `frame` is when it happened
    (not when it was confirmed, which is `decided_at`)."""

    kind: str
    frame: int
    decided_at: int
    pause: Pause | None = None
    """For "moving": the pause that just ended (stop frame chosen, speech not yet judged)."""


class Tempo:
    """How slow this demonstration is: its movements' median duration over `reference_move_s`.

    1.0 until `tempo_min_moves` movements have been seen (a single movement may be a reach
    across the table or a nudge); then the ratio, clamped to `tempo_min`..`tempo_max`. A
    twitch (shorter than `min_move_s` at the reference tempo) does not count, so it cannot make
    a slow demonstrator look fast (on a 0.4x copy the first two "movements" were 5-frame
    twitches); the bound is fixed, not the current tempo's, so the estimate cannot feed on
    itself. Movements faster than that bound leave the tempo at the reference.
    `frames(seconds)` converts a duration given at the reference tempo into frames of this
    recording.
    """

    def __init__(self, fps: float, settings: SegmentationSettings) -> None:
        self.fps = float(fps)
        self.s = settings
        self.moves: list[int] = []
        self.scale = 1.0

    def moved(self, frames: int) -> None:
        """A movement of `frames` ended in a still stretch."""
        if frames < self.s.min_move_s * self.fps:
            return
        self.moves.append(int(frames))
        if len(self.moves) >= self.s.tempo_min_moves:
            ratio = float(np.median(self.moves)) / self.fps / self.s.reference_move_s
            self.scale = min(max(ratio, self.s.tempo_min), self.s.tempo_max)

    def frames(self, seconds: float) -> int:
        """`seconds` at the reference tempo, in frames at this demonstration's tempo (>= 1)."""
        return max(1, int(round(seconds * self.scale * self.fps)))


class StillnessTracker:
    """Causal still/moving decisions on the motion signal, one value per frame.

    Each value is turned into log10, median-filtered over `outlier_s` (what is left of overlay
    flashes), averaged over `smooth_s`, and compared with the stillness level of the last
    `history_s` seconds: still after `still_confirm_s` below `level + still_margin`, moving
    after `move_confirm_s` above `level + move_margin` (margins in log10 units, at least the
    configured minimum and otherwise a multiple of the stillness spread). The confirmation
    times follow the demonstration's tempo (`self.tempo`, learnt from the movements it ends).
    """

    def __init__(self, fps: float, settings: SegmentationSettings | None = None) -> None:
        s = settings or SegmentationSettings()
        self.fps = float(fps)
        self.s = s
        self._median_n = _odd(s.outlier_s * fps)
        self._smooth_n = max(1, int(round(s.smooth_s * fps)))
        self.tempo = Tempo(fps, s)
        self._moving_since: int | None = None
        self._history: deque[float] = deque(maxlen=max(10, int(s.history_s * fps)))
        self._ranked: list[float] = []
        """The history's values in order, kept by insertion: a percentile is then a lookup,
        where sorting the history again at every frame cost more than all the rest."""
        self._raw: deque[float] = deque(maxlen=self._median_n)
        self._med: deque[float] = deque(maxlen=self._smooth_n)
        #: Frames by which `y` lags the input (half the median and half the mean window).
        self.lag = (self._median_n - 1) // 2 + (self._smooth_n - 1) // 2
        self.t = -1
        self.still = False
        self._count = 0
        self._pause_start: int | None = None
        self.curve: list[float] = []
        self.thresholds: list[tuple[float, float]] = []
        self._warm_n = max(1, int(round(s.warmup_s * fps)))
        self._level_cap = math.log10(s.max_still_level)
        self._warm: list[tuple[float, bool]] | None = []
        self._moved = False
        self._opening_speech = 0
        """Frames of speech heard in the opening pause (see `opening_frames`)."""
        self._opening_run = 0
        self._opening_moved = False
        """Whether the opening, before the first still stretch, held an opening-long movement."""

    @property
    def opening_frames(self) -> int:
        """Frames of movement that end the opening pause before its instruction is heard, and
        that make the video begin with movement: the shortest movement (`min_move_s`) at the
        slowest tempo assumed (`tempo_max`), since no movement has told the tempo yet. On the
        benchmark's 0.4x copies the opening gestures last 8-14 frames, more than the reference
        tempo's shortest movement (9 frames at 30 fps) allows; 0.75 s is 22. A real first
        movement follows the first instruction, once heard the ordinary rules apply (on the
        3x copies it lasts under 9 frames)."""
        return max(1, int(round(self.s.min_move_s * self.s.tempo_max * self.fps)))

    @property
    def in_pause_since(self) -> int | None:
        """First frame of the current pause, or None while moving."""
        return self._pause_start if self.still else None

    def _level(self) -> tuple[float, float]:
        """(still threshold, moving threshold) from the recent past."""
        ranked, s = self._ranked, self.s
        p5, p25, p90 = percentile(ranked, 5.0), percentile(ranked, 25.0), percentile(ranked, 90.0)
        spread = min(max((p25 - p5) / 0.97, s.min_spread), s.max_spread)
        level = min(p25, self._level_cap)
        span = max(p90 - level, 0.0)
        still = max(s.still_margin_sigmas * spread, s.min_still_margin, s.still_fraction * span)
        move = max(s.move_margin_sigmas * spread, s.min_move_margin, s.move_fraction * span)
        return level + still, level + move

    def push(self, value: float, speaking: bool = False) -> list[TrackerEvent]:
        """One motion value (frame `t` = number of values pushed before) and whether someone is
        speaking now; returns the events decided now.

        While speaking, leaving a pause needs `move_confirm_speaking_s` of movement: the
        instruction is spoken with the hand still, so a gesture during it is not the next
        movement. The first `warmup_s` are decided together at its end, with the level learnt
        from them (a handful of values says nothing about the level of stillness)."""
        self.t += 1
        t = self.t
        self._raw.append(math.log10(max(value, SIGNAL_FLOOR)))
        self._med.append(_median(self._raw))
        y = sum(self._med) / len(self._med)
        if len(self._history) == self._history.maxlen:
            del self._ranked[bisect.bisect_left(self._ranked, self._history[0])]
        self._history.append(y)
        bisect.insort(self._ranked, y)
        self.curve.append(y)
        if self._warm is not None:
            self._warm.append((y, speaking))
            return self.flush() if len(self._warm) >= self._warm_n else []
        thresholds = self._level()
        self.thresholds.append(thresholds)
        return self._decide(t, y, thresholds, speaking, t)

    def flush(self) -> list[TrackerEvent]:
        """Decide the warm-up frames now (a stream shorter than `warmup_s` ended)."""
        if not self._warm:
            return []
        thresholds = self._level()
        warm, self._warm = self._warm, None
        events: list[TrackerEvent] = []
        for k, (yk, spk) in enumerate(warm):
            self.thresholds.append(thresholds)
            events += self._decide(self.t - len(warm) + 1 + k, yk, thresholds, spk, self.t)
        return events

    def _decide(
        self, t: int, y: float, thresholds: tuple[float, float], speaking: bool, now: int
    ) -> list[TrackerEvent]:
        still_thr, move_thr = thresholds
        frame = max(0, t - self.lag)  # the frame this smoothed value is about
        events: list[TrackerEvent] = []
        if self.still:
            self._count = self._count + 1 if y > move_thr else 0
            clear = y > move_thr + self.s.clear_move_margin
            needed = self.tempo.frames(self.s.move_confirm_s)
            if speaking and not clear:
                needed = max(needed, int(round(self.s.move_confirm_speaking_s * self.fps)))
            if not self._moved:
                self._opening_speech += speaking
                if self._opening_speech < self.s.min_speech_in_pause_s * self.fps:
                    needed = max(needed, self.opening_frames)  # see the module docstring
            if self._count >= needed:
                end = max(self._pause_start or 0, frame - self._count)
                pause = self._close(end)
                self.still, self._count = False, 0
                self._moved = True
                self._moving_since = end + 1
                events.append(TrackerEvent("moving", end + 1, now, pause))
        else:
            if not self._moved:
                self._opening_run = self._opening_run + 1 if y > move_thr else 0
                self._opening_moved |= self._opening_run >= self.opening_frames
            self._count = self._count + 1 if y < still_thr else 0
            still_n = self.tempo.frames(self.s.still_confirm_s)
            if self._count >= still_n:
                start = max(0, frame - still_n + 1)
                short = start <= self.tempo.frames(self.s.min_move_s)
                if not self._moved and (short or not self._opening_moved):
                    start = 0  # still from (nearly) the first frame: the opening stretch
                if self._moving_since is not None:
                    self.tempo.moved(start - self._moving_since)
                self.still, self._count = True, 0
                self._pause_start = start
                events.append(TrackerEvent("stopped", start, now))
        return events

    def _about(self, start: int, end: int) -> np.ndarray:
        """The curve's values about frames start..end (value i is about frame i - lag)."""
        a, b = start + self.lag, end + self.lag + 1
        return np.asarray(self.curve[a:b], dtype=np.float64)

    def _close(self, end: int) -> Pause:
        start = self._pause_start or 0
        stop = start + least_motion(self._about(start, end), self.fps)
        self._pause_start = None
        return Pause(start=start, end=end, stop=min(max(stop, start), end))

    def finish(self) -> Pause | None:
        """End of the stream: the pause still open (the still stretch after the last movement).

        Call `flush()` first and handle its events when the stream may be shorter than the
        warm-up."""
        if not self.still:
            return None
        end = max(0, self.t)
        start = self._pause_start or 0
        stop = start + least_motion(self._about(start, end), self.fps)
        return Pause(start=start, end=end, stop=min(max(stop, start), end), instruction=False)


def least_motion(values: np.ndarray, fps: float, tolerance: float = 0.3) -> int:
    """Index of the least motion in a pause's curve (log10 values).

    The curve is smoothed over a second; the frames within `tolerance` (log10) of its minimum
    form the stillest part, and the stop is the middle of its longest run. Taking the middle
    rather than the raw minimum makes the stop stable: in a truly still pause the minimum of
    noise is anywhere, its middle is not.
    """
    n = len(values)
    if n == 0:
        return 0
    from scipy.ndimage import uniform_filter1d  # deferred: heavy to import

    width = max(1, min(int(round(fps)), n))
    smooth = uniform_filter1d(np.asarray(values, dtype=np.float64), width, mode="nearest")
    low = smooth <= smooth.min() + tolerance
    best, best_len, run_start = 0, 0, None
    for i, flag in enumerate(np.append(low, False)):
        if flag and run_start is None:
            run_start = i
        elif not flag and run_start is not None:
            if i - run_start > best_len:
                best, best_len = run_start, i - run_start
            run_start = None
    return int(best + (best_len - 1) // 2)


#: A stop inside a segment must be this much (log10) stiller than its median motion, i.e. half.
INNER_STOP_STILLER_BY = 0.3
#: Nor closer than this to the segment's ends (seconds): the stops it already has.
INNER_STOP_MARGIN_S = 0.5


def inner_stop(signal: np.ndarray, fps: float, start: int, end: int) -> int | None:
    """The frame of a second stop inside the segment `start..end`, or None when it has none.

    A demonstrator who did two steps without a full stop between them still slows the hand
    where one ends: the stillest stretch of the motion signal (`least_motion`, as for the stops
    themselves) away from the segment's ends, when it is clearly stiller than its movement.
    """
    margin = int(round(INNER_STOP_MARGIN_S * fps))
    lo, hi = start + margin, min(end - margin, len(signal) - 1)
    if hi - lo < fps:
        return None
    values = np.log10(np.maximum(np.asarray(signal[lo:hi + 1], float), 1e-9))
    at = least_motion(values, fps)
    if values[max(0, at - 2):at + 3].mean() > np.median(values) - INNER_STOP_STILLER_BY:
        return None
    return lo + at


def speech_overlap(pause: Pause, speech_frames: list[tuple[float, float]]) -> float:
    """Frames of speech inside the pause."""
    total = 0.0
    for a, b in speech_frames:
        total += max(0.0, min(b, pause.end + 1) - max(a, pause.start))
    return total


def judge(
    pause: Pause,
    fps: float,
    speech: list[tuple[float, float]] | None,
    settings: SegmentationSettings,
    tempo: float = 1.0,
) -> Pause:
    """Whether a closed pause (movement followed it) is an instruction pause; the pause lengths
    are the configured ones at the reference tempo, times the demonstration's `tempo`."""
    if speech is None:
        ok = pause.frames >= settings.min_silent_pause_s * tempo * fps
        return replace(pause, speech=False, instruction=ok)
    frames = [(a * fps, b * fps) for a, b in speech]
    spoken = speech_overlap(pause, frames) >= settings.min_speech_in_pause_s * fps
    ok = spoken or pause.frames >= settings.long_silent_pause_s * tempo * fps
    long_enough = pause.frames >= settings.min_pause_s * tempo * fps
    return replace(pause, speech=spoken, instruction=ok and long_enough)


class PauseAssembler:
    """Closed still stretches in, final instruction decisions out (offline and live alike).

    A stretch is final once the movement after it has lasted `min_move_s`; a new stretch that
    begins sooner is merged with it (a twitch does not split a pause). The opening pause (from
    frame 0) waits for the still confirmation too, so a still stretch that began in time is not
    missed for being confirmed late (shelf's darkened copy: a gesture as the first instruction
    begins). Final stretches are judged with the speech known by then (`judge`); a stretch that
    a later one replaces before `tick` finalised it (the warm-up decides many frames at once)
    is judged at the next `tick`, not dropped. Durations follow the tracker's tempo.
    """

    def __init__(self, tracker: StillnessTracker, settings: SegmentationSettings) -> None:
        self.tracker = tracker
        self.s = settings
        self.pending: Pause | None = None
        self._ready: list[Pause] = []
        """Stretches final but not yet judged (see the class docstring)."""

    @property
    def min_move(self) -> int:
        """Frames of movement that split two still stretches, at the current tempo."""
        return self.tracker.tempo.frames(self.s.min_move_s)

    def _merge(self, a: Pause, b: Pause) -> Pause:
        start, end = a.start, b.end
        stop = start + least_motion(self.tracker._about(start, end), self.tracker.fps)
        stop = min(max(stop, start), end)
        return Pause(start=start, end=end, stop=stop, instruction=b.instruction)

    def closed(self, pause: Pause) -> None:
        """A still stretch ended (movement confirmed after it)."""
        if self.pending is not None and pause.start - self.pending.end - 1 < self.min_move:
            self.pending = self._merge(self.pending, pause)
        else:
            if self.pending is not None:
                self._ready.append(self.pending)  # final: the movement after it was long enough
            self.pending = pause

    def tick(self, frame: int, speech: list[tuple[float, float]] | None) -> list[Pause]:
        """Call once per frame while moving; returns the pauses that became final, judged."""
        ready, self._ready = self._ready, []
        judged = [p for pause in ready for p in self._final(pause, speech)]
        if self.pending is None or frame - self.pending.end <= self._wait(self.pending):
            return judged
        if self.tracker.still:
            return judged
        final, self.pending = self.pending, None
        return judged + self._final(final, speech)

    def _wait(self, pause: Pause) -> int:
        """Frames after `pause` ends before it is final: `min_move`, and for the opening pause
        also the still confirmation of a stretch beginning then (see the class docstring)."""
        if pause.start > 0:
            return self.min_move
        return self.min_move + self.tracker.tempo.frames(self.s.still_confirm_s) - 1

    def _final(self, pause: Pause, speech: list[tuple[float, float]] | None) -> list[Pause]:
        """Judge a final still stretch, split first where two instructions were spoken in it."""
        tempo = self.tracker.tempo.scale
        fps = self.tracker.fps
        return [judge(p, fps, speech, self.s, tempo) for p in self.split(pause, speech)]

    def split(self, pause: Pause, speech: list[tuple[float, float]] | None) -> list[Pause]:
        """One stretch per instruction: two utterances in one still stretch, `split_gap_s` of
        silence apart, mean the movement between them was too faint to see (dim light, a small
        placing motion). The stretch is cut at the most motion between the two utterances, if
        the curve rises above the still threshold there."""
        if not speech:
            return [pause]
        fps, tracker = self.tracker.fps, self.tracker
        inside = sorted(
            (a * fps, b * fps)
            for a, b in speech
            if b * fps > pause.start and a * fps < pause.end + 1
        )
        gap = self.s.split_gap_s * tracker.tempo.scale * fps
        cuts: list[int] = []
        for (_, end_a), (start_b, _) in zip(inside, inside[1:], strict=False):
            lo, hi = max(pause.start, int(np.ceil(end_a))), min(pause.end, int(start_b))
            if hi - lo < gap:
                continue
            values = tracker._about(lo, hi)
            if len(values) == 0:
                continue
            k = int(np.argmax(values))
            at = min(lo + k + tracker.lag, len(tracker.thresholds) - 1)
            if values[k] > tracker.thresholds[at][0]:
                cuts.append(lo + k)
        if not cuts:
            return [pause]
        out, start = [], pause.start
        for cut in cuts + [pause.end + 1]:
            end = cut - 1
            stop = start + least_motion(tracker._about(start, end), fps)
            out.append(Pause(start=start, end=end, stop=min(max(stop, start), end)))
            start = cut + 1
        return out

    def restarted(self, start: int) -> bool:
        """A new still stretch begins at `start`: whether it continues the pending pause."""
        return self.pending is not None and start - self.pending.end - 1 < self.min_move

    def finish(self, tail: Pause | None, speech: list[tuple[float, float]] | None) -> list[Pause]:
        """End of stream: the pending pause judged, and the open tail (never an instruction)."""
        ready, self._ready = self._ready, []
        out = [p for pause in ready for p in self._final(pause, speech)]
        if self.pending is not None and tail is not None and self.restarted(tail.start):
            tail = replace(self._merge(self.pending, tail), instruction=False)
        elif self.pending is not None:
            out += self._final(self.pending, speech)
        self.pending = None
        if tail is not None:
            out.append(tail)
        return out


def speaking_frames(
    speech: list[tuple[float, float]] | None, fps: float, n_frames: int
) -> np.ndarray:
    """Per frame, whether it lies in a speech interval (all False without speech)."""
    talking = np.zeros(n_frames, dtype=bool)
    for a, b in speech or []:
        talking[max(0, int(np.floor(a * fps))) : max(0, int(np.ceil(b * fps)))] = True
    return talking


def ites_stops(
    signal: np.ndarray,
    fps: float,
    speech: list[tuple[float, float]] | None = None,
    settings: SegmentationSettings | None = None,
) -> StopDetection:
    """The robust default on a whole signal: the causal tracker and assembler run over it."""
    s = settings or SegmentationSettings()
    tracker = StillnessTracker(fps, s)
    assembler = PauseAssembler(tracker, s)
    talking = speaking_frames(speech, fps, len(signal))
    candidates: list[Pause] = []
    for value, spoken in zip(signal, talking, strict=True):
        for event in tracker.push(float(value), bool(spoken)):
            if event.kind == "moving" and event.pause is not None:
                assembler.closed(event.pause)
        candidates += assembler.tick(tracker.t - tracker.lag, speech)
    for event in tracker.flush():
        if event.kind == "moving" and event.pause is not None:
            assembler.closed(event.pause)
    candidates += assembler.finish(tracker.finish(), speech)
    chosen = [p for p in candidates if p.instruction]
    curve = np.power(10.0, np.asarray(tracker.curve))
    # the curve lags its frames; move it back so curve[i] is about frame i
    if tracker.lag:
        curve = np.concatenate([curve[tracker.lag :], np.repeat(curve[-1:], tracker.lag)])
    return StopDetection("ites", [p.stop for p in chosen], chosen, candidates, curve)


def detect_stops(
    signal: np.ndarray,
    fps: float,
    *,
    speech: list[tuple[float, float]] | None = None,
    settings: SegmentationSettings | None = None,
    method: str | None = None,
) -> StopDetection:
    """Stops of a motion signal by the configured method (`speech` in seconds, or None)."""
    s = settings or SegmentationSettings()
    chosen = method or s.method
    if chosen == "paper":
        return paper_stops(signal, fps, s.lowpass_hz)
    if chosen == "ites":
        return ites_stops(signal, fps, speech if s.use_speech else None, s)
    raise ValueError(f"unknown stop-detection method {chosen!r} (ites or paper)")
