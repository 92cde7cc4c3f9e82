"""The declarative schema and the one tomlkit writer: round trips, comments and number
style kept on every edit, defaults the file leaves out stay out, every key documented."""

from __future__ import annotations

import re
import textwrap
import tomllib
from pathlib import Path

import pytest

from animatronic.errors import UserError
from animatronic.show import Channel, Generator, Key, Show, Track, dumps_show, load_show, loads_show, save_show
from animatronic.show.file import TrackTextCache, show_to_dict, updated_text
from animatronic.show.generators import GENERATOR_SCHEMAS, params_table
from animatronic.show.model import Bus
from animatronic.show.schema import key_range, keys_table, limits, specs
from animatronic.show.writer import split_tracks

ROOT = Path(__file__).resolve().parent.parent

COMMENTED = textwrap.dedent(
    """\
    # My show: a header comment
    format = "animatronic-show/1"
    rig = "head"   # the paper's head
    rate = 100

    [channels.e]
    id = 5
    zero = 2048.0  # taut here
    min = 1984
    max = 2308.0

    # -- the mouth ----------------------------------------------------------
    [[tracks]]
    name = "talk"
    control = "jaw"
    keys = [
      [0.0, 0.0, "linear"],  # closed
      [0.5, 0.8, "linear"],  # open wide
      [1.0, 0.0, "linear"],
    ]

    # the nod track
    [[tracks]]
    name = "nod"
    control = "nod"
    keys = [[0.0, 0.0], [1.0, 0.5]]

    [[tracks]]
    name = "gen"
    control = "jaw"

    [tracks.generator]
    kind = "jaw"
    lead_ms = 150   # an integer in the file
    attack_ms = 20.0
    openness = { open = 0.9 }
    """
)


@pytest.fixture
def commented(tmp_path: Path) -> Path:
    p = tmp_path / "c.show"
    p.write_text(COMMENTED, encoding="utf-8")
    return p


def test_saving_an_unchanged_show_keeps_every_byte(commented: Path) -> None:
    show, _ = load_show(commented)
    save_show(show)
    assert commented.read_text(encoding="utf-8") == COMMENTED


def test_an_edit_changes_only_its_own_lines(commented: Path) -> None:
    show, _ = load_show(commented)
    show.tracks[1].gain = 0.5
    save_show(show)
    text = commented.read_text(encoding="utf-8")
    # The nod track got one new line (gain is not the default any more, so it is written;
    # tomlkit adds it at the end of its table); the rest is as it was.
    assert text == COMMENTED.replace('keys = [[0.0, 0.0], [1.0, 0.5]]\n', 'keys = [[0.0, 0.0], [1.0, 0.5]]\ngain = 0.5\n')
    again, _ = load_show(commented)
    assert again == show


def test_number_style_is_kept_where_values_change(commented: Path) -> None:
    show, _ = load_show(commented)
    gen = show.track("gen").generator
    assert gen.params["lead_ms"] == 150.0 and isinstance(gen.params["lead_ms"], float)
    gen.params["lead_ms"] = 160.0       # written as the file had it: an integer
    gen.params["attack_ms"] = 25        # a float in the file stays a float
    gen.params["release_ms"] = 40       # new: a number parameter is written as a float
    show.channels["e"].min = 1990.0     # 1984 was an integer
    show.channels["e"].zero = 2050.0    # 2048.0 was a float
    save_show(show)
    text = commented.read_text(encoding="utf-8")
    assert "lead_ms = 160   # an integer in the file\n" in text
    assert "attack_ms = 25.0\n" in text
    assert "release_ms = 40.0\n" in text
    assert "min = 1990\n" in text
    assert "zero = 2050.0  # taut here\n" in text
    gen.params["lead_ms"] = 162.5       # no longer a whole number: a float
    save_show(show)
    assert "lead_ms = 162.5   # an integer in the file\n" in commented.read_text(encoding="utf-8")


def test_comments_inside_a_key_array_survive_key_edits(commented: Path) -> None:
    show, _ = load_show(commented)
    talk = show.track("talk")
    talk.keys.insert(2, Key(0.75, 0.4, "smooth"))
    talk.keys[-1] = Key(1.2, 0.0, "linear")
    save_show(show)
    text = commented.read_text(encoding="utf-8")
    assert '[0.0, 0.0, "linear"],  # closed' in text
    assert '[0.5, 0.8, "linear"],  # open wide' in text
    assert '[0.75, 0.4, "smooth"],' in text and '[1.2, 0.0, "linear"],' in text
    assert "# -- the mouth" in text and "# the nod track" in text and "# My show" in text
    assert load_show(commented)[0] == show


def test_tracks_added_removed_and_reordered(commented: Path) -> None:
    show, _ = load_show(commented)
    talk, nod, gen = show.tracks
    show.tracks = [gen, talk, Track("brow", control="brow", keys=[Key(0.0, 0.2)])]
    save_show(show)
    text = commented.read_text(encoding="utf-8")
    again, _ = load_show(commented)
    assert again == show
    assert "# the nod track" not in text  # the comment above a track goes with it
    assert text.index("kind = \"jaw\"") < text.index("# -- the mouth") < text.index('name = "brow"')
    assert '  [0.5, 0.8, "linear"],  # open wide' in text


