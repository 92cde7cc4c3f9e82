"""The editor's model-level pieces, without the UI: edits and undo, gestures, recovery,
waveform envelope, drawing, transport clocks."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from animatronic.curves import sample_keys
from animatronic.errors import UserError
from animatronic.show import load_show, save_show
from animatronic.show.model import Generator, Track
from animatronic.tui.draw import KeyCurve, braille_rows, format_time, key_envelope, ruler_text, span_envelope
from animatronic.tui.edits import EditError, ShowEditor, round_t, round_v
from animatronic.tui.gestures import (
    builtin_gestures, capture_gesture, gesture_library, load_gesture, load_user_gestures, save_gesture,
)
from animatronic.tui.recovery import discard_recovery, read_recovery, recovery_path, write_recovery
from animatronic.tui.live import PlaybackTransport
from animatronic.tui.transport import ClockTransport
from animatronic.tui.waveform import read_envelope

SHOW = """
format = "animatronic-show/1"
title = "model test"
rig = "head"
rate = 100
duration = 6.0

# jaw keys
[[tracks]]
name = "jaw"
control = "jaw"
keys = [
  [0.0, 0.0, "smooth"],
  [1.0, 0.8, "smooth"],
  [2.0, 0.1, "linear"],
  [3.0, 0.6, "step"],
]

[[tracks]]
name = "nod"
control = "nod"
keys = [[0.5, 0.0, "smooth"], [1.5, 0.7, "smooth"]]

