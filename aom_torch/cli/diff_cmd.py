"""``aom diff``: what changed between two mapping runs of one place."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "diff", help="compare two maps: aom diff A/map.db B/map.db",
        description="Compare two maps of the same place (two mapping runs, same world frame): objects "
        "removed (in A only), added (in B only), moved (matched, centre moved more than --move), with the "
        "distance, and whose attributes changed (an OAD value differs by more than --attr). Objects of a "
        "class are matched one to one by box-centre distance (Hungarian), at most --gate metres apart. "
        "A move must carry the object out of its old box; an unmatched object inside a box of its class in "
        "the other map is a fragment of that object (the reconstruction split it), listed but not counted.",
        epilog="example:  aom diff monday/map.db tuesday/map.db --json")
    p.add_argument("a", metavar="A", help="earlier map: map.db, map.json or its folder")
    p.add_argument("b", metavar="B", help="later map: map.db, map.json or its folder")
    p.add_argument("--gate", type=float, default=1.5, metavar="M",
                   help="farthest centre distance at which two objects can be the same one (default 1.5 m)")
    p.add_argument("--move", type=float, default=0.15, metavar="M",
                   help="a matched object that moved more than this moved (default 0.15 m)")
    p.add_argument("--attr", type=float, default=0.5, metavar="D",
                   help="an attribute whose OAD value changed by more than this changed (default 0.5)")
    p.add_argument("--no-box-test", action="store_true",
                   help="report every matched object farther than --move as moved, and every unmatched one "
                        "as added/removed, even when its centre lies inside the other run's box of that object")
    p.add_argument("--any-class-fragments", action="store_true",
                   help="also count an unmatched object inside a box 4x its volume of another class in the other "
                        "map as a fragment (merged there), not as added/removed")
    p.add_argument("--json", action="store_true", help="print JSON for programs instead of the table")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from aom_torch.apps.diff import diff_maps, diff_to_json, format_diff
    from aom_torch.apps.query import load_map_any

    a, b = load_map_any(args.a), load_map_any(args.b)
    d = diff_maps(a, b, gate=args.gate, move_threshold=args.move, attribute_threshold=args.attr,
                  box_test=not args.no_box_test, any_class_fragments=args.any_class_fragments)
    print(diff_to_json(d) if args.json else format_diff(d))
    return 0
