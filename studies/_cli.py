"""The study scripts' one argument convention.

Every script in ``studies/`` runs as::

    python studies/<name>.py [--out DIR] [--fast] [script options]

``--out DIR``
    where the script writes its files (figures, tables), created if missing;
    default ``docs/img``, the figures the documentation shows.  A script
    replaces its own files of the same name there and prints each path.
``--fast``
    a quick, smaller version (fewer models or points, a shorter run) that
    exercises the same code: the test suite runs every script this way.

Numbers are printed as plain numbers (:func:`plain`), not as numpy reprs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

__all__ = ["parser", "parse", "plain", "DOCS_IMG"]

DOCS_IMG = Path(__file__).resolve().parents[1] / "docs" / "img"


def parser(doc: str) -> argparse.ArgumentParser:
    """The common parser (``--out``, ``--fast``); add script options to it."""
    ap = argparse.ArgumentParser(
        description=doc.strip().splitlines()[0],
        epilog="See studies/_cli.py for the convention all study scripts share.",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=DOCS_IMG,
        metavar="DIR",
        help=f"output folder, created if missing (default: {DOCS_IMG})",
    )
    ap.add_argument("--fast", action="store_true", help="a quick, smaller run (used by the tests)")
    return ap


def parse(doc: str, argv=None, ap: argparse.ArgumentParser | None = None):
    """Parse ``argv`` and make the output folder."""
    args = (ap or parser(doc)).parse_args(argv)
    if args.out.exists() and not args.out.is_dir():
        raise SystemExit(f"--out {args.out} exists and is not a folder")
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def plain(obj):
    """Nested results with numpy scalars/arrays as plain Python numbers (for print)."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(plain(v) for v in obj)
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
