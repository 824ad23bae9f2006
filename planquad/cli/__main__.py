"""`python -m planquad.cli`: the planquad command."""

from planquad.cli.app import console

console()
