"""The regions file: where to measure motion in a video.

A TOML file with one table per region, in the order the tables are printed::

    format = "animatronic-regions/1"   # optional
    size = [640, 480]                  # optional: the frame size the boxes are drawn for
    [background]                       # optional: a still, textured part of the scene
    box = [8, 8, 90, 464]              #   whose motion is the camera's
    [regions.M]
    box = [280, 300, 80, 40]           # x, y, width, height in pixels (x right, y down)
    string = "e"                       # optional: the string that drives it (for lag)
    label = "mouth"                    # optional: a longer name for pictures
    component = "vy"                   # optional: the component the lag uses

When ``size`` differs from the video's frame size, boxes are scaled to the video.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from animatronic.errors import UserError
from animatronic.fileio import read_user_text
from animatronic.validate import Reader, parse_toml

__all__ = ["Box", "Region", "Regions", "load_regions", "loads_regions", "dumps_regions", "COMPONENTS", "REGIONS_FORMAT"]

REGIONS_FORMAT = "animatronic-regions/1"
#: Motion components of a region signal: signed image axes (x right, y down) and speed.
COMPONENTS: tuple[str, ...] = ("vy", "vx", "magnitude")

_TOP_KEYS = ["format", "size", "background", "regions"]
_REGION_KEYS = ["box", "string", "label", "component"]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in pixels: columns ``x .. x+w-1``, rows ``y .. y+h-1``."""

    x: int
    y: int
    w: int
    h: int

    def as_list(self) -> list[int]:
        return [self.x, self.y, self.w, self.h]

    def inside(self, width: int, height: int) -> bool:
        return self.x >= 0 and self.y >= 0 and self.x + self.w <= width and self.y + self.h <= height

    def scaled(self, sx: float, sy: float) -> "Box":
        x0, y0 = round(self.x * sx), round(self.y * sy)
        x1, y1 = round((self.x + self.w) * sx), round((self.y + self.h) * sy)
        return Box(x0, y0, max(x1 - x0, 1), max(y1 - y0, 1))


@dataclass(frozen=True)
class Region:
    name: str
    box: Box
    string: str | None = None
    label: str = ""
    component: str | None = None
    #: Line of its ``box`` in the regions file (for messages).
    line: int | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Regions:
    """A loaded regions file.

    Attributes
    ----------
    regions : tuple of Region
        In file order.
    background : Box or None
        Where to measure the camera's motion; None means "the frame outside the regions".
    size : (int, int) or None
        Frame size the boxes were drawn for.
    path : Path or None
    """

    regions: tuple[Region, ...]
    background: Box | None = None
    size: tuple[int, int] | None = None
    path: Path | None = field(default=None, compare=False)

    @property
    def names(self) -> list[str]:
        return [r.name for r in self.regions]

    def __len__(self) -> int:
        return len(self.regions)

    def fit_to(self, width: int, height: int) -> tuple["Regions", str | None]:
        """Boxes for a ``width × height`` video: scaled from ``size`` if it differs, then checked.

        Returns
        -------
        regions : Regions
        note : str or None
            Says that boxes were scaled, if they were.

        Raises
        ------
        UserError
            A box (or the background box) reaches outside the frame.
        """
        out, note = self, None
        if self.size is not None and self.size != (width, height):
            sx, sy = width / self.size[0], height / self.size[1]
            out = replace(
                self,
                regions=tuple(replace(r, box=r.box.scaled(sx, sy)) for r in self.regions),
                background=self.background.scaled(sx, sy) if self.background else None,
                size=(width, height),
            )
            note = f"regions drawn for {self.size[0]}x{self.size[1]} scaled to the video's {width}x{height}"
        for r in out.regions:
            if not r.box.inside(width, height):
                raise UserError(
                    f"box {r.box.as_list()} reaches outside the {width}x{height} frame", file=self.path,
                    where=f"regions.{r.name}.box", line=r.line,
                )
        if out.background is not None and not out.background.inside(width, height):
            raise UserError(
                f"box {out.background.as_list()} reaches outside the {width}x{height} frame", file=self.path,
                where="background.box",
            )
        return out, note


def load_regions(path: str | os.PathLike[str]) -> Regions:
    """Load and validate a regions file.

    Raises
    ------
    UserError
        Missing or unreadable file, bad TOML, no regions, a bad box or key.
    """
    p = Path(path)
    return loads_regions(read_user_text(p, what="regions file"), file=p)


def loads_regions(text: str, *, file: str | os.PathLike[str] = "<regions>") -> Regions:
    """Parse and validate the text of a regions file (see :func:`load_regions`)."""
    data = parse_toml(text, file=file)
    r = Reader(data, file=file, text=text)
    r.check_keys((), data, _TOP_KEYS)
    if "format" in data:
        r.string(("format",), data["format"], choices=[REGIONS_FORMAT], what="format")
    size = None
    if "size" in data:
        vals = r.array(("size",), data["size"])
        if len(vals) != 2:
            raise r.error(("size",), f"expected [width, height], got {len(vals)} numbers")
        size = tuple(int(r.number(("size", i), v, lo=1, integer=True)) for i, v in enumerate(vals))
    background = None
    if "background" in data:
        bg = r.table(("background",), data["background"])
        r.check_keys(("background",), bg, ["box"], required=["box"])
        background = _box(r, ("background", "box"), bg["box"])
    if "regions" not in data:
        raise r.error((), "no [regions.NAME] tables: nothing to measure")
    table = r.table(("regions",), data["regions"])
    if not table:
        raise r.error(("regions",), "no regions: add at least one [regions.NAME] table with a box")
    regions = []
    for name, raw in table.items():
        path = ("regions", name)
        t = r.table(path, raw)
        r.check_keys(path, t, _REGION_KEYS, required=["box"])
        box = _box(r, path + ("box",), t["box"])
        string = r.string(path + ("string",), t["string"]) if "string" in t else None
        label = r.string(path + ("label",), t["label"]) if "label" in t else ""
        comp = r.string(path + ("component",), t["component"], choices=COMPONENTS, what="component") if "component" in t else None
        regions.append(Region(name=name, box=box, string=string, label=label, component=comp, line=r.line_of(path + ("box",))))
    return Regions(
        regions=tuple(regions), background=background, size=size,  # type: ignore[arg-type]
        path=Path(file) if not str(file).startswith("<") else None,
    )


def _box(r: Reader, path, raw) -> Box:
    vals = r.array(path, raw)
    if len(vals) != 4:
        raise r.error(path, f"expected [x, y, width, height], got {len(vals)} numbers")
    x, y = (int(r.number(path + (i,), vals[i], lo=0, integer=True)) for i in (0, 1))
    w, h = (int(r.number(path + (i,), vals[i], lo=0, lo_open=True, integer=True)) for i in (2, 3))
    return Box(x, y, w, h)


def dumps_regions(regions: Regions, *, header: str = "") -> str:
    """The text of a regions file (with ``header`` as leading comment lines)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines.append(f'format = "{REGIONS_FORMAT}"')
    if regions.size:
        lines.append(f"size = [{regions.size[0]}, {regions.size[1]}]")
    if regions.background:
        lines += ["", "# a still, textured part of the scene: its motion is the camera's", "[background]",
                  f"box = {regions.background.as_list()}"]
    for reg in regions.regions:
        lines += ["", f"[regions.{reg.name}]", f"box = {reg.box.as_list()}"]
        if reg.string:
            lines.append(f'string = "{reg.string}"')
        if reg.label:
            lines.append(f'label = "{reg.label}"')
        if reg.component:
            lines.append(f'component = "{reg.component}"')
    return "\n".join(lines) + "\n"
