"""Shared fixtures: paths of the shipped examples and small shows written on the fly."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHOWS = ROOT / "shows"


@pytest.fixture
def write_show(tmp_path: Path):
    """Write a show file from TOML text (dedented) and return its path."""

    def write(text: str, name: str = "t.show") -> Path:
        p = tmp_path / name
        p.write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")
        return p

    return write


@pytest.fixture
def simple_show(write_show) -> Path:
    return write_show(
        """
        format = "animatronic-show/1"
        title = "simple"
        rig = "head"
        rate = 100

        [channels.e]
        id = 5
        zero = 1000
        direction = -1
        spool_radius_mm = 10.0
        min = 0
        max = 4095

        [[tracks]]
        name = "jaw"
        control = "jaw"
        keys = [
          [0.0, 0.0, "linear"],
          [1.0, 1.0, "linear"],
          [2.0, 0.0, "linear"],
        ]
        """
    )


@pytest.fixture(autouse=True)
def _animatronic_cache(tmp_path_factory, monkeypatch):
    """Feature caches of the tests go to a temporary folder, never to ~/.cache."""
    monkeypatch.setenv("ANIMATRONIC_CACHE", str(tmp_path_factory.mktemp("cache")))
