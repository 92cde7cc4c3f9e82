"""``tune``: per-string leads from an ``analyse`` report, and the loop closed end to end
(simulate with a delay → analyse → tune --write → simulate the tuned show → analyse)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from animatronic.cli import main
from animatronic.errors import UserError
from animatronic.rig import load_rig
from animatronic.show import load_show
from animatronic.tune import MIN_R, plan_tune

ROOT = Path(__file__).resolve().parent.parent
RIG = load_rig("head")
FRAME_MS = 1000 / 30


def _report(tmp_path: Path, lag: dict, **extra) -> Path:
    d = tmp_path / "rep"
    d.mkdir(exist_ok=True)
    data = {"format": "animatronic-video-report/1", "video": "v.mp4", "fps": 30.0, "show": "t.show", "lag": lag, **extra}
    (d / "report.json").write_text(json.dumps(data))
    return d


def _lag(string: str, lag_ms: float | None, r: float | None, at_limit: bool = False) -> dict:
    return {"string": string, "component": "vy", "lag_ms": lag_ms, "r": r, "at_limit": at_limit}


SHOW = """
    format = "animatronic-show/1"
    rig = "head"
    duration = 2.0

    [bus]
    lead_ms = {bus}

    # the chin: measured on video
    [channels.e]
    id = 5
    lead_ms = {e}
    """


def _plan(write_show, tmp_path, lag, bus=0.0, e=0.0, **extra):
    p = write_show(SHOW.format(bus=bus, e=e))
    show, rig = load_show(p)
    d = _report(tmp_path, lag, **extra)
    from animatronic.tune import load_report

    rep, data = load_report(d)
    return plan_tune(show, rig, rep, data)


def test_a_trusted_lag_becomes_the_lead_and_the_rest_are_left_alone(write_show, tmp_path) -> None:
    plan = _plan(write_show, tmp_path, {
        "M": _lag("e", 120.4, 0.99), "F": _lag("b", 80.0, 0.95), "LE": _lag("c", 47.0, 0.6),
        "RE": _lag("d", 999.0, 0.9, at_limit=True), "N": _lag("a", None, None),
    }, leads_ms={"bus": 0.0, "e": 0.0})
    by = {s.string: s for s in plan.strings}
    assert by["e"].new_lead_ms == 120.0 and by["b"].new_lead_ms == 80.0
    assert by["c"].new_lead_ms is None and f"< {MIN_R}" in by["c"].reason
    assert by["d"].new_lead_ms is None and "search limit" in by["d"].reason
    assert by["a"].new_lead_ms is None and "no motion" in by["a"].reason
    assert [s.string for s in plan.changes()] == ["b", "e"]


def test_the_lead_the_video_was_made_with_counts_once(write_show, tmp_path) -> None:
    # The video was made with e led by 100 ms and measured a residual 20 ms: the lead is 120,
    # whether the show still has 100 or was tuned to 120 since (no double counting).
    for now in (100.0, 120.0):
        plan = _plan(write_show, tmp_path, {"M": _lag("e", 20.0, 0.99)}, e=now, leads_ms={"bus": 0.0, "e": 100.0})
        assert plan.strings[0].new_lead_ms == 120.0
    # the bus lead went up by 60 ms since the video: the channel needs 60 ms less
    plan = _plan(write_show, tmp_path, {"M": _lag("e", 20.0, 0.99)}, bus=60.0, e=100.0, leads_ms={"bus": 0.0, "e": 100.0})
    assert plan.strings[0].new_lead_ms == 60.0
    # an older report without leads: the show's leads now are taken
    plan = _plan(write_show, tmp_path, {"M": _lag("e", 20.0, 0.99)}, e=100.0)
    assert plan.strings[0].new_lead_ms == 120.0 and any("older report" in n for n in plan.notes)


def test_a_residual_within_half_a_frame_is_left_as_it_is(write_show, tmp_path) -> None:
    # 30 fps: half a frame is 16.7 ms
    plan = _plan(write_show, tmp_path, {"M": _lag("e", -14.2, 0.99), "F": _lag("b", 17.5, 0.99)}, e=119.0,
                 leads_ms={"bus": 0.0, "e": 119.0})
    by = {s.string: s for s in plan.strings}
    assert by["e"].new_lead_ms == 119.0 and by["b"].new_lead_ms == 18.0
    assert [s.string for s in plan.changes()] == ["b"]


def test_of_several_regions_on_a_string_the_best_measured_counts(write_show, tmp_path) -> None:
    plan = _plan(write_show, tmp_path, {"C": _lag("e", 60.0, 0.82), "M": _lag("e", 100.0, 0.99)})
    assert plan.strings[0].region == "M" and plan.strings[0].new_lead_ms == 100.0


def test_a_lead_beyond_the_limit_is_refused(write_show, tmp_path) -> None:
    plan = _plan(write_show, tmp_path, {"M": _lag("e", 400.0, 0.99)}, e=900.0, leads_ms={"bus": 0.0, "e": 900.0})
    assert plan.strings[0].new_lead_ms is None and "beyond" in plan.strings[0].reason


def test_a_report_of_another_robot_is_refused(write_show, tmp_path) -> None:
    with pytest.raises(UserError, match="string.s. x, y, which rig 'head'"):
        _plan(write_show, tmp_path, {"HD": _lag("x", 20.0, 0.99), "BK": _lag("y", 20.0, 0.99)})


@pytest.mark.parametrize(("make", "expect"), [
    (lambda d: None, "not found"),
    (lambda d: d.mkdir(), "no report.json in folder"),
    (lambda d: (d.mkdir(), (d / "report.json").write_text("{oops")), "not a JSON report"),
    (lambda d: (d.mkdir(), (d / "report.json").write_text('{"format": "other/1"}')), "not an 'animatronic analyse' report"),
    (lambda d: (d.mkdir(), (d / "report.json").write_text(
        '{"format": "animatronic-video-report/1", "fps": 30, "regions": {}}')), "analysed without --show"),
    (lambda d: (d.mkdir(), (d / "report.json").write_text(
        '{"format": "animatronic-video-report/1", "fps": 30, "lag": {"M": {"string": "e", "lag_ms": "x"}}}')),
     "lag.M.lag_ms: expected a number"),
    (lambda d: (d.mkdir(), (d / "report.json").write_text(
        '{"format": "animatronic-video-report/1", "fps": 30, "lag": {"M": {"string": "x", "lag_ms": 1, "r": 1}}}')),
     "another robot"),
])
def test_bad_reports_are_one_line_exit_2(write_show, tmp_path, capsys, make, expect) -> None:
    p = write_show(SHOW.format(bus=0.0, e=0.0))
    before = p.read_bytes()
    d = tmp_path / "bad"
    make(d)
    assert main(["tune", str(p), "--from", str(d), "--write"]) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert p.read_bytes() == before


def test_a_bad_show_is_one_line_exit_2(tmp_path, capsys) -> None:
    d = _report(tmp_path, {"M": _lag("e", 20.0, 0.99)})
    assert main(["tune", str(tmp_path / "nope.show"), "--from", str(d)]) == 2
    assert "nope.show" in capsys.readouterr().err


def _simulate(show: Path, out: Path, *extra: str) -> Path:
    assert main(["simulate", str(show), "-o", str(out), "--size", "320x240", "-q", *extra]) == 0
    return out


def _analyse(video: Path, show: Path, out: Path) -> dict:
    assert main(["analyse", str(video), "--regions", str(video.with_name(video.stem + ".regions.toml")),
                 "--show", str(show), "-o", str(out), "--no-plots", "-q"]) == 0
    return json.loads((out / "report.json").read_text())


def test_the_loop_closes_on_a_short_show(motion_show, tmp_path, capsys) -> None:
    """simulate --delay-ms e=150,b=80 → analyse → tune --write → simulate → analyse:
    every trusted string within a frame of on time."""
    show = motion_show(duration=6.0, seed=3)
    show.write_text("# my show\n" + show.read_text())
    before = show.read_bytes()
    rep = _analyse(_simulate(show, tmp_path / "a.mkv", "--delay-ms", "e=150,b=80,a=80"), show, tmp_path / "ra")
    capsys.readouterr()
    assert main(["tune", str(show), "--from", str(tmp_path / "ra")]) == 0
    out = capsys.readouterr()
    assert "0 → 150" in out.out and "dry run" in out.err and show.read_bytes() == before
    assert main(["tune", str(show), "--from", str(tmp_path / "ra"), "--write"]) == 0
    tuned, _ = load_show(show)
    assert show.read_text().startswith("# my show")
    trusted = {e["string"] for e in rep["lag"].values() if e["r"] is not None and abs(e["r"]) >= MIN_R}
    assert "e" in trusted
    for s in trusted:
        lag = max((e for e in rep["lag"].values() if e["string"] == s), key=lambda e: abs(e["r"]))["lag_ms"]
        assert tuned.channels[s].lead_ms == round(lag)
    after = _analyse(_simulate(show, tmp_path / "b.mkv", "--delay-ms", "e=150,b=80,a=80"), show, tmp_path / "rb")
    assert after["leads_ms"]["e"] == tuned.channels["e"].lead_ms
    for name, e in after["lag"].items():
        if e["string"] in trusted and abs(e["r"]) >= MIN_R:
            assert abs(e["lag_ms"]) <= FRAME_MS, (name, e)
    # tuning again from the first report changes nothing (the lag is not added twice)
    assert main(["tune", str(show), "--from", str(tmp_path / "ra"), "--write"]) == 0
    assert "nothing to change" in capsys.readouterr().err


def test_the_gain_suggestion_follows_the_scale(motion_show, tmp_path, capsys) -> None:
    show = motion_show(duration=4.0, seed=5)
    _analyse(_simulate(show, tmp_path / "a.mkv", "--delay-ms", "100"), show, tmp_path / "ra")
    from animatronic.tune import load_report

    sh, rig = load_show(show)
    rep, data = load_report(tmp_path / "ra")
    plan = plan_tune(sh, rig, rep, data, px_per_mm=1.0)
    e = next(s for s in plan.strings if s.string == "e")
    assert e.response is not None and e.response > 0  # the chin goes down as e pulls
    # the simulator's mouth box moves ≈ 1.6 × its px/mm at this size (320x240: 206 px / 150 mm)
    scale = 0.86 * 240 / 150
    assert 1.2 * scale < e.response < 1.8 * scale
    plan2 = plan_tune(sh, rig, rep, data, px_per_mm=2.0)
    e2 = next(s for s in plan2.strings if s.string == "e")
    assert e2.gain == pytest.approx(2 * e.gain, rel=0.02)
    capsys.readouterr()
    assert main(["tune", str(show), "--from", str(tmp_path / "ra"), "--px-per-mm", f"{scale:.3f}"]) == 0
    assert "gain" in capsys.readouterr().out


@pytest.mark.slow
def test_the_loop_closes_on_the_face_demo(tmp_path, capsys) -> None:
    """The README's run: face_demo, one delay for all strings, 640x480."""
    for f in (ROOT / "shows").glob("face_demo*"):
        shutil.copy(f, tmp_path / f.name)
    show = tmp_path / "face_demo.show"
    a = tmp_path / "a.mp4"
    assert main(["simulate", str(show), "-o", str(a), "--delay-ms", "120", "-q"]) == 0
    rep = _analyse(a, show, tmp_path / "ra")
    assert main(["tune", str(show), "--from", str(tmp_path / "ra"), "--write", "-q"]) == 0
    b = tmp_path / "b.mp4"
    assert main(["simulate", str(show), "-o", str(b), "--delay-ms", "120", "-q"]) == 0
    after = _analyse(b, show, tmp_path / "rb")
    trusted = {n for n, e in rep["lag"].items() if abs(e["r"]) >= MIN_R}
    assert {"M", "F"} <= trusted
    for n in trusted:
        assert abs(after["lag"][n]["lag_ms"]) <= FRAME_MS
    assert np.isfinite([after["lag"][n]["lag_ms"] for n in trusted]).all()


