"""SIGINT and SIGTERM as a polite request to stop, checked between blocks of work.

A long command (a run, a render) keeps what it has done when asked to stop: the
handler only sets a flag, the work loop sees it within a block (milliseconds),
finishes its output properly, and the CLI exits with 128 + the signal number.
A second signal while stopping raises KeyboardInterrupt at once.
"""

from __future__ import annotations

import contextlib
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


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
        if self.signum is not None:
            raise KeyboardInterrupt   # asked twice: stop now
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
