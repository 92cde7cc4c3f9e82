"""A rich progress bar for long analyses, on stderr and only on a terminal.

The command layer draws progress; the layers below report it through a
``progress(done, total)`` callback (see :mod:`animatronic.pipeline`).
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["AnalysisProgress", "render_progress", "render_with_progress"]


class AnalysisProgress:
    """``progress(seconds_done, seconds_total)`` callback that draws a bar.

    Parameters
    ----------
    label : str
        Text before the bar.
    min_total : float
        Audio shorter than this (seconds) gets no bar: it is over before one is seen.
    force : bool
        Draw even when stderr is not a terminal (rich then prints plain lines).
    unit : str
        What is counted (``"s of audio"``; ``"ids"`` for a bus scan).
    """

    def __init__(self, label: str, *, min_total: float = 30.0, force: bool = False, unit: str = "s of audio") -> None:
        self.label = label
        self.min_total = min_total
        self.force = force
        self.unit = unit
        self._bar: Any = None
        self._task: Any = None
        self.calls = 0

    def __call__(self, done: float, total: float) -> None:
        self.calls += 1
        if self._bar is None:
            if total < self.min_total or not (self.force or sys.stderr.isatty()):
                return
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn(self.label), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                TextColumn("{task.completed:.0f}/{task.total:.0f} " + self.unit.replace("[", r"\[")), TimeElapsedColumn(), TimeRemainingColumn(),
                console=Console(stderr=True), transient=True,
            )
            self._bar.start()
            self._task = self._bar.add_task("audio", total=total)
        self._bar.update(self._task, completed=done)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> "AnalysisProgress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def render_progress(show: Any) -> AnalysisProgress:
    """The bar a command shows while a show's audio is analysed for its generated tracks
    (only for long audio that is not in the cache: shorter analyses are over before a
    bar is seen)."""
    path = show.audio_path()
    return AnalysisProgress(f"analysing {path.name if path is not None else 'audio'}", min_total=120.0)


def render_with_progress(show: Any, rig: Any, **kw: Any) -> Any:
    """:func:`animatronic.pipeline.render_show` with the analysis bar on the terminal."""
    from animatronic.pipeline import render_show

    with render_progress(show) as bar:
        return render_show(show, rig, progress=bar, **kw)