def test_head_edits_keep_comments_and_add_tables_before_the_tracks(commented: Path) -> None:
    show, _ = load_show(commented)
    show.title = "New title"
    show.channels["a"] = Channel("a", id=1, zero=2000.0, min=1900.0, max=2500.0)
    show.audio, show.audio_sha256 = "voice.wav", "ab" * 32
    save_show(show)
    text = commented.read_text(encoding="utf-8")
    assert text.startswith("# My show: a header comment\n")
    assert 'rig = "head"   # the paper\'s head\n' in text and "rate = 100\n" in text
    assert text.index("[channels.a]") < text.index("[[tracks]]")
    assert text.index("[audio]") < text.index("[[tracks]]")
    assert load_show(commented)[0] == show


def test_defaults_the_file_leaves_out_stay_out(tmp_path: Path) -> None:
    text = 'format = "animatronic-show/1"\nduration = 2.0\n\n[[tracks]]\nname = "j"\ncontrol = "jaw"\nkeys = [[0.0, 0.5]]\n'
    p = tmp_path / "short.show"
    p.write_text(text, encoding="utf-8")
    show, _ = load_show(p)
    show.tracks[0].keys.append(Key(1.0, 0.2, "smooth"))
    save_show(show)
    out = p.read_text(encoding="utf-8")
    assert "rate" not in out and "[bus]" not in out and "gain" not in out and "mute" not in out
    assert out.startswith('format = "animatronic-show/1"\nduration = 2.0\n\n[[tracks]]\n')
    assert load_show(p)[0] == show


def test_a_new_file_is_canonical_and_round_trips(tmp_path: Path) -> None:
    show = Show(title="t", duration=3.0, channels={"e": Channel("e", 5)})
    show.tracks = [
        Track("j", control="jaw", keys=[Key(0.0, 0.0, "linear"), Key(1.5, 1.0, "ease-in")]),
        Track("g", control="nod", generator=Generator("nod", {"amount": 0.3, "lead_ms": 100})),
        Track("chin", string="e", keys=[Key(0.0, 1.0)], gain=0.5, mute=True),
    ]
    p = save_show(show, tmp_path / "new.show")
    text = p.read_text(encoding="utf-8")
    assert text == dumps_show(show)
    assert "keys = [\n    [0.0, 0.0, \"linear\"],\n    [1.5, 1.0, \"ease-in\"],\n]\n" in text
    assert "lead_ms = 100.0\n" in text  # a number parameter given as an int is written as a float
    again, _ = load_show(p)
    assert again == show
    assert tomllib.loads(text) == show_to_dict(show)


def test_the_track_text_cache_gives_the_same_text() -> None:
    show, _ = load_show(ROOT / "shows" / "gestures.show")
    cache = TrackTextCache()
    assert cache.dumps(show) == dumps_show(show)
    show.tracks[1] = Track("other", control="nod", keys=[Key(0.0, 0.1)])
    assert cache.dumps(show) == dumps_show(show)


def test_a_nan_is_refused_and_the_file_kept(commented: Path) -> None:
    show, _ = load_show(commented)
    show.tracks[0].keys[1].v = float("nan")
    with pytest.raises(ValueError):
        save_show(show)
    assert commented.read_text(encoding="utf-8") == COMMENTED


def test_a_file_that_does_not_split_is_merged_whole(tmp_path: Path) -> None:
    # Tables after the tracks: the per-track fast path cannot be used.
    text = 'format = "animatronic-show/1"\n\n[[tracks]]\nname = "j"\ncontrol = "jaw"\n\n[channels.e]  # after\nid = 5\n'
    show, _ = loads_show(text)
    show.tracks[0].keys = [Key(0.0, 0.3)]
    out = updated_text(show, text)
    assert "[channels.e]  # after" in out
    assert loads_show(out)[0] == show


def test_split_moves_comments_above_a_header_into_its_part() -> None:
    head, parts = split_tracks(COMMENTED)
    assert head.endswith("max = 2308.0\n\n")
    assert parts[0].startswith("# -- the mouth") and parts[1].startswith("# the nod track")


def test_every_shipped_show_round_trips_through_the_writer() -> None:
    for p in sorted((ROOT / "shows").glob("*.show")):
        text = p.read_text(encoding="utf-8")
        show, _ = loads_show(text, file=p)
        assert updated_text(show, text) == text, p.name
        again, _ = loads_show(dumps_show(show), file=p)
        assert again == show, p.name


# -- the schema itself ------------------------------------------------------------------------


def test_key_range_is_the_loaders() -> None:
    from animatronic.rig import load_rig

    rig = load_rig("head")
    assert key_range(Track("n", control="nod"), rig) == (-1.0, 1.0)
    assert key_range(Track("j", control="jaw", generator=Generator("jaw")), rig) == (-1.0, 1.0)
    lo, hi = key_range(Track("e", string="e"), rig)
    with pytest.raises(UserError, match="outside the range"):
        loads_show(f'format = "animatronic-show/1"\n[[tracks]]\nname = "e"\nstring = "e"\nkeys = [[0.0, {hi + 0.01}]]\n')
    loads_show(f'format = "animatronic-show/1"\n[[tracks]]\nname = "e"\nstring = "e"\nkeys = [[0.0, {hi}]]\n')


