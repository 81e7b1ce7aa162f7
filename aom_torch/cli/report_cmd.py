"""``aom report``: not built yet."""

from __future__ import annotations

import argparse

from aom_torch.cli.common import NotBuiltError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("report", help="(not built yet)",
        description="Write a self-contained HTML report of a mapping run: objects table, top-down map, OAD bar plots, attribute convergence, stairway views and a crop of each object. aom report DIR")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    raise NotBuiltError("aom report is not built in this version yet")
