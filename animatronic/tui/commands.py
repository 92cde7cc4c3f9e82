"""The command palette (ctrl+p): every action of the editor, searchable by name."""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, cast

from textual.command import DiscoveryHit, Hit, Hits, Provider
from textual.content import Content
from textual.fuzzy import Matcher
from textual.markup import escape

if TYPE_CHECKING:
    from animatronic.tui.app import EditorApp

__all__ = ["EditorCommands"]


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
