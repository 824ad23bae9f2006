"""Scheduler addresses: parsed, connected to and greeted under one timeout, or refused in one line."""

import socket
import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planquad.errors import ClusterUnavailable
from planquad.experiments import cluster
from planquad.experiments.cluster import _check_address, open_client


@pytest.fixture
def port_that(monkeypatch):
    """A local TCP port whose peer behaves as asked: 'silent' accepts and says nothing, 'http'
    answers like a web server, 'hangs-up' closes at once."""
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 0.5)
    servers = []

    def start(behaviour: str) -> str:
        server = socket.create_server(("127.0.0.1", 0))
        servers.append(server)

        def serve():
            held = []
            while True:
                try:
                    peer, _ = server.accept()
                except OSError:
                    return
                if behaviour == "http":
                    peer.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
                if behaviour == "hangs-up":
                    peer.close()
                held.append(peer)

        threading.Thread(target=serve, daemon=True).start()
        return f"tcp://127.0.0.1:{server.getsockname()[1]}"

    yield start
    for server in servers:
        server.close()


@pytest.mark.parametrize("behaviour, message", [
    ("silent", "no Dask handshake within 0.5 s"),
    ("http", "answers in another protocol (its first bytes b'HTTP/1.1'"),
    ("hangs-up", "closed the connection before greeting"),
])
def test_a_port_that_is_not_a_dask_scheduler_is_refused_in_one_line(port_that, behaviour, message):
    address = port_that(behaviour)
    with pytest.raises(ClusterUnavailable, match="--scheduler") as refused:
        with open_client(scheduler=address):
            pytest.fail("a client was opened on a port that is not a scheduler")
    assert message in str(refused.value) and "\n" not in str(refused.value)


def test_a_closed_port_is_refused_naming_the_fix():
    with pytest.raises(ClusterUnavailable, match="cannot reach a Dask scheduler there .*dask scheduler"):
        with open_client(scheduler="tcp://127.0.0.1:9"):
            pass


ADDRESS = st.text(alphabet="tcpls:/[]0123456789abcdef.-_ \n%$", max_size=40)


@settings(max_examples=300, deadline=None)
@given(ADDRESS)
def test_scheduler_strings_are_parsed_or_refused_never_dialled_malformed(text):
    try:
        _check_address(text)
    except ClusterUnavailable as error:
        assert "expected tcp://HOST:PORT" in str(error)
        return
    scheme, _, rest = text.rpartition("://")
    host, _, port = rest.rpartition(":")
    assert scheme in ("", "tcp", "tls") and host and 1 <= int(port) <= 65535 and " " not in text


def test_a_local_cluster_of_more_workers_than_the_machine_can_hold_is_refused_before_any_start(monkeypatch):
    # --workers 100000 started a LocalCluster of that many processes (~200 MB each)
    import distributed

    from planquad.errors import ClusterUnavailable
    from planquad.experiments.cluster import max_local_workers, open_client

    def never(*args, **kwargs):
        raise AssertionError("a LocalCluster was started")

    monkeypatch.setattr(distributed, "LocalCluster", never)
    with pytest.raises(ClusterUnavailable, match=f"at most {max_local_workers()} on this machine"):
        with open_client(workers=100_000):
            pass
