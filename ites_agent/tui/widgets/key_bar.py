"""The footer: every key the screen in front answers to, wrapped over as many lines as needed.

Why not Textual's Footer: it keeps to one line and cuts off what does not fit, and the review
screen has more commands than 80 columns hold. This one lists the same active bindings (the
screen's, then the app's) and wraps, so in 80x24 every command is still on screen.
"""

from __future__ import annotations

from rich.text import Text
from textual.widget import Widget


def key_label(key: str) -> str:
    """How a key reads: ctrl+r -> ^r."""
    key = key.split(",")[0]
    return "^" + key[5:] if key.startswith("ctrl+") else key


def shown_keys(screen) -> list[tuple[str, str]]:
    """The keys `screen` answers to now and what each does (its bindings, then the app's),
    as the footer and the help list them."""
    seen: set[str] = set()
    out = []
    for key, active in screen.active_bindings.items():
        binding = active.binding
        if not binding.show or not binding.description or key in seen:
            continue
        seen.add(key)
        out.append((key_label(key), binding.description))
    return out


class KeyBar(Widget):
    """All shown bindings of the active screen, wrapped."""

    DEFAULT_CSS = """
    KeyBar { height: auto; max-height: 3; background: $panel; padding: 0 1; }
    """

    def on_mount(self) -> None:
        """Fill in the widgets once they are mounted."""
        self._shown: list[tuple[str, str]] = []
        self.screen.bindings_updated_signal.subscribe(self, self._changed)

    def on_resize(self) -> None:
        """Wrapped again for the new width (and the keys read afresh)."""
        self._shown = self._entries()
        self.refresh(layout=True)

    def refresh_keys(self) -> None:
        """Its screen came to the front: show its keys as they are now, whatever was drawn
        while another screen was in front."""
        self._shown = self._entries()
        self.refresh(layout=True)

    def _changed(self, _screen) -> None:
        """The bindings changed (focus moved): lay out again only if the keys shown did, as
        moving between the table and the answer line changes none of them."""
        entries = self._entries()
        if entries != self._shown:
            self._shown = entries
            self.refresh(layout=True)

    def _entries(self) -> list[tuple[str, str]]:
        return shown_keys(self.screen)

    def _lines(self, width: int) -> list[Text]:
        lines: list[Text] = [Text()]
        for key, desc in self._entries():
            item_len = len(key) + 1 + len(desc)
            if lines[-1].cell_len and lines[-1].cell_len + 2 + item_len > width:
                lines.append(Text())
            if lines[-1].cell_len:
                lines[-1].append("  ")
            lines[-1].append(key, style="bold cyan")
            lines[-1].append(" " + desc)
        return lines

    def get_content_height(self, container, viewport, width: int) -> int:
        """As many lines as the wrapped keys need."""
        return len(self._lines(max(10, width)))

    def render(self) -> Text:
        """Draw the widget for its current size."""
        return Text("\n").join(self._lines(max(10, self.content_size.width)))
