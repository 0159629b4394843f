"""A video frame drawn in the terminal with half-block characters.

Why half blocks: each character cell shows two pixels stacked (the upper one as the glyph
"▀" in the foreground colour, the lower one as the background), so a cell of about 1:2 holds
two square pixels and a picture keeps its aspect. Colours are true colour; Rich lowers them
to the nearest of 256 (or 16) when the terminal has fewer, so it works over SSH as it is.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

UPPER_HALF = "\u2580"


def thumbnail(frame_bgr: np.ndarray, width: int = 96) -> np.ndarray:
    """A small RGB copy of a BGR frame (area-averaged), `width` pixels wide."""
    import cv2  # deferred: OpenCV (~0.3 s) off the app's first screen; loaded in a worker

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
            Segment(UPPER_HALF, Style(color=Color.from_rgb(*t), bgcolor=Color.from_rgb(*b)))
            for t, b in zip(top.tolist(), bottom.tolist(), strict=True)
        ]
        lines.append(line)
    return lines


class FramePreview(Widget):
    """The first and last frames of the selected segment, side by side, with captions.

    Drawn line by line from strips kept per picture and size (Textual's line API): the
    review's answers move between a few segments, and turning a few thousand coloured cells
    into strips again each time took 20-160 ms of the redraw after an answer.
    """

    DEFAULT_CSS = """
    FramePreview { height: 7; }
    """

    #: Pictures kept (each a few kB of strips): enough for every segment of a session to
    #: come back drawn.
    KEPT = 32

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._images: list[tuple[str, np.ndarray | None]] = []
        self._message = "no segment selected"
        self._drawn: OrderedDict[tuple, list[Strip]] = OrderedDict()
        """Strips drawn, by what they were drawn from (images, message and size)."""

    def show(self, images: list[tuple[str, np.ndarray | None]], message: str = "") -> None:
        """Draw `images` (caption, RGB thumbnail or None) side by side.

        The same images again (every answer redraws the screen) repaint nothing."""
        if self._key(images, message) == self._key(self._images, self._message):
            return
        self._images = images
        self._message = message
        self.refresh()

    @staticmethod
    def _key(images: list[tuple[str, np.ndarray | None]], message: str) -> tuple:
        return message, tuple((caption, id(image)) for caption, image in images)

    def render_line(self, y: int) -> Strip:
        """Line `y` of the picture (or of the message when there is none)."""
        strips = self._strips()
        return strips[y] if y < len(strips) else Strip.blank(self.size.width)

    def _strips(self) -> list[Strip]:
        width, height = self.size.width, self.size.height
        key = (self._key(self._images, self._message), width, height)
        strips = self._drawn.get(key)
        if strips is None:
            if not self._images or width < 8 or height < 2:
                lines = [[Segment(self._message, Style(dim=True))]]
            else:
                lines = self._picture(width, height)
            base = self.rich_style  # what Textual lays under a render()'s text
            strips = [Strip(line).apply_style(base).adjust_cell_length(width, base)
                      for line in lines]
            self._drawn[key] = strips
            while len(self._drawn) > self.KEPT:
                self._drawn.popitem(last=False)
        self._drawn.move_to_end(key)
        return strips

    def _picture(self, width: int, height: int) -> list[list[Segment]]:
        """The images side by side with their captions, fitted to `width` x `height` cells."""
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
        return out
