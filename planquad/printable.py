"""Text someone else wrote, made safe to show: no control characters, bounded in length.

A scenario name, a field a foreign log's scenario names, an attachment's name, a label:
any of them may hold terminal escape sequences (ESC [ 2 J clears the screen), a NUL, a
carriage return that hides what came before it on the line, or be megabytes long. Every
terminal line and every figure text made from a file goes through `printable` first.
This module imports nothing of planquad: every layer may use it.
"""

from __future__ import annotations

LIMIT = 200        # characters of one value shown


def printable(value, limit: int | None = LIMIT) -> str:
    """`value` (text, or anything: its repr) with every character that is not printable shown
    as its Python escape (ESC as \\x1b, a newline as \\n): one line, no control sequence.
    At most `limit` characters of it, and an ellipsis where it was cut (None: no limit)."""
    text = value if isinstance(value, str) else repr(value)
    if limit is not None:
        text = text[:limit + 1]          # escaping only lengthens: never scan more than needed
    shown = "".join(c if c.isprintable() else _escaped(c) for c in text)
    if limit is not None and len(shown) > limit:
        return shown[:limit] + "…"
    return shown


def _escaped(c: str) -> str:
    code = ord(c)
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"