[[tracks]]
name = "chin raw"
string = "e"
keys = [[0.2, 1.0, "linear"]]
"""


@pytest.fixture
def editor(write_show) -> ShowEditor:
    show, rig = load_show(write_show(SHOW))
    return ShowEditor(show, rig)


def snapshot(ed: ShowEditor) -> list:
    """Plain data of every track, to compare states exactly."""
    return [(t.name, t.target, t.gain, t.mute, [(k.t, k.v, k.ease) for k in t.keys],
             None if t.generator is None else (t.generator.kind, dict(t.generator.params))) for t in ed.show.tracks]


# -- edits --------------------------------------------------------------------------------


def test_add_key_keeps_the_curve_and_rounds(editor: ShowEditor) -> None:
    tk, vk, ek = editor.show.tracks[0].key_arrays()
    before = float(sample_keys(tk, vk, ek, np.array([1.23456789]))[0])
    i = editor.add_key(0, 1.23456789)
    k = editor.show.tracks[0].keys[i]
    assert (i, k.t) == (2, 1.235)
    assert k.v == round(float(sample_keys(tk, vk, ek, np.array([1.235]))[0]), 4)
    assert abs(k.v - before) < 2e-3
    assert k.ease == "smooth"  # the easing of the segment it split
    assert editor.dirty and editor.undo_label.startswith("add key")


def test_add_key_on_an_existing_time_sets_its_value(editor: ShowEditor) -> None:
    i = editor.add_key(0, 1.0004, 0.3)
    assert i == 1 and len(editor.show.tracks[0].keys) == 4
    assert editor.show.tracks[0].keys[1].v == 0.3


def test_values_are_clamped_to_the_range(editor: ShowEditor) -> None:
    editor.add_key(0, 5.0, 7.0)
    assert editor.show.tracks[0].keys[-1].v == 1.0  # jaw 0..1
    editor.move_key(1, 0, v=-3.0)
    assert editor.show.tracks[1].keys[0].v == -1.0  # nod -1..1
    editor.move_key(2, 0, v=99.0)
    assert editor.show.tracks[2].keys[0].v == 3.0  # string e travel 3 mm


def test_move_key_stays_between_neighbours(editor: ShowEditor) -> None:
    editor.move_key(0, 1, t=5.0)
    assert editor.show.tracks[0].keys[1].t == 1.999  # next key at 2.0, 1 ms apart
    editor.move_key(0, 1, t=-1.0)
    assert editor.show.tracks[0].keys[1].t == 0.001
    editor.nudge_key(0, 1, dt=0.25, dv=0.0123456)
    k = editor.show.tracks[0].keys[1]
    assert (k.t, k.v) == (0.251, round_v(0.8 + 0.0123456))


def test_undo_redo_restore_exactly_many_levels(editor: ShowEditor) -> None:
    states = [snapshot(editor)]
    editor.add_key(0, 0.5)
    states.append(snapshot(editor))
    editor.delete_key(1, 0)
    states.append(snapshot(editor))
    editor.set_ease(0, 0, "ease-out")
    states.append(snapshot(editor))
    editor.toggle_mute(2)
    states.append(snapshot(editor))
    editor.add_track("turn", control="turn")
    states.append(snapshot(editor))
    editor.remove_track(0)
    states.append(snapshot(editor))
    editor.set_gain(1, 0.512345)
    states.append(snapshot(editor))
    for s in reversed(states[:-1]):
        editor.undo()
        assert snapshot(editor) == s
    assert not editor.dirty and not editor.can_undo
    with pytest.raises(EditError):
        editor.undo()
    for s in states[1:]:
        editor.redo()
        assert snapshot(editor) == s
    assert editor.show.tracks[1].gain == 0.5123


def test_an_edit_after_undo_clears_redo(editor: ShowEditor) -> None:
    editor.add_key(0, 0.5)
    editor.undo()
    editor.add_key(0, 0.7)
    assert not editor.can_redo


def test_untouched_tracks_are_shared_between_states(editor: ShowEditor) -> None:
    nod = editor.show.tracks[1]
    editor.add_key(0, 0.5)
    assert editor.show.tracks[1] is nod  # copy-on-write: only the edited track was copied


def test_no_change_is_no_history_step(editor: ShowEditor) -> None:
    editor.move_key(0, 0, v=0.0)  # already 0
    assert not editor.can_undo and not editor.dirty


def test_drag_edits_coalesce_into_one_step(editor: ShowEditor) -> None:
    for i in range(10):
        editor.move_key(0, 1, t=1.0 + 0.01 * i, v=0.8 - 0.02 * i, coalesce=("drag", 1))
    editor.end_coalescing()
    editor.move_key(0, 1, t=1.5, coalesce=("drag", 2))
    assert len(editor._undo) == 2
    editor.undo()
    assert (editor.show.tracks[0].keys[1].t, editor.show.tracks[0].keys[1].v) == (1.09, 0.62)
    editor.undo()
    assert (editor.show.tracks[0].keys[1].t, editor.show.tracks[0].keys[1].v) == (1.0, 0.8)


def test_dirty_follows_save_and_undo(editor: ShowEditor) -> None:
    editor.add_key(0, 0.5)
    editor.mark_saved()
    assert not editor.dirty
    editor.undo()
    assert editor.dirty  # the file has the key, the show does not
    editor.redo()
    assert not editor.dirty


def test_refused_edits_change_nothing(editor: ShowEditor) -> None:
    before = snapshot(editor)
    with pytest.raises(EditError, match="already a track"):
        editor.add_track("jaw", control="jaw")
    with pytest.raises(EditError, match="no control 'blink'"):
        editor.add_track("blink", control="blink")
    with pytest.raises(EditError, match="no keyframe selected"):
        editor.delete_key(1, None)
    with pytest.raises(EditError, match="unknown easing"):
        editor.set_ease(0, 0, "bouncy")
    with pytest.raises(EditError, match="no generator"):
        editor.set_generator_param(0, "gain", 2.0)
    assert snapshot(editor) == before and not editor.can_undo


def test_cycle_ease_goes_through_every_easing(editor: ShowEditor) -> None:
    seen = [editor.cycle_ease(0, 0) for _ in range(6)]
    assert seen == ["ease-in", "ease-out", "bezier", "step", "linear", "smooth"]
    assert editor.show.tracks[0].keys[0].handles is None  # handles only while bezier


def test_generator_params_edit_and_undo(editor: ShowEditor) -> None:
    editor.show.tracks.append(Track(name="gen jaw", control="jaw", generator=Generator("jaw", {"release_ms": 30.0})))
    editor.set_generator_param(3, "release_ms", 45)
    editor.set_generator_param(3, "attack_ms", 20)
    # Checked as the loader checks them; numbers come back as the parameter's type.
    assert editor.show.tracks[3].generator.params == {"release_ms": 45.0, "attack_ms": 20.0}
    assert type(editor.show.tracks[3].generator.params["attack_ms"]) is float
    editor.set_generator_param(3, "release_ms", None)
    assert editor.show.tracks[3].generator.params == {"attack_ms": 20.0}
    editor.undo()
    editor.undo()
    assert editor.show.tracks[3].generator.params == {"release_ms": 45.0}
    with pytest.raises(EditError):
        editor.set_generator_param(3, "x", float("nan"))
    with pytest.raises(EditError, match="did you mean 'attack_ms'|attack_ms"):
        editor.set_generator_param(3, "atack_ms", 10)
    with pytest.raises(EditError, match="attack_ms"):
        editor.set_generator_param(3, "attack_ms", "fast")
    assert editor.show.tracks[3].generator.params == {"release_ms": 45.0}


def test_save_and_reload_after_edits_gives_the_same_show(editor: ShowEditor, tmp_path: Path) -> None:
    editor.add_key(0, 1.2345678)
    editor.move_key(1, 1, v=0.333333333)
    editor.add_track("turn", control="turn")
    editor.add_key(3, 0.75, -0.5)
    path = editor.show.path
    save_show(editor.show, path)
    again, _ = load_show(path)
    assert again.tracks == editor.show.tracks
    text = path.read_text()
    assert "# jaw keys" in text  # comments kept
    assert "[1.235, " in text and "0.3333" in text and "0.333333" not in text


def test_rounding_helpers() -> None:
    assert round_t(-0.2) == 0.0 and round_t(1.00049) == 1.0 and round_t(1.0005) in (1.0, 1.001)
    assert round_v(-0.00001) == 0.0 and str(round_v(-0.00001)) == "0.0"


# -- gestures --------------------------------------------------------------------------------


def test_builtin_gestures_fit_the_head(editor: ShowEditor) -> None:
    names = [g.name for g in builtin_gestures()]
    assert names == ["nod", "shake", "tilt", "glare", "talk", "breathe"]
    for g in builtin_gestures():
        assert g.usable(editor.rig)
        for keys in g.parts.values():
            assert keys[0].v == 0 and keys[-1].v == 0  # they join the existing motion


def test_insert_gesture_on_existing_and_new_tracks(editor: ShowEditor) -> None:
    glare = next(g for g in builtin_gestures() if g.name == "glare")  # brow + nod
    before = snapshot(editor)
    touched = editor.insert_gesture(glare, 2.0)
    tracks = editor.show.tracks
    names = [tracks[i].name for i in touched]
    assert names == ["brow gestures", "nod"]
    brow = tracks[touched[0]]
    assert [(k.t, k.v) for k in brow.keys] == [(2.0, 0.0), (2.3, 0.9), (3.5, 0.9), (4.0, 0.0)]
    nod = tracks[touched[1]]
    # Offsets on the nod curve, which holds 0.7 after 1.5 s; 0.7 + 0.15 = 0.85.
    assert [(k.t, k.v) for k in nod.keys if k.t >= 2.0] == [(2.0, 0.7), (2.3, 0.85), (3.5, 0.85), (4.0, 0.7)]
    editor.undo()  # one step
    assert snapshot(editor) == before


def test_gesture_replaces_keys_in_its_span(editor: ShowEditor) -> None:
    nod = next(g for g in builtin_gestures() if g.name == "nod")
    editor.insert_gesture(nod, 0.4)  # span 0.4–1.4 s holds the key at 0.5 s
    ts = [k.t for k in editor.show.tracks[1].keys]
    assert 0.5 not in ts and ts == [0.4, 0.65, 0.9, 1.15, 1.4, 1.5]


def test_gesture_for_another_rig_is_refused(write_show) -> None:
    root = Path(__file__).resolve().parent.parent
    p = write_show(f'format = "animatronic-show/1"\nrig = "{root / "shows" / "bunny.rig"}"\nduration = 2.0\n')
    show, rig = load_show(p)
    ed = ShowEditor(show, rig)
    g = next(g for g in builtin_gestures() if g.name == "glare")
    if not g.usable(rig):
        with pytest.raises(EditError, match="does not have"):
            ed.insert_gesture(g, 0.0)


def test_capture_save_load_and_reuse_a_gesture(editor: ShowEditor, tmp_path: Path, write_show) -> None:
    g = capture_gesture(editor.show, editor.rig, 0.5, 2.0, "my wiggle")
    assert set(g.parts) == {"jaw", "nod"}
    jaw = g.parts["jaw"]
    assert [k.t for k in jaw] == [0.0, 0.5, 1.5]
    b0, b1 = sample_keys(*editor.show.tracks[0].key_arrays(), np.array([0.5, 2.0]))
    assert jaw[0].v == 0.0 and jaw[-1].v == 0.0
    assert jaw[1].v == round(0.8 - (b0 + (b1 - b0) / 3), 4)
    folder = tmp_path / "gestures"
    path = save_gesture(g, folder)
    assert path.name == "my-wiggle.gesture"
    with pytest.raises(UserError, match="already exists"):
        save_gesture(g, folder)
    back = load_gesture(path)
    assert back.parts == g.parts and back.name == "my wiggle"
    lib, errors = gesture_library(editor.rig, folder)
    # Built-ins first, in their own order: a gesture of your own never changes what
    # "g enter" inserts (issue 11, bug 9); yours follow, the clipboard last.
    assert [g.name for g in lib] == ["nod", "shake", "tilt", "glare", "talk", "breathe", "my wiggle"] and not errors
    # Reused in another show: inserting it at 0.5 s on the same curve puts back the keys.
    other, rig = load_show(write_show(SHOW, name="other.show"))
    ed2 = ShowEditor(other, rig)
    ed2.insert_gesture(back, 0.5)
    keys = [(k.t, k.v) for k in ed2.show.tracks[0].keys]
    assert keys == [(0.0, 0.0), (0.5, round(b0, 4)), (1.0, 0.8), (2.0, 0.1), (3.0, 0.6)]
    # Elsewhere in an empty track it is the motion itself.
    ed2.insert_gesture(back, 4.0)
    assert [(k.t, k.v) for k in ed2.show.tracks[0].keys][-3:] == [(4.0, 0.6), (4.5, min(1.0, round(0.6 + jaw[1].v, 4))), (5.5, 0.6)]  # clamped to jaw 0..1


def test_bad_gesture_files_are_reported_not_fatal(tmp_path: Path) -> None:
    (tmp_path / "bad.gesture").write_text('format = "animatronic-gesture/1"\nname = "x"\n[parts]\nnod = [[0.5, 0.1], [0.2, 0.0]]\n')
    gs, errors = load_user_gestures(tmp_path)
    assert gs == [] and len(errors) == 1
    assert "bad.gesture" in str(errors[0]) and "not after the previous key" in str(errors[0]) and ":4:" in str(errors[0])


def test_capture_refuses_empty_spans(editor: ShowEditor) -> None:
    with pytest.raises(UserError, match="empty"):
        capture_gesture(editor.show, editor.rig, 2.0, 1.0, "x")
    with pytest.raises(UserError, match="no keyframes"):
        capture_gesture(editor.show, editor.rig, 4.0, 5.0, "x")


# -- recovery ---------------------------------------------------------------------------------------


def test_recovery_file_round_trip(editor: ShowEditor) -> None:
    path = editor.show.path
    assert read_recovery(path, editor.rig) is None
    editor.add_key(0, 0.5, 0.9)
    rp = write_recovery(editor.show, path)
    assert rp == recovery_path(path) and rp.name == ".t.show.recovery"
    rec = read_recovery(path, editor.rig)
    assert rec is not None and rec.same_base
    assert rec.show.tracks == editor.show.tracks and rec.show.path == path
    path.write_text(path.read_text() + "\n# changed\n")
    assert not read_recovery(path, editor.rig).same_base
    discard_recovery(path)
    assert not rp.exists()
    discard_recovery(path)  # no error when it is gone


def test_unreadable_recovery_file_is_left_alone(editor: ShowEditor) -> None:
    rp = recovery_path(editor.show.path)
    rp.write_text("not toml [")
    assert read_recovery(editor.show.path, editor.rig) is None
    assert rp.exists()


# -- waveform, drawing ---------------------------------------------------------------------------------


def test_envelope_min_max_per_column(tmp_path: Path) -> None:
    sr = 8000
    y = np.zeros(sr * 3, np.float32)
    y[sr : sr + 800] = 0.9  # a 0.1 s pulse at 1.0 s
    y[2 * sr + 5] = -0.7  # a single-sample click at 2.0006 s
    p = tmp_path / "a.wav"
    sf.write(p, y, sr, subtype="FLOAT")
    env = read_envelope(p, block_seconds=0.37)  # blocks that do not divide the file
    assert env.samplerate == sr and env.duration == 3.0 and abs(env.peak - 0.9) < 1e-6
    for n in (6, 30, 300, 3000):  # coarse to finer than a bin
        lo, hi = env.columns(0.0, 3.0 / n, n)
        col = int(1.05 * n / 3.0)
        assert hi[col] == pytest.approx(0.9, abs=1e-6)
        assert lo[int(2.0006 * n / 3.0)] == pytest.approx(-0.7, abs=1e-6)
        assert hi[0] == 0.0
    lo, hi = env.columns(2.9, 0.05, 4)  # past the end
    assert np.isnan(lo[-1]) and not np.isnan(lo[0])


def test_key_envelope_is_exact_when_zoomed_out() -> None:
    t = np.arange(0, 3600, 0.1)
    v = np.where(np.arange(len(t)) % 2 == 0, 0.0, 1.0)
    v[12345] = 0.25
    e = np.zeros(len(t), np.int8) + 1  # linear
    edges = np.linspace(0, 3600, 201)  # 18 s per column: keys are much denser than columns
    lo, hi = key_envelope(KeyCurve(t, v, e), edges)
    assert np.all(hi == 1.0) and np.all(lo == 0.0)
    lo, hi = span_envelope(np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.0, 0.0]), np.array([0.5, 1.5]), np.array([2.0, -1.0]))
    assert list(lo) == [0.0, -1.0] and list(hi) == [2.0, 0.0]


def test_key_curve_samples_like_the_renderer() -> None:
    rng = np.random.default_rng(3)
    tk = np.cumsum(rng.uniform(0.05, 1.0, 200))
    vk = rng.uniform(-1, 1, 200)
    ek = rng.integers(0, 5, 200).astype(np.int8)
    t = np.sort(rng.uniform(-1, tk[-1] + 1, 5000))
    assert np.allclose(KeyCurve(tk, vk, ek).at(t), sample_keys(tk, vk, ek, t), rtol=0, atol=1e-12)
    # The envelope over spans holds every sample in them.
    edges = np.linspace(0, tk[-1], 101)
    lo, hi = key_envelope(KeyCurve(tk, vk, ek), edges)
    fine = np.linspace(0, tk[-1], 100 * 50 + 1)
    vals = sample_keys(tk, vk, ek, fine)[:-1].reshape(100, 50)
    assert np.all(vals.min(axis=1) >= lo - 1e-12) and np.all(vals.max(axis=1) <= hi + 1e-12)


def test_braille_rows_draw_a_line_and_a_fill() -> None:
    flat = np.full(8, 0.5)
    rows = braille_rows(flat, flat, 0.0, 1.0, 2)
    assert len(rows) == 2 and all(len(r) == 4 for r in rows)
    assert rows[0] == "    " and set(rows[1]) == {"⠉"}  # dot row 4 of 0..7
    full = braille_rows(np.zeros(2), np.ones(2), 0.0, 1.0, 1)
    assert full == ["⣿"]
    gap = braille_rows(np.array([np.nan, 0.0]), np.array([np.nan, 0.0]), 0.0, 1.0, 1)
    assert gap == ["⢀"]


def test_ruler_labels() -> None:
    text, ticks = ruler_text(0, 60, 10.0, 30.0)
    assert text.startswith("|0 ") and "|1 " in text and ticks[:3] == [0, 10, 20]
    text, _ = ruler_text(3580 * 2, 50, 2.0, 3600.0)
    assert "|59:40" in text and "|1:00:00" in text
    assert format_time(59.96, step=0.1, clock=True) == "1:00.0"
    assert format_time(3723.5, step=0.5, clock=True) == "1:02:03.5"


# -- transport ---------------------------------------------------------------------------------------


def test_clock_transport_uses_the_clock_not_calls() -> None:
    now = [100.0]
    tr = ClockTransport(10.0, clock=lambda: now[0])
    tr.seek(2.0)
    tr.play()
    now[0] += 1.5
    assert tr.position() == 3.5 and tr.playing
    tr.pause()
    now[0] += 5
    assert tr.position() == 3.5 and not tr.playing
    tr.play()
    now[0] += 100
    assert tr.position() == 10.0 and not tr.playing  # stops at the end


def test_playback_transport_follows_the_audio_clock(tmp_path: Path) -> None:
    from animatronic.show import Show

    sr = 16000
    p = tmp_path / "tone.wav"
    sf.write(p, (0.2 * np.sin(np.arange(sr) * 0.1)).astype(np.float32), sr)
    show = Show(audio="tone.wav", path=tmp_path / "t.show")
    tr = PlaybackTransport(show, 1.0, device="null")
    try:
        assert tr.description.startswith("audio: Null")
        tr.seek(0.2)
        t0 = time.monotonic()
        tr.play()
        time.sleep(0.4)
        pos, wall = tr.position(), time.monotonic() - t0
        # The null device pulls in real time: the position advances with the wall clock
        # (less the device's start-up and buffer lead), from where we seeked.
        assert 0.2 + wall - 0.25 < pos <= 0.2 + wall + 0.01
        tr.pause()
        p1 = tr.position()
        time.sleep(0.1)
        assert tr.position() == p1
        tr.seek(0.95)
        tr.play()
        time.sleep(0.4)
        assert not tr.playing and tr.position() == 1.0
    finally:
        tr.close()
