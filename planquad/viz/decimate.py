"""Long curves drawn with a bounded number of points, every extreme kept.

A million-step log drawn point for point costs matplotlib gigabytes (each line keeps its
data, its path and the transformed copies Agg draws). A figure is ~2,000 pixels wide, so a
curve longer than MAX_DRAWN points is cut into BUCKETS runs of consecutive points and
each run keeps its first and last point and the points where x and y are smallest and
largest (and its first non-finite one, so a gap or a divergence still shows): a stride
could step over a one-step thrust spike, this never does. Shorter curves are drawn whole.
"""

from __future__ import annotations

import numpy as np

MAX_DRAWN = 50_000     # points: a curve up to this long is drawn as it is
BUCKETS = 4_000        # runs of a longer one: at most 7 points each (typically 4 to 6)


def drawn(x: np.ndarray, y: np.ndarray) -> np.ndarray | None:
    """The indices of the points of the curve (x, y) (each shape (n,)) to draw, in order;
    None when every point is drawn (n <= MAX_DRAWN)."""
    x, y = np.asarray(x), np.asarray(y)
    n = len(x)
    if n <= MAX_DRAWN:
        return None
    size = -(-n // BUCKETS)
    runs = -(-n // size)
    base = np.arange(runs) * size
    picks = [base, np.minimum(base + size - 1, n - 1)]
    for values in (x, y):
        grid = np.pad(np.asarray(values, dtype=float), (0, runs * size - n), mode="edge").reshape(runs, size)
        bad = ~np.isfinite(grid)
        picks += [base + np.where(bad, np.inf, grid).argmin(axis=1),
                  base + np.where(bad, -np.inf, grid).argmax(axis=1)]
        if bad.any():
            picks.append(base + bad.argmax(axis=1))
    return np.unique(np.minimum(np.concatenate(picks), n - 1))
