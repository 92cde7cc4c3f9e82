"""Render: mixing, clamping, speed limiting, unit conversion, warnings, CSV format."""

from __future__ import annotations

import math

import numpy as np
import pytest

from animatronic.csvout import format_csv, time_decimals
from animatronic.pipeline import render_show
from animatronic.rig import load_rig
from animatronic.render import channels_for, frame_times, render, to_units
from animatronic.signal import rate_limit
from animatronic.show import Channel, Key, Show, Track

RIG = load_rig("head")
E = RIG.string_ids.index("e")
A, B = RIG.string_ids.index("a"), RIG.string_ids.index("b")


def show_with(*tracks: Track, **kw) -> Show:
    return Show(tracks=list(tracks), **kw)


def test_frame_grid() -> None:
    t = frame_times(2.0, 100)
    assert len(t) == 201 and t[0] == 0 and t[-1] == 2.0
    assert len(frame_times(1.005, 100)) == 101


def test_jaw_maps_to_chin_mm() -> None:
    s = show_with(Track("jaw", control="jaw", keys=[Key(0, 0, "linear"), Key(1, 0.5, "linear")]))
    f = render(s, RIG, duration=1.0)
    assert f.pulls.shape == (101, 9)
    assert f.pulls[50, E] == pytest.approx(0.25 * 3.0)
    assert f.pulls[100, E] == pytest.approx(1.5)
    assert np.all(np.delete(f.pulls, E, axis=1) == 0)


def test_tracks_on_same_control_add_and_clamp_with_warning() -> None:
    s = show_with(
        Track("a", control="jaw", keys=[Key(0, 0.7, "linear")]),
        Track("b", control="jaw", keys=[Key(0, 0.6, "linear")], gain=1.0),
    )
    f = render(s, RIG, duration=0.5)
    assert f.controls["jaw"][0] == 1.0
    assert f.pulls[0, E] == pytest.approx(3.0)
    w = [x for x in f.warnings if x.kind == "control"]
    assert len(w) == 1 and "'jaw'" in w[0].message and "a, b" in w[0].message and "0.00–0.51 s" in w[0].message


def test_negative_side_and_brow_mix_and_travel_clamp() -> None:
    s = show_with(
        Track("nod", control="nod", keys=[Key(0, -1.0, "step")]),
        Track("brow", control="brow", keys=[Key(0, 1.0, "step")]),
    )
    f = render(s, RIG, duration=0.1)
    # nod −1 pulls a by 5 mm; brow adds 2.5 mm to a and b; a's travel is 8 mm.
    assert f.pulls[0, A] == pytest.approx(7.5)
    assert f.pulls[0, B] == pytest.approx(2.5)
    s.tracks.append(Track("raw", string="a", keys=[Key(0, 2.0, "step")]))
    f = render(s, RIG, duration=0.1)
    assert f.pulls[0, A] == pytest.approx(8.0)
    w = [x for x in f.warnings if x.kind == "travel"]
    assert len(w) == 1 and w[0].string == "a"
    assert "9.50 mm" in w[0].message and "travel 8 mm" in w[0].message
    assert "'nod'" in w[0].message and "'brow'" in w[0].message and "'raw'" in w[0].message


def test_gain_and_mute() -> None:
    s = show_with(Track("j", control="jaw", keys=[Key(0, 0.5)], gain=0.5), Track("m", control="jaw", keys=[Key(0, 0.5)], mute=True))
    f = render(s, RIG, duration=0.1)
    assert f.pulls[0, E] == pytest.approx(0.25 * 3.0)


def test_speed_limit_follows_rig_and_channel() -> None:
    # Jaw 0 → 1 in one frame asks 3 mm in 10 ms = 300 mm/s; the chin's limit is 120 mm/s.
    s = show_with(Track("j", control="jaw", keys=[Key(0, 0, "step"), Key(0.5, 1.0, "step")]))
    f = render(s, RIG, duration=1.0)
    d = np.diff(f.pulls[:, E])
    assert d.max() == pytest.approx(1.2)  # 120 mm/s / 100 Hz
    assert f.pulls[-1, E] == pytest.approx(3.0)
    i = np.flatnonzero(f.pulls[:, E] >= 3.0 - 1e-9)[0]
    assert f.t[i] == pytest.approx(0.52)  # 0.5 s + ceil(3 / 1.2) frames
    w = [x for x in f.warnings if x.kind == "speed"]
    assert len(w) == 1 and "300 mm/s" in w[0].message and "limit 120 mm/s" in w[0].message and "'j'" in w[0].message
    s.channels["e"] = Channel("e", id=5, max_speed_mm_s=50.0)
    f = render(s, RIG, duration=1.0)
    assert np.diff(f.pulls[:, E]).max() == pytest.approx(0.5)


