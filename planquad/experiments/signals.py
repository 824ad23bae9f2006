"""SIGINT and SIGTERM as a polite request to stop, checked between pieces of work.

A long command (a run, a render, a sweep) keeps what it has done when asked to stop: the
handler only sets a flag, the work loop sees it at its next check, finishes its output
properly, and the CLI exits with 128 + the signal number. The checks: between a run's blocks
(milliseconds for one plant); inside the sampled engine's blocks of more than 10 samples,
between the C loop's calls (planquad.sim.sampled.LOOP_CALL_STEPS mj_steps at most: under a
second here at any number of plants), where the block in flight is dropped and the loop goes
back to its start, so that what a sweep keeps (its table, its checkpoint) still ends on a block
boundary; every 128 samples
while a sweep checks its samples. (Python runs a handler only once C hands control back: no
check is more than one C call away.) A second signal while stopping raises
planquad.errors.Interrupted at once (at the next such point).

Every signal a StopRequest takes is also remembered for the process (`received`), so
that the CLI ends with 128 + its number even where the work it stopped had already
finished (the last block of a sweep) or a caller went on after it (the logs of a sweep).
"""

from __future__ import annotations

import contextlib
import signal
import threading

from planquad.errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[int] = []       # the stop signals taken in this process, first first


def received() -> int | None:
    """The first stop signal any StopRequest took since `forget()`, or None."""
    return _received[0] if _received else None


def forget() -> None:
    """Start afresh (the CLI, at the start of a command)."""
    _received.clear()


def since():
    """A callable giving the first stop signal taken from now on (None until one is): a loop of
    runs stops between them on it, also when the signal came in a run's last block (which
    then completes)."""
    start = len(_received)
    return lambda: _received[start] if len(_received) > start else None


class StopRequest:
    """Callable: True once a stop signal arrived. `signum` names it, `exit_code` is 128 + signum."""

    def __init__(self):
        self.signum: int | None = None

    def __call__(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ""

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum or 0)

    def _handle(self, signum, frame) -> None:
        _received.append(signum)
        if self.signum is not None:
            raise Interrupted(signum)   # asked twice: stop now
        self.signum = signum


@contextlib.contextmanager
def stop_on_signals():
    """Install the handlers for the duration of the block (main thread only; elsewhere a no-op)."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {s: signal.signal(s, request._handle) for s in SIGNALS}
    try:
        yield request
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
