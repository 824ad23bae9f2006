"""Sweeps on Dask distributed: each shard a future, resubmitted when its worker dies.

Dask does the scheduling, the transport and the workers' lives; planquad cuts the
samples into shards, keeps no more in flight than there are worker threads,
resubmits a failed one and reassembles the table by sample index, so the local
and the cluster path share run_shard and give the same rows. A cluster's workers
need planquad installed (the same versions of planquad, mujoco and numpy as the
client, for bit-identical rows).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import struct
import threading
import time
import uuid
from typing import Callable, Iterator

from planquad.errors import ClusterUnavailable

CONNECT_TIMEOUT = 5.0      # s: a scheduler that does not connect and greet in this long is not there
MAX_GREETING = 1 << 20     # bytes: a Dask handshake is a few hundred; more is another protocol


def max_local_workers() -> int:
    """The most LocalCluster processes `--workers` starts here: `--workers 100000` started that many
    processes (a fork bomb of ~200 MB each) before anything refused it."""
    return max(16, 4 * (os.cpu_count() or 1))


@contextlib.contextmanager
def open_client(*, scheduler: str | None = None, workers: int | None = None,
                stop: Callable[[], bool] | None = None):
    """A Dask Client on the scheduler at `scheduler`, or on a LocalCluster of `workers` processes
    (one thread each) started here and shut down on exit; None when neither is asked for.
    Once stop() is true, the LocalCluster's workers are killed on exit rather than waited for
    (a shard in flight would otherwise hold the shutdown for seconds)."""
    if scheduler is None and workers is None:
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterUnavailable("the Dask engine needs `distributed`: pip install distributed") from None
    if scheduler is not None:
        _check_address(scheduler)
        _check_greeting(scheduler)
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT}s")
        except (OSError, TimeoutError, ValueError) as error:
            raise ClusterUnavailable(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                                     f"({error}); start one with `dask scheduler` and workers with "
                                     f"`dask worker {scheduler}`") from None
        with client:
            yield client
        return
    if workers < 1:
        raise ClusterUnavailable(f"--workers {workers}: expected 1 or more")
    most = max_local_workers()
    if workers > most:      # each worker is a process with planquad and MuJoCo loaded (~200 MB)
        raise ClusterUnavailable(f"--workers {workers}: at most {most} on this machine (4 per CPU core, at "
                                 f"least 16: each is a process of ~200 MB, and more than the cores gain "
                                 f"nothing); for more, start a cluster and pass --scheduler")
    # Processes, one thread each (a shard's Batch then runs on that thread): no GIL shared
    # between shards, and a worker that dies takes one shard with it.
    distributed_log = logging.getLogger("distributed")
    level = distributed_log.level
    try:
        with _ignoring_sigint():   # the workers start with SIGINT ignored (exec keeps SIG_IGN)
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
        with cluster:
            try:
                with Client(cluster) as client:
                    yield client
            finally:
                if stop is not None and stop():
                    _kill_workers(cluster)
    finally:
        distributed_log.setLevel(level)


@contextlib.contextmanager
def _ignoring_sigint():
    """SIGINT ignored while the LocalCluster spawns its workers, which keep SIG_IGN through exec
    (so Python installs no KeyboardInterrupt of its own there): Ctrl-C reaches the whole process
    group, and this process alone answers it (stop(), then _kill_workers). A worker's own
    KeyboardInterrupt raced the shutdown: its nanny restarted it and the cluster's close waited
    on the new one (1 sweep in 7 hung past 60 s). A Ctrl-C during the workers' start (a second
    or two) is not seen: the sweep has not begun; press it again."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _kill_workers(cluster) -> None:
    """SIGKILL the LocalCluster's worker processes (started here, so ours to kill), with the
    scheduler's logger (in this process) quietened: its lost-connection tracebacks are the
    kill's own echo, not news."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)      # open_client restores it
    for nanny in list(cluster.workers.values()):
        with contextlib.suppress(Exception):        # gone already, or never started
            os.kill(nanny.pid, signal.SIGKILL)


def _check_address(address: str) -> None:
    """A scheduler address Dask can dial: [tcp:// or tls://]host:port, port 1..65535."""
    import re

    match = re.fullmatch(r"(?:(tcp|tls)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})", address)
    if match is None or not 1 <= int(match.group(3)) <= 65535:
        raise ClusterUnavailable(f"--scheduler {address!r}: expected tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)")


def _check_greeting(address: str) -> None:
    """Connect to a tcp:// scheduler and read the length prefix of its handshake within
    CONNECT_TIMEOUT: a port that accepts and stays silent (Dask would wait forever) or answers
    in another protocol (an HTTP server: Dask reads "HTTP/1.1" as a 3 EiB frame) is refused
    here. A Dask server writes its handshake first, so reading it asks nothing of the peer.
    tls:// addresses are only connected to (the greeting is encrypted)."""
    scheme, _, rest = address.rpartition("://")
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + CONNECT_TIMEOUT
    where = f"--scheduler {address}"
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT) as sock:
            if scheme == "tls":
                return
            prefix = b""
            while len(prefix) < 8:
                sock.settimeout(max(deadline - time.monotonic(), 0.01))
                chunk = sock.recv(8 - len(prefix))
                if not chunk:
                    raise ClusterUnavailable(f"{where}: the port closed the connection before "
                                             f"greeting; is it a Dask scheduler?")
                prefix += chunk
    except ClusterUnavailable:
        raise
    except socket.timeout:
        raise ClusterUnavailable(f"{where}: no Dask handshake within {CONNECT_TIMEOUT:g} s (the port "
                                 f"is open but silent); start a scheduler with `dask scheduler`") from None
    except OSError as error:
        raise ClusterUnavailable(f"{where}: cannot reach a Dask scheduler there ({error.strerror or error}); "
                                 f"start one with `dask scheduler` and workers with "
                                 f"`dask worker {address}`") from None
    (size,) = struct.unpack("<Q", prefix)
    if not 0 < size <= MAX_GREETING:
        raise ClusterUnavailable(f"{where}: the port answers in another protocol (its first bytes "
                                 f"{prefix!r} are not a Dask frame); expected a Dask scheduler's address")


