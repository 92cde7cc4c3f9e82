"""Layers: heavy libraries stay out of start-up, so `animatronic --help` (and every
command's --help) is quick; the import contracts themselves are checked by `lint-imports`
(pyproject.toml, run in CI by .ci/run)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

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


@pytest.mark.slow
def test_the_warm_up_compiles_every_kernel_a_command_uses(tmp_path) -> None:
    # setup.sh runs it, so that the first command after install does not wait for numba.
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    subprocess.run([sys.executable, "-m", "animatronic.warmup"], env=env, check=True, capture_output=True)
    cached = {p.name.split("-")[0] for p in tmp_path.rglob("*.nbi")}
    assert any("signal._kernels.locals.limit" in n for n in cached)
    assert any("signal._kernels.locals.follow_" in n for n in cached)
    assert any("_localmax" in n for n in cached) and any("_pi_wrapper" in n for n in cached)  # librosa's
    # `new` and `render` after it compile nothing more.
    import numpy as np
    import soundfile as sf

    t = np.arange(3 * 16000) / 16000
    sf.write(tmp_path / "v.wav", (0.3 * np.sin(2 * np.pi * 150 * t) * (np.sin(2 * np.pi * 2 * t) > 0)).astype(np.float32), 16000)
    before = set(tmp_path.rglob("*.nbc"))
    env["ANIMATRONIC_CACHE"] = str(tmp_path / "features")
    for argv in (["new", "s.show", "--audio", "v.wav"], ["render", "s.show", "-o", "s.csv"]):
        subprocess.run([sys.executable, "-m", "animatronic", *argv], env=env, check=True, capture_output=True, cwd=tmp_path)
    assert set(tmp_path.rglob("*.nbc")) == before


def test_the_core_and_the_servo_layer_agree_on_baud_rates() -> None:
    # The show file's check (core) cannot import the servo layer, so the rates are declared
    # twice; this keeps them one list.
    from animatronic.limits import SERVO_BAUDS
    from animatronic.servo.controltable import BAUD_CODES

    assert SERVO_BAUDS == tuple(BAUD_CODES.values())
