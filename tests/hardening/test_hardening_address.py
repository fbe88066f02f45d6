"""Where `cac-explain serve` listens: what it prints is what the kernel bound, 127.0.0.1 by default.

tests/server/test_server_cli.py checks that the printed URL starts with http://127.0.0.1: and that
--help names --host; this checks the bound socket itself, that --host moves it, and the warning.
"""

from __future__ import annotations

import socket
import sys

import pytest
from hardening_support import listening_addresses

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads /proc for bound sockets")


def test_default_binds_loopback_only_and_prints_that_address(small_run, start_server):
    server = start_server(small_run)
    assert server.url == f"http://127.0.0.1:{server.port}"
    assert listening_addresses(server.process.pid) == [("127.0.0.1", server.port)]
    assert not any(line.startswith("warning") for line in server.stdout_lines)
    assert server.get("/api/runs").status == 200  # the printed address answers


def test_another_loopback_host_is_used_as_given_without_a_warning(small_run, start_server):
    server = start_server(small_run, "--host", "127.0.0.2")
    assert server.url == f"http://127.0.0.2:{server.port}"
    assert listening_addresses(server.process.pid) == [("127.0.0.2", server.port)]
    assert not any(line.startswith("warning") for line in server.stdout_lines)
    assert server.get("/api/runs").status == 200


def test_a_non_loopback_host_is_announced_with_a_warning(small_run, start_server):
    server = start_server(small_run, "--host", "0.0.0.0")
    assert server.url == f"http://0.0.0.0:{server.port}"
    assert listening_addresses(server.process.pid) == [("0.0.0.0", server.port)]
    assert server.stdout_lines[0].startswith("warning: listening on 0.0.0.0")


def _has_ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as probe:
            probe.bind(("::1", 0))
    except OSError:
        return False
    return True


@pytest.mark.skipif(not _has_ipv6_loopback(), reason="no IPv6 loopback here")
def test_an_ipv6_host_is_printed_in_brackets(small_run, start_server):
    server = start_server(small_run, "--host", "::1")
    assert server.url == f"http://[::1]:{server.port}"
    assert listening_addresses(server.process.pid) == [("::1", server.port)]
    assert server.get("/api/runs").status == 200
