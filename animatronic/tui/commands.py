"""The command palette (ctrl+p): every action of the editor, searchable by name."""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from functools import partial
from typing import TYPE_CHECKING, Any, cast

from textual.command import CommandList, CommandPalette, DiscoveryHit, Hit, Hits, Provider
from textual.content import Content
from textual.css.query import NoMatches
from textual.fuzzy import Matcher
from textual.markup import escape
from textual.timer import Timer

if TYPE_CHECKING:
    from animatronic.tui.app import EditorApp

__all__ = ["EditorCommands", "EditorPalette"]


class EditorCommands(Provider):
    """Offers every key binding's action, and one command per gesture."""

    def _commands(self) -> list[tuple[str, str, str]]:
        app = cast("EditorApp", self.app)
        out = [(desc, action, keys) for keys, action, desc in app.action_table()]
        for g in app.gestures:
            out.append((f"Insert gesture: {g.name}", f"insert_named_gesture({g.name!r})", g.description))
        return out

    async def discover(self) -> Hits:
        app = cast("EditorApp", self.app)
        for name, action, help_text in self._commands():
            # Gesture names and descriptions are the user's text: plain, never markup.
            yield DiscoveryHit(Content(name), partial(app.run_editor_action, action), text=name, help=escape(help_text))

    async def search(self, query: str) -> Hits:
        app = cast("EditorApp", self.app)
        matcher = self.matcher(query)
        for name, action, help_text in self._commands():
            score = matcher.match(name)
            if score > 0:
                yield Hit(score, _highlight(matcher, name), partial(app.run_editor_action, action), text=name,
                          help=escape(help_text))


def _highlight(matcher: Matcher, text: str) -> Content:
    """``matcher.highlight`` for plain text (it reads its candidate as markup: a gesture
    named ``[/]`` raised MarkupError in the palette)."""
    content = Content(text)
    _, offsets = matcher.fuzzy_search.match(matcher.query, text)
    for i in offsets:
        if not text[i].isspace():
            content = content.stylize(matcher.match_style, i, i + 1)
    return content


class EditorPalette(CommandPalette):
    """Textual's command palette, safe to close at any moment.

    Textual takes a screen down children first. The palette's search worker, its two
    countdown timers ("busy", "no matches") and its watchers find the option list by query,
    so one that ran in between raised ``NoMatches`` and ended the editor with a traceback:
    seen when the app quit with a search under way (keys arriving in one burst on a loaded
    machine: ESC and the next key read as one, the palette left open, ctrl+q typed on).
    Here each of them does nothing once the list is gone.
    """

    def _has_list(self) -> bool:
        try:
            self.query_one(CommandList)
        except NoMatches:
            return False
        return True

    def _watch__list_visible(self) -> None:
        if self._has_list():
            super()._watch__list_visible()

    async def _watch__show_busy(self) -> None:
        if self._has_list():
            await super()._watch__show_busy()

    def _gather_commands(self, search_value: str) -> Any:
        # The Input's last Changed message can arrive after the list was taken away.
        return super()._gather_commands(search_value) if self._has_list() else None

    def set_timer(self, delay: float, callback: Callable[[], Any] | None = None, **kwargs: Any) -> Timer:
        if callback is None:
            return super().set_timer(delay, **kwargs)
        cb = callback

        def guarded() -> Awaitable[Any] | Any:
            return cb() if self._has_list() else None

        return super().set_timer(delay, guarded, **kwargs)
