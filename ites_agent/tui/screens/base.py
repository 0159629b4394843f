"""The base of the app's screens: each is drawn from the app's `view` (tui/view.py).

Why a base: every screen must follow the session and the dialogue the same way, whether it
is in front, under a modal or coming back from the background. A screen watches the app's
reactive `view`, draws it when it changes while the screen is in the current stack (a modal
on top leaves it visible), and draws it again, with its own footer keys, when it comes to the
front after another screen or a resize. The header (title, the "now" line with the open
question, the answer line's hint) is drawn the same way on every screen (`draw_header`).
"""

from __future__ import annotations

from textual.css.query import NoMatches
from textual.screen import Screen
from textual.widgets import Input, Static

from ites_agent.tui.formatting import show_text
from ites_agent.tui.view import AppView
from ites_agent.tui.widgets.key_bar import KeyBar
from ites_agent.tui.widgets.now_line import NowLine


class ViewScreen(Screen):
    """A screen that shows the app's `view`; subclasses implement `draw`."""

    def on_mount(self) -> None:
        """Follow the app's view from now on, and show it as it is."""
        self.watch(self.app, "view", self._view_changed, init=False)
        self.redraw()

    def _view_changed(self, view: AppView | None) -> None:
        if view is not None and self.is_attached and self in self.app.screen_stack:
            self.redraw()

    def on_screen_resume(self) -> None:
        """In front again: the view as it is now, and this screen's keys in the footer."""
        self.redraw()
        try:
            self.query_one(KeyBar).refresh_keys()
        except NoMatches:
            pass

    def redraw(self) -> None:
        """Draw the app's current view (nothing before the app has one)."""
        view = getattr(self.app, "view", None)
        if view is not None:
            self.draw(view)

    def draw(self, view: AppView) -> None:
        """Show `view` (each screen its part of it)."""
        raise NotImplementedError

    def draw_header(self, view: AppView, reply_hint: str | None = None) -> None:
        """The title (`#title`) and, on a screen that asks (`reply_hint` given), the "now"
        line and the answer line (`#reply`), whose placeholder says what the app does about
        the question ("listening...") before the screen's own hint."""
        show_text(self.query_one("#title", Static), view.title)
        if reply_hint is None:
            return
        self.query_one(NowLine).show(view.now, view.asking)
        reply = self.query_one("#reply", Input)
        placeholder = f"{view.note} (or {reply_hint})" if view.note else reply_hint
        if reply.placeholder != placeholder:
            reply.placeholder = placeholder
