"""The command line shared by the trade-study scripts in studies/."""

from __future__ import annotations

import argparse


def parser(doc: str, quick: str) -> argparse.ArgumentParser:
    """``--out DIR``, ``--plot PNG``, ``--quick`` (help: ``quick``), ``--workers N``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--out", help="write the study's output set here")
    ap.add_argument("--plot", help="write the study's figure (PNG) here")
    ap.add_argument("--quick", action="store_true", help=quick)
    ap.add_argument("--workers", type=int, default=None, help="local worker processes")
    return ap


def finish(args, result, plot) -> None:
    """Write the figure if ``--plot`` asked for it."""
    if args.plot:
        plot(result, args.plot)
        print(f"wrote {args.plot}")
