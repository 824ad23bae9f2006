"""The `planquad` command: argparse wiring and terminal text only (planquad.cli.app, .text)."""

from planquad.cli.app import main

__all__ = ["main"]
