"""``aom query``: rank the objects of a map against a text query of classes and attributes."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "query", help='search a map: aom query DIR/map.db "shiny clear bottle"',
        description="Rank the objects of a map by how well their class and Object Attribute "
        "Descriptor match a text query such as 'shiny clear bottle' or 'wooden chair, not metal'. "
        "Words are class names (aliases: couch, tv, table, stairs...), attribute names of the map "
        "and their synonyms (wooden, metallic, transparent, grey...); 'not', 'no', 'non', 'without' "
        "negate the next word. Score: P(class) x product of OAD p (1 - p when negated), shown as the "
        "per-term geometric mean. An unknown word is an error that suggests close words "
        "(--lenient: ignore it with a warning).",
        epilog='examples:  aom query out/map.db "shiny clear bottle"   '
               'aom query out "chair not metal" --json   aom query out/map.json --vocabulary')
    p.add_argument("map", metavar="MAP", help="map.db or map.json of a mapping run, or the folder holding it")
    p.add_argument("text", metavar="TEXT", nargs="?", help="query: class and attribute words, 'not' negates")
    p.add_argument("--json", action="store_true", help="print JSON for programs instead of the table")
    p.add_argument("--top", type=int, default=10, metavar="N", help="show the best N objects (default 10; 0 = all)")
    p.add_argument("--lenient", action="store_true", help="ignore unknown words (with a warning) instead of failing")
    p.add_argument("--eps", type=float, default=0.01,
                   help="OAD noise: an attribute probability q counts as eps + (1 - 2 eps) q, within "
                        "[eps, 1 - eps] (default 0.01)")
    p.add_argument("--class-eps", type=float, default=0.001,
                   help="probability that an object of another class is the named one (default 0.001)")
    p.add_argument("--calibration", metavar="FILE", default=None,
                   help="per-attribute calibration of OAD values (YAML, e.g. "
                        "aom_torch/apps/query_calibration_sim.yaml; default: none, OAD values as they are)")
    p.add_argument("--vocabulary", action="store_true", help="list the accepted words of this map and exit")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from aom_torch.apps.query import (format_table, load_map_any, matches_to_json, search,
                                      vocabulary_words)
    from aom_torch.core.errors import InputError

    amap = load_map_any(args.map)
    if args.vocabulary:
        from aom_torch.config import Config

        names = amap.attribute_names or tuple(Config().general.attributes)
        for name, words in vocabulary_words(names).items():
            print(f"{name}: {', '.join(words)}")
        return 0
    if not args.text:
        raise InputError("TEXT: give a query such as \"shiny clear bottle\" (or --vocabulary)")
    if args.top < 0:
        raise InputError(f"--top must be >= 0, got {args.top}")
    query, matches = search(amap, args.text, lenient=args.lenient, top=args.top or None, eps=args.eps,
                            class_eps=args.class_eps, calibration=args.calibration)
    for w in query.ignored:
        print(f"aom query: warning: ignored unknown word {w!r}", file=sys.stderr)
    print(matches_to_json(query, matches) if args.json else format_table(query, matches))
    return 0
