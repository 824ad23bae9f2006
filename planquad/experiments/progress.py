"""Progress of a long call, and its throughput: one rule for fly, compare and sweep.

`progress=` everywhere takes the same values: None (the default) draws a tqdm bar on stderr
when stderr is a terminal and nothing otherwise (a pipe, a file, CI); True always draws one;
False never does; a callable is called as progress(done, total) with the simulated steps
done so far and in all (integers; done never decreases, and a call that finishes all the
work reports done == total). The callable replaces the bar. PLANQUAD_PROGRESS=1 (or 0) in
the environment draws the bar of progress=None everywhere (or nowhere).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable

Progress = bool | Callable[[int, int], None] | None


def check_progress(progress) -> None:
    """TypeError, one line, for a progress= that is none of None, True, False or a callable."""
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise TypeError(f"progress: expected None, True, False or a callable progress(done, total), "
                        f"got {type(progress).__name__}")


def shows_bar(progress) -> bool:
    """Whether `progress` asks for a bar here (None: on a terminal, or where the environment's
    PLANQUAD_PROGRESS says 1, always, or 0, never: a CI log or a script that reads the bar)."""
    if progress is None:
        forced = os.environ.get("PLANQUAD_PROGRESS", "").strip()
        if forced in ("0", "1"):
            return forced == "1"
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    return progress is True


class Meter:
    """Where a call stands, in steps: feeds a bar (tqdm, on stderr) or the caller's callback.

    `unit` and `scale` shape the bar only (a sweep counts samples: scale = steps per sample);
    the callback always gets steps."""

    def __init__(self, progress, total: int, *, desc: str, unit: str = "step", scale: float = 1.0):
        check_progress(progress)
        self.total, self.done, self.scale = int(total), 0, scale
        self.callback = progress if callable(progress) and not isinstance(progress, bool) else None
        self.bar, self.closed = None, False
        self.wanted = dict(desc=desc, unit=unit) if self.callback is None and shows_bar(progress) else None

    def _open(self) -> None:
        """The bar, drawn once the work starts (not where a call is refused before any)."""
        if self.wanted is not None and self.bar is None and not self.closed:
            from tqdm import tqdm

            unit = self.wanted["unit"]
            self.bar = tqdm(total=round(self.total / self.scale), unit=unit, desc=self.wanted["desc"],
                            file=sys.stderr, unit_scale=unit == "step", dynamic_ncols=True, leave=False)

    def to(self, done: int) -> None:
        """The work now stands at `done` steps (never moves back, never beyond the total)."""
        self._open()
        done = min(max(int(done), self.done), self.total)
        if done == self.done:
            return
        if self.bar is not None:
            self.bar.update(round(done / self.scale) - self.bar.n)
        self.done = done
        if self.callback is not None:
            self.callback(done, self.total)

    def close(self, *, finished: bool = False) -> None:
        """Take the bar down; `finished`: all the work was done (the callback hears done == total)."""
        if finished:
            self.to(self.total)
        self.closed = True
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> "Meter":
        self._open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclasses.dataclass(frozen=True)
class Throughput:
    """Simulated steps and the seconds they took: `steps_per_second`, and the CLI's line."""

    steps: int
    seconds: float

    @property
    def steps_per_second(self) -> float | None:
        return self.steps / self.seconds if self.seconds > 0 else None

    def line(self) -> str:
        """'20,000 steps in 0.41 s: 48,900 steps/s'."""
        rate = self.steps_per_second
        shown = f"{rate:,.0f} steps/s" if rate is not None else "- steps/s"
        return f"{self.steps:,} steps in {self.seconds:.2f} s: {shown}"
