"""A video frame drawn in the terminal with half-block characters.

Why half blocks: each character cell shows two pixels stacked (the upper one as the glyph
"▀" in the foreground colour, the lower one as the background), so a cell of about 1:2 holds
two square pixels and a picture keeps its aspect. Colours are true colour; Rich lowers them
to the nearest of 256 (or 16) when the terminal has fewer, so it works over SSH as it is.
"""

from __future__ import annotations

import numpy as np
from rich.console import Group
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual.widget import Widget

UPPER_HALF = "\u2580"


def thumbnail(frame_bgr: np.ndarray, width: int = 96) -> np.ndarray:
    """A small RGB copy of a BGR frame (area-averaged), `width` pixels wide."""
    import cv2

    h, w = frame_bgr.shape[:2]
    height = max(2, round(h * width / w))
    small = cv2.resize(frame_bgr, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(small[:, :, ::-1])


def fit(image: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Nearest-neighbour resize of an RGB image to fit `cols` x `2*rows` pixels, aspect kept."""
    h, w = image.shape[:2]
    scale = min(cols / w, 2 * rows / h)
    out_w, out_h = max(1, int(w * scale)), max(2, int(h * scale) // 2 * 2)
    ys = (np.arange(out_h) * h / out_h).astype(int)
    xs = (np.arange(out_w) * w / out_w).astype(int)
    return image[ys][:, xs]


def half_block_lines(image: np.ndarray) -> list[list[Segment]]:
    """Rows of segments drawing `image` (even height) two pixel rows per line."""
    lines = []
    for y in range(0, image.shape[0] - 1, 2):
        top, bottom = image[y], image[y + 1]
        line = [
            Segment(UPPER_HALF, Style(color=f"rgb({t[0]},{t[1]},{t[2]})",
                                      bgcolor=f"rgb({b[0]},{b[1]},{b[2]})"))
            for t, b in zip(top.tolist(), bottom.tolist(), strict=True)
        ]
        lines.append(line)
    return lines


class _Picture:
    """A Rich renderable of pre-fitted pixels."""

    def __init__(self, image: np.ndarray) -> None:
        self.lines = half_block_lines(image)

    def __rich_console__(self, console, options):
        for line in self.lines:
            yield from line
            yield Segment.line()


class FramePreview(Widget):
    """The first and last frames of the selected segment, side by side, with captions."""

    DEFAULT_CSS = """
    FramePreview { height: 7; }
    """

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._images: list[tuple[str, np.ndarray | None]] = []
        self._message = "no segment selected"

    def show(self, images: list[tuple[str, np.ndarray | None]], message: str = "") -> None:
        """Draw `images` (caption, RGB thumbnail or None) side by side."""
        self._images = images
        self._message = message
        self.refresh()

    def render(self):
        """Draw the widget for its current size."""
        width, height = self.size.width, self.size.height
        if not self._images or width < 8 or height < 2:
            return Text(self._message, style="dim")
        n = len(self._images)
        gap = 2
        cols = max(4, (width - gap * (n - 1)) // n)
        rows = max(1, height - 1)
        blocks: list[list[list[Segment]]] = []
        widths: list[int] = []
        for caption, image in self._images:
            if image is None:
                lines = [[Segment("(frame not loaded)".ljust(cols)[:cols], Style(dim=True))]]
                w = cols
            else:
                fitted = fit(image, cols, rows)
                lines = half_block_lines(fitted)
                w = fitted.shape[1]
            lines.append([Segment(caption[:w].ljust(w), Style(dim=True))])
            blocks.append(lines)
            widths.append(w)
        tallest = max(len(b) for b in blocks)
        out = []
        for r in range(tallest):
            text_line: list[Segment] = []
            for i, block in enumerate(blocks):
                if i:
                    text_line.append(Segment(" " * gap))
                if r < len(block):
                    text_line.extend(block[r])
                else:
                    text_line.append(Segment(" " * widths[i]))
            out.append(text_line)
        return Group(*[_Line(line) for line in out])


class _Line:
    def __init__(self, segments: list[Segment]) -> None:
        self.segments = segments

    def __rich_console__(self, console, options):
        yield from self.segments
        yield Segment.line()
