"""Helpers shared by the subcommands: loading a show, printing warnings, number options."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable

from animatronic.errors import ShowWarning, UserError

__all__ = ["add_show_argument", "print_warnings", "positive_float", "nonneg_float", "check_span"]


def add_show_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("show", metavar="SHOW", help="the show file (*.show)")


def print_warnings(warnings: Iterable[ShowWarning], *, file=None) -> int:
    out = file or sys.stderr
    n = 0
    for w in warnings:
        print(f"warning: {w}", file=out)
        n += 1
    return n


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number ≥ 0, got {text!r}")
    return v


def check_span(start: float | None, end: float | None, duration: float, *, file=None) -> None:
    """Validate ``--start``/``--end`` against a show's duration."""
    if start is not None and start > duration:
        raise UserError(f"--start {start:g} s is after the end of the show ({duration:.2f} s)", file=file)
    if start is not None and end is not None and end <= start:
        raise UserError(f"--end {end:g} s must be after --start {start:g} s", file=file)
