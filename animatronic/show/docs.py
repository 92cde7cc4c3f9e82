"""The README's generated tables: every show-file key and every generator parameter.

    .venv/bin/python -m animatronic.show.docs            # print both tables
    .venv/bin/python -m animatronic.show.docs --write    # update README.md in place

The tables sit between ``<!-- show-keys: generated ... -->`` / ``<!-- /show-keys -->``
and ``<!-- generator-params: ... -->`` / ``<!-- /generator-params -->``; a test checks
that the README holds exactly what the schema gives.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from animatronic.show.generators import params_table
from animatronic.show.schema import keys_table

__all__ = ["TABLES", "update_readme"]

TABLES = {"show-keys": keys_table, "generator-params": params_table}


def update_readme(text: str) -> str:
    """``text`` with each generated table replaced by the schema's."""
    for name, make in TABLES.items():
        pat = re.compile(rf"(<!-- {name}: generated.*?-->\n)(.*?)(<!-- /{name} -->)", re.S)
        if not pat.search(text):
            raise SystemExit(f"README has no <!-- {name}: generated ... --> block")
        table = make()

        def put(m: re.Match[str], table: str = table) -> str:
            return m.group(1) + table + m.group(3)

        text = pat.sub(put, text)
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help="update README.md (next to the package) in place")
    ap.add_argument("--readme", type=Path, default=Path(__file__).resolve().parents[2] / "README.md")
    args = ap.parse_args()
    if args.write:
        old = args.readme.read_text(encoding="utf-8")
        new = update_readme(old)
        if new != old:
            args.readme.write_text(new, encoding="utf-8")
        print(f"{args.readme}: {'updated' if new != old else 'up to date'}")
    else:
        for make in TABLES.values():
            print(make())


if __name__ == "__main__":
    main()
