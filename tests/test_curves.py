"""Keyframe interpolation at known points for every easing."""

from __future__ import annotations

import numpy as np
import pytest

from animatronic.curves import EASE_CODE, sample_keys, smooth_tangents


def keys(*rows):
    t = np.array([r[0] for r in rows], float)
    v = np.array([r[1] for r in rows], float)
    e = np.array([EASE_CODE[r[2]] for r in rows], np.int8)
    return t, v, e


@pytest.mark.parametrize(
    "ease, at_quarter, at_half",
    [
        ("step", 0.0, 0.0),
        ("linear", 0.25, 0.5),
        ("ease-in", 0.0625, 0.25),
        ("ease-out", 0.4375, 0.75),
        ("smooth", 0.15625, 0.5),  # two keys: flat ends → smoothstep 3u² − 2u³
    ],
)
def test_segment_values(ease: str, at_quarter: float, at_half: float) -> None:
    t, v, e = keys((1.0, 0.0, ease), (3.0, 1.0, "linear"))
    got = sample_keys(t, v, e, np.array([0.0, 1.0, 1.5, 2.0, 3.0, 4.0]))
    np.testing.assert_allclose(got, [0.0, 0.0, at_quarter, at_half, 1.0, 1.0], atol=1e-12)


def test_step_switches_exactly_at_next_key() -> None:
    t, v, e = keys((0.0, 0.2, "step"), (1.0, 0.8, "step"))
    np.testing.assert_allclose(sample_keys(t, v, e, np.array([0.999, 1.0])), [0.2, 0.8])


def test_no_keys_and_one_key() -> None:
    tt = np.linspace(0, 1, 5)
    assert np.all(sample_keys(np.array([]), np.array([]), np.array([], np.int8), tt) == 0)
    t, v, e = keys((0.5, 0.7, "linear"))
    np.testing.assert_allclose(sample_keys(t, v, e, tt), 0.7)


def test_smooth_is_c1_and_does_not_overshoot() -> None:
    t, v, e = keys((0.0, 0.0, "smooth"), (1.0, 0.8, "smooth"), (1.5, 1.0, "smooth"), (3.0, 0.0, "smooth"))
    tt = np.linspace(0, 3, 30001)
    y = sample_keys(t, v, e, tt)
    assert y.min() >= 0.0 - 1e-12 and y.max() <= 1.0 + 1e-12
    dy = np.diff(y) / np.diff(tt)
    # Slope is continuous across the interior keys (C1): left and right slopes agree.
    for k in (1.0, 1.5):
        i = np.searchsorted(tt, k)
        assert abs(dy[i - 2] - dy[i + 1]) < 0.01
    # The middle key of a monotone run keeps moving (nonzero tangent); the peak is flat.
    m = smooth_tangents(t, v)
    assert m[1] > 0 and m[2] == 0.0 and m[0] == 0.0 and m[3] == 0.0


def test_vectorised_over_a_long_grid() -> None:
    t = np.arange(3600.0)
    v = np.sin(t)
    e = np.full(3600, EASE_CODE["smooth"], np.int8)
    tt = np.arange(360001) / 100.0
    y = sample_keys(t, v, e, tt)
    assert y.shape == tt.shape
    np.testing.assert_allclose(y[::100][:3600], v)


def test_unsorted_times_give_the_same_values() -> None:
    t, v, e = keys((0.0, 0.0, "smooth"), (1.0, 1.0, "ease-in"), (2.0, 0.3, "step"), (3.0, 0.9, "linear"))
    tt = np.linspace(-1, 4, 501)
    perm = np.random.default_rng(0).permutation(len(tt))
    np.testing.assert_allclose(sample_keys(t, v, e, tt[perm]), sample_keys(t, v, e, tt)[perm])
