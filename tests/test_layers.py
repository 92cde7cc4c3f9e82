"""Layers: heavy libraries stay out of start-up, so `animatronic --help` (and every
command's --help) is quick; the import contracts themselves are checked by `lint-imports`
(pyproject.toml, run in CI by .ci/run)."""

from __future__ import annotations

import subprocess
import sys

#: Imported only by the command that needs them, never at start-up.
HEAVY = ("librosa", "numba", "llvmlite", "scipy", "cv2", "textual", "matplotlib", "dynamixel_sdk", "miniaudio",
         "soundfile", "pocketsphinx", "rich", "serial", "soxr")

PROBE = """
import contextlib, io, sys
from animatronic.cli import COMMANDS, main
with contextlib.redirect_stdout(io.StringIO()):
    for argv in [["--help"], *([c, "--help"] for c in COMMANDS), ["servos", "sim", "--help"]]:
        try:
            main(argv)
        except SystemExit:
            pass
print(" ".join(sorted({m.split(".")[0] for m in sys.modules})))
"""


def test_help_of_every_command_imports_no_heavy_library() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True).stdout.split()
    assert "animatronic" in out  # the probe really ran the CLI
    assert [m for m in HEAVY if m in out] == []


def test_the_probe_sees_a_heavy_import() -> None:
    # The check above can fail: the editor's app module imports textual at its top.
    code = "import sys, animatronic.tui.app; print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert "textual" in out
