"""Text for matplotlib from files and arguments: shown as written, never parsed, never noisy.

A scenario name or a `--label` reaches titles and legends. Matplotlib reads text between
two `$` as mathtext (TeX), which raises on anything it cannot parse (`a$\\frac{$b`); a
control character (an escape sequence) has no glyph, and matplotlib's warning about the
missing glyph prints the character itself to the terminal. `label` makes such text
printable and bounded (planquad.printable); `drawing` is where figures are built and
saved: mathtext off (planquad draws no TeX: a `$` is a dollar) and the remaining
missing-glyph warnings (a script the font lacks) kept off stderr.
"""

from __future__ import annotations

import contextlib
import warnings

from planquad.printable import printable

LIMIT = 80      # characters of a label from a file: a legend entry, not a paragraph


def label(text, limit: int = LIMIT) -> str:
    """`text` (a str, or anything: its repr) printable and at most `limit` characters."""
    return printable(text, limit)


@contextlib.contextmanager
def drawing():
    """Build and save figures in here: no mathtext, no "Glyph … missing from font(s)" warnings."""
    import matplotlib

    with matplotlib.rc_context({"text.parse_math": False}), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from", category=UserWarning)
        # A log scale with nothing positive on it (fig. 7 of a short run): the figure says so in its
        # own note; matplotlib's warning only put two lines of its source on stderr.
        warnings.filterwarnings("ignore", message="Data has no positive values, and therefore cannot be log-scaled",
                                category=UserWarning)
        yield
