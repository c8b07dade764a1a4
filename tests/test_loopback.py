"""The tests' loopback checks (tests/loopback.py) against sockets opened here: a listener on
127.0.0.1, on ::1 and on every interface, each found with its address and port, and only
the last one reported as not on loopback; and a namespace whose only interface is loopback."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys

import loopback


def _listener(family: socket.AddressFamily, host: str) -> socket.socket:
    s = socket.socket(family, socket.SOCK_STREAM)
    s.bind((host, 0))
    s.listen()
    return s


def test_the_listening_sockets_of_a_process_with_their_addresses():
    with contextlib.ExitStack() as stack:
        opened = {}
        for family, host, want in (
            (socket.AF_INET, "127.0.0.1", "127.0.0.1"),
            (socket.AF_INET6, "::1", "::1"),
            (socket.AF_INET, "0.0.0.0", "0.0.0.0"),
        ):
            s = stack.enter_context(_listener(family, host))
            opened[s.getsockname()[1]] = want
        closed = _listener(socket.AF_INET, "127.0.0.1")  # no longer listening: not reported
        closed.close()
        found = {port: addr for _, addr, port in loopback.listening([os.getpid()])}
        assert found == opened
        assert loopback.not_loopback(opened.values()) == ["0.0.0.0"]
        assert loopback.not_loopback(["::", "10.1.2.3", "127.0.0.2", "::1"]) == ["::", "10.1.2.3"]


def test_a_namespace_has_loopback_alone():
    """In the namespace the loopback interface is up, and no other interface is there: a
    program that asks which address its traffic would leave by gets no route."""
    with loopback.namespace() as netns:
        probe = (
            "import socket; print(','.join(n for _, n in socket.if_nameindex()))\n"
            "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
            "try:\n    s.connect(('192.0.2.1', 9)); print(s.getsockname()[0])\n"
            "except OSError as e:\n    print('unreachable', e.errno)\n"
            "t = socket.create_server(('127.0.0.1', 0)); print(t.getsockname()[0])"
        )
        out = subprocess.run(
            [*netns, sys.executable, "-c", probe], capture_output=True, text=True, check=True
        ).stdout.split("\n")
        assert out[0] == "lo" and out[1].startswith("unreachable") and out[2] == "127.0.0.1", out
