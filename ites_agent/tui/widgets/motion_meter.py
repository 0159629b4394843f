"""The live motion meter: how much the picture changes now, and the last few seconds of it.

During live teaching the driver feeds one motion value per frame (`push`); for a recorded
file the whole signal of stage 1 is shown once it is known (`show_signal`). The stop-and-go
protocol is easier to follow when the demonstrator sees the meter fall to "still".
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from textual.app import ComposeResult
from textual.widget import Widget
from textual.widgets import Label, Sparkline


class MotionMeter(Widget):
    """A label with the state (still / moving) and a sparkline of recent motion."""

    DEFAULT_CSS = """
    MotionMeter { height: 2; layout: horizontal; }
    MotionMeter #meter-label { width: 18; padding: 0 1; }
    MotionMeter Sparkline { width: 1fr; height: 2; }
    """

    def __init__(self, window: int = 150, still_below: float = 0.5, *,
                 id: str | None = None) -> None:
        super().__init__(id=id)
        self.values: deque[float] = deque(maxlen=window)
        self.still_below = still_below

    def compose(self) -> ComposeResult:
        """The widgets, top to bottom."""
        yield Label("motion: -", id="meter-label")
        line = Sparkline([], id="meter-line")
        line.display = False
        yield line

    def push(self, value: float) -> None:
        """One new motion value (percent of mean brightness per frame)."""
        self.values.append(float(value))
        self._redraw(value)

    def show_signal(self, signal: Sequence[float], label: str = "recorded") -> None:
        """A whole recorded signal, down-sampled to the meter's width."""
        data = list(signal)
        if not data:
            return
        width = max(10, self.size.width - 14 or 60)
        step = max(1, len(data) // width)
        self.values = deque((max(data[i:i + step]) for i in range(0, len(data), step)),
                            maxlen=max(width, 10))
        line = self.query_one(Sparkline)
        line.data = list(self.values)
        line.display = True
        self.query_one("#meter-label", Label).update(f"motion: {label}")

    def set_state(self, state: str) -> None:
        """Say "still" or "moving" when the stop detector decides (no values to draw)."""
        self.query_one("#meter-label", Label).update(f"motion: {state}")

    def _redraw(self, value: float) -> None:
        state = "still" if value < self.still_below else "moving"
        self.query_one("#meter-label", Label).update(f"motion: {state}")
        line = self.query_one(Sparkline)
        line.data = list(self.values)
        line.display = True
