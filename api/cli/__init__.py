"""The ``transient`` command line (SPEC §5): one module per command group."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import (
    db,
    demo,
    detect,
    evaluate,
    fit,
    jobs,
    keys,
    models,
    remote,
    serve,
    simulate,
    train,
    webhooks,
    worker,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="transient",
        description="Train, evaluate and run detectors of contact-force transients.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (demo, simulate, fit, train, detect, evaluate, serve, worker, db, keys, remote,
                   jobs, models, webhooks):
        module.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``transient`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except UserError as exc:
        print(f"transient {args.command}: error: {exc}", file=sys.stderr)
        return 2


class UserError(Exception):
    """A problem with the user's input, reported in one line without a traceback."""


def open_bundle(path):
    """``(detector, manifest)`` of the bundle at ``path``, or a :class:`UserError` naming it
    (``transient detect`` and ``transient evaluate``)."""
    from core.bundle import BundleError, read_bundle

    try:
        return read_bundle(path)
    except (OSError, BundleError) as exc:
        raise UserError(f"{path}: {exc}") from None


if __name__ == "__main__":
    raise SystemExit(main())