def require_shippable(scenario) -> None:
    """Refuse, before any work, a scenario whose Python objects (a trajectory or controller
    given in Python: scenario.objects) cannot travel to the workers: Dask sends them by
    cloudpickle, and a worker must import their module. One ScenarioError line naming the
    object and the fix."""
    from planquad.errors import ScenarioError

    try:
        import cloudpickle
    except ImportError:                  # distributed brings it: no cluster without it
        return
    for kind, obj in scenario.objects.items():
        try:
            cloudpickle.dumps(obj)
        except Exception as error:         # whatever the object's own __reduce__ raises
            cls = type(obj)
            raise ScenarioError(f"sweep on a cluster: the scenario's {kind} ({cls.__module__}:"
                                f"{cls.__qualname__}, a Python object) cannot be sent to the workers: "
                                f"pickling it failed ({type(error).__name__}: {str(error)[:160]}); make it "
                                f"picklable (no locks, generators or open sockets in its attributes), or "
                                f"sweep without a client") from None


def gather_shards(client, function: Callable, jobs: dict[int, tuple], *, retries: int,
                  stop: Callable[[], bool] | None = None) -> Iterator[tuple[int, object]]:
    """(key, function(*args), or the exception that lost it) for each job, as they finish;
    once stop() is true, the jobs not finished are cancelled and yielded as (key, None).

    No more jobs are in flight than the cluster has worker threads, so a worker that
    dies takes down only what it was running, never a queue of others; a failed job
    (its worker killed, say) is resubmitted up to `retries` times before it is given up.
    """
    from distributed import wait

    run = uuid.uuid4().hex[:8]          # keys unique per sweep: a cluster may serve several
    waiting, attempts, running = list(jobs), dict.fromkeys(jobs, 0), {}
    while waiting or running:
        slots = max(1, sum(client.nthreads().values()))     # workers come and go
        while waiting and len(running) < slots:
            key = waiting.pop(0)
            attempts[key] += 1
            future = client.submit(function, *jobs[key], key=f"planquad-shard-{key}-{run}-{attempts[key]}",
                                   pure=False)
            running[future] = key
        if stop is not None and stop():
            client.cancel(list(running))
            for key in [*running.values(), *waiting]:
                yield key, None
            return
        try:        # a short wait, so that a stop request is seen within a quarter second
            done, _ = wait(list(running), timeout=0.25, return_when="FIRST_COMPLETED")
        except TimeoutError:
            continue
        for future in done:
            key = running.pop(future)
            try:
                yield key, future.result()
            except Exception as error:      # the shard failed; the others still count
                if attempts[key] <= retries:
                    waiting.insert(0, key)
                else:
                    yield key, error
