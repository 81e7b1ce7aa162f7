"""Entry point of the ``aom`` console script.

Each command lives in its own module with ``register(subparsers)``, which adds a parser and
sets ``func`` to a ``run(args) -> int``. Errors of our own (:class:`AomError`) become one line
on stderr and exit status 2; nothing else is caught.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from typing import Optional, Sequence

from aom_torch import __version__
from aom_torch.core.errors import AomError

_WRITE_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT}

COMMANDS = ("demo", "sim", "map", "stairs", "segment", "query", "diff", "report", "train", "export")


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = argparse.ArgumentParser(
        prog="aom",
        description="Attributed object maps from RGB-D streams: build, query and draw a map of "
        "localized, attributed objects (Delmerico 2013).",
    )
    parser.add_argument("--version", action="version", version=f"aom_torch {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"aom_torch.cli.{name}_cmd").register(sub)
    return parser


# commands that run a frame loop for minutes or hours
_LONG_RUNNING = {"map", "demo", "reprocess"}


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in _LONG_RUNNING and os.environ.get("AOM_MALLOC_TUNE", "1") != "0":
        from aom_torch.core.memory import tune_allocator

        tune_allocator()   # flat RSS over long runs (aom_torch.core.memory); AOM_MALLOC_TUNE=0 turns it off
    try:
        return int(args.func(args) or 0)
    except AomError as exc:
        print(f"aom {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:  # an optional package (torch in the robot runtime, an extra)
        from aom_torch.core.optional import missing_package_message

        msg = missing_package_message(exc)
        if msg is None:
            raise
        print(f"aom {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output we cannot write: full disk, read-only folder, no permission
        if exc.errno not in _WRITE_ERRNOS:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"aom {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"aom {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
