"""``aom query``: rank the objects of a map against a text query of classes and attributes."""

from __future__ import annotations

import argparse

from aom_torch.cli.common import NotBuiltError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "query", help='search a map: aom query DIR/map.db "shiny clear bottle"',
        description="Rank the objects of a map by how well their class and Object Attribute "
        "Descriptor match a text query such as 'shiny clear bottle' or 'wooden chair, not metal'.")
    p.add_argument("map", metavar="MAP", help="map.db (or map.json) of a mapping run")
    p.add_argument("text", metavar="TEXT", help="query: class and attribute words, 'not' negates")
    p.add_argument("--json", action="store_true", help="print JSON for programs")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    raise NotBuiltError("map queries are not built in this version yet")
