"""Compile the numba kernels once, at install (``setup.sh`` runs ``python -m animatronic.warmup``).

numba compiles librosa's kernels and ours the first time they run and caches the machine
code on disk; without this the first command after an install waits ~15 s for the
compiler. The warm-up analyses one second of synthetic speech-like sound with the real
feature code and runs our own kernels, so every kernel a command uses is compiled.
"""

from __future__ import annotations

import time

__all__ = ["warm_up"]


def warm_up() -> float:
    """Run every numba kernel once; returns the seconds it took."""
    import numpy as np

    from animatronic.audio.features import features_from_array
    from animatronic.audio.generators import GENERATORS, run_generator
    from animatronic.signal import compile_kernels

    t0 = time.perf_counter()
    compile_kernels()
    sr = 16000
    t = np.arange(2 * sr) / sr
    voiced = (np.sin(2 * np.pi * 2.5 * t) > 0).astype(float)
    x = 0.3 * voiced * np.sin(2 * np.pi * (140 + 30 * np.sin(2 * np.pi * t)) * t)
    x = x + 0.01 * np.random.default_rng(0).standard_normal(len(t))
    features = features_from_array(x.astype(np.float32), sr)
    for kind in GENERATORS:
        run_generator(kind, features)
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"animatronic: numba kernels compiled in {warm_up():.1f} s")