def test_limits_come_from_the_field_metadata() -> None:
    assert limits(Show, "rate") == (1.0, 1000.0)
    assert limits(Channel, "id") == (0, 252)
    assert limits(Bus, "lead_ms") == (-1000, 1000)


def test_generator_parameter_errors_name_the_line_at_load() -> None:
    text = 'format = "animatronic-show/1"\n[[tracks]]\nname = "j"\ncontrol = "jaw"\n[tracks.generator]\nkind = "jaw"\nlead_ms = 5000\n'
    with pytest.raises(UserError) as e:
        loads_show(text, file="g.show")
    assert str(e.value) == "g.show:7: tracks[0].generator.lead_ms: 5000 is above the maximum 2000"


def _readme() -> str:
    return (ROOT / "README.md").read_text(encoding="utf-8")


def _between(text: str, name: str) -> str:
    m = re.search(rf"<!-- {name}: generated.*?-->\n(.*?)<!-- /{name} -->", text, re.S)
    assert m, f"README has no generated {name} table"
    return m.group(1)


def test_readme_table_of_keys_is_the_schemas() -> None:
    assert _between(_readme(), "show-keys") == keys_table(), "run: .venv/bin/python -m animatronic.show.docs --write"


def test_readme_table_of_generator_parameters_is_the_schemas() -> None:
    assert _between(_readme(), "generator-params") == params_table(), "run: .venv/bin/python -m animatronic.show.docs --write"


def test_every_key_and_parameter_has_help() -> None:
    for cls in (Show, Bus, Channel, Track):
        for fs in specs(cls):
            assert fs.spec.help, f"{cls.__name__}.{fs.attr} has no help"
            assert re.search(rf"`\[*([a-z.X\[\]]*\.)?{fs.key}(\.X)?\]*`", keys_table()), fs.key
    for g in GENERATOR_SCHEMAS.values():
        for p in g.params:
            assert f"`{p.name}`" in params_table()


def test_fast_key_rows_are_written_as_tomlkit_writes_them() -> None:
    import random

    import tomlkit

    from animatronic.show.writer import keys_array

    rng = random.Random(3)
    rows = [[rng.choice([0.0, 1.0, 1e-7, 123456.789, -0.25, rng.uniform(-5, 5)]), rng.uniform(-1, 1), rng.choice(["smooth", "ease-in", "step"])]
            for _ in range(200)] + [[1.5, 2.0]]
    slow = tomlkit.array().multiline(True)
    for r in rows:
        slow.append(r)
    assert keys_array(rows).as_string() == slow.as_string()


def test_a_save_that_reuses_the_loaded_data_writes_the_same_text(commented: Path) -> None:
    show, _ = load_show(commented)
    assert show.source is not None and show.source[0] == COMMENTED
    show.track("talk").keys[1] = Key(0.5, 0.7, "linear")
    show.title = "x"
    fast = updated_text(show, COMMENTED)
    show.source = None
    assert updated_text(show, COMMENTED) == fast
    # A file changed on disk since it was loaded is read again, not trusted.
    show2, _ = load_show(commented)
    other = COMMENTED.replace("rate = 100", "rate = 50")
    commented.write_text(other, encoding="utf-8")
    save_show(show2)
    assert "rate = 100\n" in commented.read_text(encoding="utf-8")  # the show's value, in the file's text
    assert "# My show" in commented.read_text(encoding="utf-8")


def test_regen_set_keeps_comments_and_number_style(tmp_path: Path) -> None:
    import numpy as np
    import soundfile as sf

    from animatronic.cli import main

    sr = 16000
    t = np.arange(2 * sr) / sr
    sf.write(tmp_path / "v.wav", (0.3 * np.sin(2 * np.pi * 150 * t) * (np.sin(2 * np.pi * 2 * t) > 0)).astype(np.float32), sr)
    text = textwrap.dedent(
        """\
        format = "animatronic-show/1"
        rig = "head"

        [audio]
        path = "v.wav"

        [[tracks]]
        name = "jaw"   # the mouth
        control = "jaw"

        [tracks.generator]
        kind = "jaw"
        lead_ms = 150   # an integer, as the user wrote it
        attack_ms = 20.0
        """
    )
    p = tmp_path / "r.show"
    p.write_text(text, encoding="utf-8")
    assert main(["regen", str(p), "--set", "lead_ms=120", "--set", "attack_ms=25", "-q"]) == 0
    out = p.read_text(encoding="utf-8")
    assert 'name = "jaw"   # the mouth\n' in out
    assert "lead_ms = 120   # an integer, as the user wrote it\n" in out
    assert "attack_ms = 25.0\n" in out
    assert "sha256 = " in out  # regen records the audio's hash
