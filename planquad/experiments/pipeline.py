"""A sink that works on a thread of its own, so logging overlaps the simulation.

MuJoCo releases the GIL while it steps a block (mj_step with nstep and a native
callback), so encoding and writing the previous block on this thread runs on the
other core instead of after the simulation.
"""

from __future__ import annotations

import queue
import threading
from typing import Callable

_DONE = object()


class BackgroundSink:
    """Calls `sink(item)` for each item on a worker thread, in order.

    An error in the sink is raised again in the caller at the next call or at
    close(); after an error the remaining items are dropped. Use as a context
    manager: leaving it waits until every item handed over has been sunk.
    """

    def __init__(self, sink: Callable, *, max_pending: int = 4):
        self._sink = sink
        self._queue: queue.Queue = queue.Queue(maxsize=max_pending)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="planquad-sink", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while (item := self._queue.get()) is not _DONE:
            if self._error is None:
                try:
                    self._sink(item)
                except BaseException as error:   # handed to the caller, not lost on this thread
                    self._error = error

    def _raise_pending(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def __call__(self, item) -> None:
        self._raise_pending()
        self._queue.put(item)

    def close(self) -> None:
        """Wait for every pending item, then raise the sink's error if there was one."""
        if self._thread.is_alive():
            self._queue.put(_DONE)
            self._thread.join()
        self._raise_pending()

    def __enter__(self) -> "BackgroundSink":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
