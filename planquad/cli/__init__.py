"""The `planquad` command: argparse wiring and terminal text only (planquad.cli.app, .text)."""

from planquad.cli.app import console, main

__all__ = ["console", "main"]