def test_analyse_tune_prints_the_plan_and_writes_nothing(motion_show, tmp_path, capsys) -> None:
    show = motion_show(duration=4.0, seed=7)
    before = show.read_bytes()
    video = _simulate(show, tmp_path / "a.mkv", "--delay-ms", "100")
    regions = str(video.with_name("a.regions.toml"))
    capsys.readouterr()
    assert main(["analyse", str(video), "--regions", regions, "--show", str(show), "-o", str(tmp_path / "r"),
                 "--no-plots", "--tune"]) == 0
    out = capsys.readouterr()
    row = next(line for line in out.out.splitlines() if line.startswith("e "))
    assert "0 → " in row and abs(float(row.split("→")[1].split()[0]) - 100) <= FRAME_MS
    assert "to set these leads: animatronic tune" in out.err and show.read_bytes() == before
    # --tune without a show is refused before any work
    assert main(["analyse", str(video), "--regions", regions, "-o", str(tmp_path / "r2"), "--tune"]) == 2
    assert "--tune needs --show" in capsys.readouterr().err and not (tmp_path / "r2").exists()


def test_like_gives_a_string_the_lag_of_another(write_show, tmp_path) -> None:
    p = write_show(SHOW.format(bus=0.0, e=0.0))
    show, rig = load_show(p)
    from animatronic.tune import load_report

    rep, data = load_report(_report(tmp_path, {"F": _lag("b", 118.7, 0.9), "LE": _lag("c", 60.0, 0.5)}))
    plan = plan_tune(show, rig, rep, data, like={"a": "b", "d": "c"})
    by = {s.string: s for s in plan.strings}
    assert [s.string for s in plan.strings] == ["a", "b", "c", "d"]  # rig order
    assert by["a"].new_lead_ms == 119.0 and by["a"].like == "b"
    assert by["d"].new_lead_ms is None and "like c, which is not tuned" in by["d"].reason
    with pytest.raises(UserError, match="'z' is not a string"):
        plan_tune(show, rig, rep, data, like={"z": "b"})


@pytest.mark.parametrize(("value", "expect"), [
    ("a", "expected A=B"), ("a=a", "cannot be like itself"), ("a=b,a=c", "'a' given twice"),
    ("a=b,b=e", "'b' is itself like 'e'"), ("z=b", "'z' is not a string"),
])
def test_bad_like_is_one_line_exit_2(write_show, tmp_path, capsys, value, expect) -> None:
    p = write_show(SHOW.format(bus=0.0, e=0.0))
    d = _report(tmp_path, {"F": _lag("b", 118.7, 0.9)})
    assert main(["tune", str(p), "--from", str(d), "--like", value, "--write"]) == 2
    err = capsys.readouterr().err
    assert expect in err and len(err.strip().splitlines()) == 1 and "lead_ms = 119" not in p.read_text()
