"""Rigs: the built-in head, the bunny rig file, mixing matrices, the paper's spring model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from animatronic.errors import UserError
from animatronic.rig import builtin_rigs, load_rig, parse_rig

ROOT = Path(__file__).resolve().parent.parent


def test_head_rig_matches_the_paper() -> None:
    rig = load_rig("head")
    assert rig.string_ids == list("abcdefghi")
    assert set(rig.controls) == {"jaw", "nod", "tilt", "turn", "brow", "breath"}
    c = rig.controls
    assert (c["jaw"].lo, c["jaw"].hi) == (0.0, 1.0)
    for name in ("nod", "tilt", "turn"):
        assert (c[name].lo, c[name].hi) == (-1.0, 1.0)
    assert (c["brow"].lo, c["brow"].hi) == (0.0, 1.0) and (c["breath"].lo, c["breath"].hi) == (0.0, 1.0)
    # DESIGN.md: e is the chin (talk), a+b the forehead, c/d ears, f,i clockwise, g,h counter-clockwise.
    assert c["jaw"].strings == ["e"]
    assert set(c["brow"].positive) == {"a", "b"}
    assert set(c["nod"].positive) | set(c["nod"].negative) == {"a", "b"}
    assert set(c["tilt"].positive) | set(c["tilt"].negative) == {"c", "d"}
    assert set(c["turn"].positive) == {"f", "i"} and set(c["turn"].negative) == {"g", "h"}
    # Talking motion is small: under 3 mm of string travel.
    assert rig.strings["e"].travel_mm <= 3.0
    assert "head" in builtin_rigs()


def test_bunny_rig_and_table1_forces() -> None:
    rig = load_rig(str(ROOT / "shows" / "bunny.rig"))
    assert rig.string_ids == list("abcdefgh")
    k = [rig.strings[s].stiffness_n_per_mm for s in "abcf"]
    assert k == [0.05, 0.86, 0.30, 2.0]
    # Table 1, first row: ΔF = k1 × |Z1| for the three motions (c), (d), (e): 0.27, 0.67, 0.17 N.
    z1 = np.array([5.5, 13.5, 3.5])
    pulls = np.zeros((3, 8))
    pulls[:, 0] = z1
    f = rig.tension(pulls)[:, 0]
    np.testing.assert_allclose(f, [0.275, 0.675, 0.175])
    np.testing.assert_allclose(np.round(f, 2), [0.28, 0.68, 0.18], atol=0.011)


def test_rig_file_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="format"):
        parse_rig('format = "x"\n[strings.a]\ntravel_mm=1\nstiffness_n_per_mm=1\nmax_force_n=1\nmax_speed_mm_s=1\n', file="r.rig")
    base = 'format = "animatronic-rig/1"\n[strings.a]\ntravel_mm=1\nstiffness_n_per_mm=1\nmax_force_n=1\nmax_speed_mm_s=1\n'
    with pytest.raises(UserError, match="unknown string 'b'") as info:
        parse_rig(base + '[controls.x]\nrange=[0.0,1.0]\npositive={b=1.0}\n', file="r.rig")
    assert info.value.where == "controls.x.positive.b"
    with pytest.raises(UserError, match="no negative side"):
        parse_rig(base + '[controls.x]\nrange=[0.0,1.0]\nnegative={a=1.0}\n', file="r.rig")
    with pytest.raises(UserError, match="did you mean 'travel_mm'"):
        parse_rig(base.replace("travel_mm", "travel"), file="r.rig")
    with pytest.raises(UserError, match="unknown rig 'hed'; did you mean 'head'"):
        load_rig("hed")