def test_rate_limit_kernel_against_a_python_reference() -> None:
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(size=(500, 3)), axis=0)
    step = np.array([0.5, 10.0, 0.1])
    y = rate_limit(x, step)
    ref = x.copy()
    for i in range(1, len(x)):
        ref[i] = ref[i - 1] + np.clip(x[i] - ref[i - 1], -step, step)
    np.testing.assert_allclose(y, ref)


def test_force_warning_from_spring_model() -> None:
    # a: k = 0.30 N/mm, max force 3.0 N → more than 10 mm would be needed; make a custom limit instead.
    s = show_with(Track("n", control="nod", keys=[Key(0, 1.0, "step")]))
    f = render(s, RIG, duration=0.1)
    force = RIG.tension(f.pulls)
    assert force[0, B] == pytest.approx(0.30 * 5.0)
    assert not [w for w in f.warnings if w.kind == "force"]
    s = show_with(Track("j", control="jaw", keys=[Key(0, 1.0, "step")]))
    f = render(s, RIG, duration=0.1)  # e: 3 mm × 0.40 N/mm = 1.2 N ≤ 1.5 N
    assert not [w for w in f.warnings if w.kind == "force"]
    s = show_with(Track("raw", string="f", keys=[Key(0, 5.0, "step")]), Track("t", control="turn", keys=[Key(0, 1.0, "step")]))
    f = render(s, RIG, duration=0.1)  # f: 5 mm travel × 0.20 = 1.0 N ≤ 1.5 → no warning
    assert not [w for w in f.warnings if w.kind == "force"]


def test_units_conversion_formula() -> None:
    s = show_with(Track("j", control="jaw", keys=[Key(0, 0.5, "step")]))
    s.channels["e"] = Channel("e", id=5, zero=1000, direction=-1, spool_radius_mm=10.0, min=0, max=4095)
    f = render(s, RIG, duration=0.05)
    ch = channels_for(s, RIG)
    ticks, w = to_units(f, ch, "ticks")
    expect = round(1000 - 1.5 / (2 * math.pi * 10.0) * 4096)
    assert ticks.dtype == np.int64 and ticks[0, E] == expect == 902
    assert ticks[0, A] == 2048 and w == []
    deg, _ = to_units(f, ch, "deg")
    assert deg[0, E] == pytest.approx(-math.degrees(1.5 / 10.0))
    us, _ = to_units(f, ch, "us")
    assert us[0, E] == pytest.approx(1500 - math.degrees(0.15) * 1000 / 90)
    mm, _ = to_units(f, ch, "mm")
    assert mm[0, E] == pytest.approx(1.5)


def test_ticks_per_mm_override_and_channel_clamp() -> None:
    s = show_with(Track("j", control="jaw", keys=[Key(0, 1.0, "step")]))
    s.channels["e"] = Channel("e", id=5, zero=2000, ticks_per_mm=100.0, min=1000, max=2200)
    f = render(s, RIG, duration=0.05)
    ticks, w = to_units(f, channels_for(s, RIG), "ticks")
    assert ticks[0, E] == 2200  # 2000 + 300 clamped to 2200
    assert len(w) == 1 and "id 5" in w[0].message and "1000..2200" in w[0].message


def test_slice_keeps_absolute_times() -> None:
    s = show_with(Track("j", control="jaw", keys=[Key(0, 0, "linear"), Key(2, 1, "linear")]))
    f = render(s, RIG, duration=2.0).slice(0.5, 1.0)
    assert f.t[0] == 0.5 and f.t[-1] == 1.0 and len(f) == 51
    assert f.pulls[0, E] == pytest.approx(0.75)


def test_render_show_duration_from_last_key_or_error() -> None:
    s = show_with(Track("j", control="jaw", keys=[Key(0, 0), Key(1.5, 1)]))
    r = render_show(s, RIG)
    assert r.duration == 1.5 and len(r.frames) == 151
    from animatronic.errors import UserError

    with pytest.raises(UserError, match="nothing to render"):
        render_show(Show(), RIG)


def test_csv_format_exact() -> None:
    body = format_csv(["time_s", "e"], [np.array([0.0, 0.01, 0.02]), np.array([-1.23456, 0.0, 12.0])], [2, 4])
    assert body == b"time_s,e\n0.00,-1.2346\n0.01,0.0000\n0.02,12.0000\n"
    assert time_decimals(100) == 2 and time_decimals(30) == 6 and time_decimals(50) == 2 and time_decimals(1) == 0


def test_csv_matches_python_formatting_on_random_values() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(scale=1000, size=5000)
    i = rng.integers(-5000, 5000, size=5000)
    body = format_csv(["x", "i"], [x, i], [3, 0]).decode().splitlines()[1:]
    for line, xv, iv in zip(body, x, i):
        a, b = line.split(",")
        assert float(a) == pytest.approx(round(xv, 3), abs=1e-9) and a == f"{xv:.3f}".replace("-0.000", "0.000")
        assert b == str(iv)
