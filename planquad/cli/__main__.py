"""`python -m planquad.cli`: the planquad command."""

import sys

from planquad.cli.app import main

sys.exit(main())
