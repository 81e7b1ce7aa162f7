"""``aom diff``: not built yet."""

from __future__ import annotations

import argparse

from aom_torch.cli.common import NotBuiltError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("diff", help="(not built yet)",
        description="Compare two maps of the same place (two mapping runs): objects added, removed, moved (with the distance) and whose attributes changed. aom diff A/map.db B/map.db")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    raise NotBuiltError("aom diff is not built in this version yet")
